"""Mass distribution versus flight time, checked against the config's own totals.

Tolerances: 1 % against the config's totals summed here by hand (the beam model's mass
distribution; measured 1.1e-4 and 6e-5); 1e-8 on the
burned fraction against a 200,001-point trapezoid of the same piecewise-linear thrust (the
trapezoid is exact on each linear piece; measured 8e-14); 1e-12 and pytest.approx's 1e-6
on closed forms (a rod and a point mass, a triangle: rounding only).  No BLAS or
third-party numerics involved.
"""

from __future__ import annotations

import numpy as np
import pytest

from launcher_cli.config import load_config
from launcher_cli.model.mass import beam_at, stage_times, time_domains
from launcher_cli.physics.beam import PointMasses, Segments
from launcher_cli.physics.massprops import mass_properties
from launcher_cli.physics.propulsion import burned_fraction, stage_sequence


@pytest.fixture(scope="module")
def vehicle(configs=None):
    from ..conftest import CONFIGS
    return load_config(CONFIGS / "launcher.yaml").config.vehicle


def total_config_mass(v, skip=()):
    m = v.payload.mass_kg + v.upper_module.dry_mass_kg
    m += sum(t.density_kg_m3 * np.pi * t.radius_m**2 * t.height_m * t.fill_fraction
             for t in v.upper_module.tanks)
    if "fairing" not in skip:
        m += v.fairing.mass_kg
    for s in v.stages:
        if s.name not in skip:
            m += s.inert_mass_kg + s.propellant_mass_kg
    return m


def test_liftoff_mass_is_the_sum_of_the_parts(vehicle):
    mp = mass_properties(beam_at(vehicle, 0.0).segments, beam_at(vehicle, 0.0).points)
    assert mp.mass == pytest.approx(total_config_mass(vehicle), rel=0.01)
    assert 125e3 < mp.mass < 145e3   # ~137 t [src: ESA Vega fact sheet]


def test_stage_separation_removes_the_stage(vehicle):
    times = stage_times(vehicle)
    t = times[0].separation + 0.01
    b = beam_at(vehicle, t)
    assert "stage1" not in b.parts
    assert b.x_range[1] == pytest.approx(vehicle.stages[1].aft_station_m)
    mp = mass_properties(b.segments, b.points)
    s2 = vehicle.stages[1]
    burnt = s2.propellant_mass_kg * burned_fraction(t - times[1].ignition, 77.0)
    assert mp.mass == pytest.approx(total_config_mass(vehicle, skip=("stage1",)) - burnt,
                                    rel=0.01)


def test_time_domains_end_where_the_flown_ascent_and_the_mass_model_say(vehicle):
    """The static ends validate checks times against, against two other views of the same
    vehicle: the events of the ascent flown by trajectory (its last burn-out, the time its
    flight conditions end), and the beam model itself (its last change is the mass end:
    the beam differs just before it and not at all 1000 s after it)."""
    from launcher_cli.model.ascent import fly

    from ..conftest import CONFIGS
    dom = time_domains(vehicle)
    res = fly(load_config(CONFIGS / "launcher.yaml"), stop_at_last_burnout=True)
    burnouts = [t for name, t in res.events if name.endswith("burn-out")]
    assert dom.conditions_end == max(burnouts) == res.mission.t_last
    before, at, after = (beam_at(vehicle, t) for t in (dom.mass_end - 0.01, dom.mass_end,
                                                       dom.mass_end + 1000.0))
    assert before.parts != at.parts
    assert at.parts == after.parts
    assert mass_properties(at.segments, at.points).mass == \
        mass_properties(after.segments, after.points).mass


def test_burned_fraction_from_thrust_table_is_impulse_fraction():
    tt = np.array([0.0, 2.0, 5.0, 10.0])
    th = np.array([1.0, 3.0, 3.0, 0.0])
    fine = np.linspace(0, 10, 200001)
    thr = np.interp(fine, tt, th)
    cum = np.concatenate([[0], np.cumsum(0.5 * (thr[1:] + thr[:-1]) * np.diff(fine))])
    for t in (0.5, 2.0, 3.7, 9.9):
        assert burned_fraction(t, 10.0, tt, th) == pytest.approx(
            np.interp(t, fine, cum) / cum[-1], abs=1e-8)
    assert burned_fraction(-1.0, 10.0) == 0.0 and burned_fraction(11.0, 10.0) == 1.0


def test_stage_sequence():
    s = stage_sequence([10.0, 20.0], [0.0, 1.0], [2.0, 3.0])
    assert (s[0].ignition, s[0].burnout, s[0].separation) == (0.0, 10.0, 12.0)
    assert (s[1].ignition, s[1].burnout, s[1].separation) == (13.0, 33.0, 36.0)


def test_mass_properties_analytic():
    """Uniform rod m L^2 / 12 plus a point mass, by the parallel-axis theorem."""
    a = np.array
    seg = Segments(a([0.0, 2.0]), a([2.0, 4.0]), a([10.0, 10.0]), a([10.0, 10.0]),
                   a([1.0, 1.0]), a([1.0, 1.0]))
    pm = PointMasses(a([4.0]), a([40.0]), a([2.0]))
    mp = mass_properties(seg, pm)
    assert mp.mass == pytest.approx(80.0)
    assert mp.cg == pytest.approx((40 * 2.0 + 40 * 4.0) / 80.0)
    i = 40 * 16 / 12 + 40 * (2.0 - mp.cg) ** 2 + 40 * (4.0 - mp.cg) ** 2 + 2.0
    assert mp.pitch_inertia == pytest.approx(i, rel=1e-12)
    # linear density: cg of a triangle at 2/3 of the length
    tri = Segments(a([0.0]), a([3.0]), a([0.0]), a([6.0]), a([1.0]), a([1.0]))
    mp = mass_properties(tri, PointMasses())
    assert mp.cg == pytest.approx(2.0) and mp.mass == pytest.approx(9.0)
    assert mp.pitch_inertia == pytest.approx(9.0 * 3.0**2 / 18.0)


def test_results_reader_names_a_foreign_or_unreadable_file(tmp_path):
    """One reader of results files (io's show/report/compare and the model's flight
    conditions): another analysis' file and a newer major format are refused by name."""
    import h5py

    from launcher_cli.errors import ConfigError
    from launcher_cli.model.results_files import READABLE_MAJORS, open_results

    def make(name, filetype, version):
        path = tmp_path / name
        with h5py.File(path, "w") as f:
            f.attrs["filetype"], f.attrs["format_version"] = filetype, version
        return path

    ok = make("ok.h5", "lvdyn/trajectory", f"{READABLE_MAJORS[-1]}.0")
    open_results(ok, "trajectory").close()
    with pytest.raises(ConfigError, match="not an lvdyn trajectory results file"):
        open_results(make("modes.h5", "lvdyn/modes", "2.0"), "trajectory")
    with pytest.raises(ConfigError, match=r"format version 99\.0 is not readable"):
        open_results(make("new.h5", "lvdyn/trajectory", "99.0"), "trajectory")
