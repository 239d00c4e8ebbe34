"""``lvdyn margins`` end to end: results contract, cases, requirements, bad input.

Tolerances and equalities:

- test_stored_loop_reproduces_the_stored_margins: our engine on the stored matrices against
  the stored margins; 1e-9 relative / absolute, the engine's accuracy (crossings refined to
  machine precision; our two engines agree to it, test_loop_margins.py), what another
  tool's evaluation of the same loop may differ by (here the same computation in the same
  process: measured identical).
- test_delay_requirement_judges_the_configured_crossings: the stored crossings' minimum;
  1e-12 (a minimum of the same stored numbers: exact, measured identical).
- test_pade_order_follows_the_band_with_loop_gain: python-control's Pade-12 closed-loop
  poles, counted by sign: the nearest to the axis is at Re = -2.1e-3, its own error (Newton
  step of 1 + L Pade, evaluated by hand) 2e-15.
- test_discrete_margins_converge_to_the_continuous_ones: a convergence rate (differences
  91 down to 6.6e-3 deg, far above the engine's rounding).
- test_blended_sensors_slopes_against_the_nodal_shape: np.gradient of the nodal shape (a
  first-order difference between nodes); 2 % of the largest slope.
- test_vertices_and_monte_carlo_cases_are_seeded_and_stable: the case count from the
  config by hand (one at a time at each dispersion's scan points, per sensor unit and mode,
  then 2^m corners); exact.
- test_discrete_margins_at_high_sample_rates: strict xfail recording the sampled-loop
  engine's lost crossing at 1 kHz and above; 0.1 deg against the continuous loop.
- test_summary_states_the_shortfall_and_how_each_mode_is_judged: the stored datasets of the
  same run (min over cases, limit - worst); exact to the printed 3-4 significant digits.
- test_wrapped_phase_lies_in_its_window_and_is_congruent: the definition (window, mod 360);
  1e-12 turns.
- test_plots_and_report_show_the_verdicts_numbers: the stored per-case values (min/max,
  pass flags); exact.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from launcher_cli.analyses import margins as M
from launcher_cli.cli import app
from launcher_cli.config import load_config
from launcher_cli.physics.margins import MarginsError, loop_margins

from .conftest import CONFIGS

runner = CliRunner()
TABLE = ("analyses.margins.flight_points={time_s: [30.0, 72.0, 100.0], velocity_m_s: "
         "[300.0, 938.0, 1600.0], dynamic_pressure_Pa: [30000.0, 45000.0, 20000.0], "
         "mach: [0.9, 2.9, 5.0]}")
NO_TIMES = "analyses.margins.times_s=null"     # the table's own times
# two dispersions with their four corners: 1 nominal + 2 x 2 extremes + 2^2 corners = 9
# cases (the shipped vehicle's 26 expanded dispersions make 97: too slow for these tests)
SMALL_DISPERSIONS = ["vehicle.dispersions={mass: {kind: normal, sigma_fraction: 0.02}, "
                     "normal_force_slope: {kind: uniform, range_fraction: 0.3}}",
                     "analyses.margins.vertex_corners=[mass, normal_force_slope]"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("margins")
    sets = [x for d in SMALL_DISPERSIONS for x in ("--set", d)]
    r = runner.invoke(app, ["margins", str(CONFIGS / "launcher.yaml"), "--out", str(out),
                            "--set", TABLE, "--set", NO_TIMES, "--quiet"] + sets)
    assert r.exit_code == 0, r.output
    return out


def test_results_contract(run_dir):
    with h5py.File(run_dir / "margins.h5") as f:
        assert f.attrs["filetype"] == "lvdyn/margins"
        t = f["/margins/time"][()]
        names = [n.decode() if isinstance(n, bytes) else n for n in f["/margins/case_names"][()]]
        nt, nc = len(t), len(names)
        assert nt == 3 and names[0] == "nominal"
        # two dispersions: each one's two extremes, then the four corners of both
        assert nc == 1 + 2 * 2 + 2**2
        assert names[1:] == ["vertex:mass=-0.06", "vertex:mass=+0.06",
                             "vertex:normal_force_slope=-0.3", "vertex:normal_force_slope=+0.3",
                             "vertex:corner--", "vertex:corner-+", "vertex:corner+-",
                             "vertex:corner++"]
        for k, units in (("aero_gain_margin", "dB"), ("rigid_gain_margin", "dB"),
                         ("phase_margin", "degree"), ("delay_margin", "s"),
                         ("rigid_delay_margin", "s"), ("disk_margin", "1"), ("stable", "1")):
            assert f[f"/margins/{k}"].shape == (nt, nc)
            assert f[f"/margins/{k}"].attrs["units"] == units
            assert f[f"/margins/discrete/{k}"].shape == (nt, nc)
        nm = len(f["/margins/mode_names"][()])
        assert f["/margins/mode_peak_gain"].shape == (nt, nc, nm)
        nr = len(f["/margins/requirements/name"][()])
        assert f["/margins/pass"].shape == (nt, nc, nr)
        for k, units in (("aero_gain_margin", "dB"), ("rigid_gain_margin", "dB"),
                         ("phase_margin", "degree"), ("rigid_delay_margin", "s")):
            for base in ("/margins/rigid_body", "/margins/discrete/rigid_body"):
                assert f[f"{base}/{k}"].shape == (nt, nc)
                assert f[f"{base}/{k}"].attrs["units"] == units
        assert f["/margins/discrete/mode_phase_margin"].shape == (nt, nc, nm)
        assert f["/margins/pass_continuous"].shape == (nt, nc, nr)
        assert f["/margins/fail_reasons"].shape == (nt, nc)
        assert len(f["/margins/requirements/criterion"][()]) == nr
        assert f["/margins"].attrs["verdict_loop"] == "sampled"
        for k in range(nt):
            for d in ("A", "B", "C", "D", "state_names", "delay"):
                assert f"/margins/slices/{k}/{d}" in f
        assert len(f["/margins/crossings/frequency"][()]) > 0


def test_stored_loop_reproduces_the_stored_margins(run_dir):
    """Another tool can check the margins: L(s) = (C (sI - A)^-1 B + D) exp(-s delay) from
    the file gives the stored nominal margins (1e-9)."""
    with h5py.File(run_dir / "margins.h5") as f:
        for k in range(len(f["/margins/time"][()])):
            s = f[f"/margins/slices/{k}"]
            names = [n.decode() if isinstance(n, bytes) else n for n in s["mode_names"][()]]
            modes = dict(zip(names, s["mode_frequency"][()], strict=True))
            lo, hi = s["omega_range"][()]
            rep = loop_margins((s["A"][()], s["B"][()], s["C"][()], s["D"][()]),
                               float(s["delay"][()]), modes=modes, band=s.attrs["mode_band"],
                               omega_range=(float(lo), float(hi)))
            for name in ("aero_gain_margin", "rigid_gain_margin", "phase_margin",
                         "delay_margin", "rigid_delay_margin", "disk_margin"):
                stored = f[f"/margins/{name}"][k, 0]
                got = getattr(rep, name)
                if np.isfinite(stored):
                    assert got == pytest.approx(stored, rel=1e-9, abs=1e-9)
            assert bool(rep.stable) == bool(f["/margins/stable"][k, 0])


def test_delay_requirement_judges_the_configured_crossings(run_dir):
    """``requirements.delay_margin_crossings``: the default judges the rigid-body delay margin;
    the pass flags stored in the file follow exactly the one the verdict judges, that of the
    sampled loop with its bending modes removed (``discrete/rigid_body``: a margin not found
    fails), and the continuous pass flags that of the continuous bending-free loop.  The
    classified margins of the whole continuous loop are checked against its stored
    crossings (reference: each with DM = PM / w, classified by its stored source): the
    rigid-body rule takes the rigid-band and drift crossings, never the every-crossing
    minimum where the two differ."""
    with h5py.File(run_dir / "margins.h5") as f:
        g = f["/margins"]
        names = [n.decode() if isinstance(n, bytes) else n for n in g["requirement_names"][()]]
        assert "rigid_delay_margin" in names and "delay_margin" not in names
        j = names.index("rigid_delay_margin")
        lim = float(g["requirements/limit"][j])
        for judged, flags in (("discrete/rigid_body/rigid_delay_margin", "pass"),
                              ("rigid_body/rigid_delay_margin", "pass_continuous")):
            x = g[judged][()]
            with np.errstate(invalid="ignore"):
                np.testing.assert_array_equal(g[flags][:, :, j], np.isfinite(x) & (x >= lim),
                                              err_msg=flags)
        rigid, every = g["rigid_delay_margin"][()], g["delay_margin"][()]
        cr = g["crossings"]
        src = [x.decode() if isinstance(x, bytes) else x for x in cr["source"][()]]
        kind = [x.decode() if isinstance(x, bytes) else x for x in cr["kind"][()]]
        sl, ca, dm = cr["slice"][()], cr["case"][()], cr["delay_margin"][()]
        differ = 0
        for k in range(rigid.shape[0]):
            for c in range(rigid.shape[1]):
                sel = [i for i in range(len(sl)) if sl[i] == k and ca[i] == c
                       and kind[i] == "gain"]
                body = [dm[i] for i in sel if src[i] in ("rigid", "drift")]
                if body:
                    assert rigid[k, c] == pytest.approx(min(body), rel=1e-12)
                if sel:
                    assert every[k, c] == pytest.approx(min(dm[i] for i in sel), rel=1e-12)
                differ += int(np.isfinite(rigid[k, c]) and every[k, c] < rigid[k, c])
        assert differ > 0          # the shipped vehicle has mode crossings: the rule matters


def test_delay_requirement_over_every_crossing(tmp_path):
    # the shipped vehicle at its ascent's 72 s point, where the phase-stabilised slosh
    # crossing has a delay margin of 0.095 s and the rigid-body crossing 0.179 s: a 0.13 s
    # requirement lies between them with room on both sides
    at_72 = ("analyses.margins.flight_points={time_s: [72.0], velocity_m_s: [927.8], "
             "dynamic_pressure_Pa: [25900.0], mach: [3.13]}")
    r = runner.invoke(app, ["margins", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path),
                            "--set", at_72, "--set", NO_TIMES, "--set",
                            "analyses.margins.requirements.delay_margin_s=0.13", "--set",
                            "analyses.margins.vertices=false", "--set",
                            "analyses.margins.discrete=false", "--set",
                            "analyses.margins.requirements.delay_margin_crossings=all",
                            "--no-plots", "--quiet"])
    assert r.exit_code == 0, r.output
    with h5py.File(tmp_path / "margins.h5") as f:
        g = f["/margins"]
        names = [n.decode() if isinstance(n, bytes) else n for n in g["requirement_names"][()]]
        j = names.index("delay_margin")
        every, rigid = g["delay_margin"][()], g["rigid_delay_margin"][()]
        lim = float(g["requirements/limit"][j])
        ok = np.where(np.isfinite(every), every >= lim, True)
        np.testing.assert_array_equal(g["pass"][:, :, j], ok)
        # a case the rigid-body rule would pass fails here (a mode crossing's delay margin)
        assert (~ok & (rigid >= lim)).any()


def test_fail_on_violation_exit_3_and_relaxed_requirements_exit_0(tmp_path):
    """Exit 3 with a requirement missed, 0 with every limit relaxed.  No limit relaxes
    closed-loop stability nor the existence of a margin (a margin not found fails): the
    nominal shipped loop is stable with every rigid-body margin found at 30 and 72 s
    (at 100 s its sampled loop is unstable, docs/margins.md), so those two slices."""
    two = ("analyses.margins.flight_points={time_s: [30.0, 72.0], velocity_m_s: "
           "[300.0, 938.0], dynamic_pressure_Pa: [30000.0, 45000.0], mach: [0.9, 2.9]}")
    base = ["margins", str(CONFIGS / "launcher.yaml"), "--set", two, "--set", NO_TIMES,
            "--set",
            "analyses.margins.vertices=false", "--no-plots", "--quiet"]
    strict = base + ["--out", str(tmp_path / "a"), "--set",
                     "analyses.margins.requirements.phase_margin_deg=170.0",
                     "--fail-on-violation"]
    r = runner.invoke(app, strict)
    assert r.exit_code == 3, r.output
    assert (tmp_path / "a" / "margins.h5").exists()        # the results are written first
    loose = base + ["--out", str(tmp_path / "b"), "--fail-on-violation"] + [
        f"--set=analyses.margins.requirements.{k}={v}" for k, v in (
            # the loosest legal limits (a negative one is refused: issue 25)
            ("aero_gain_margin_db", 0.0), ("rigid_gain_margin_db", 0.0),
            ("phase_margin_deg", 0.0), ("delay_margin_s", 0.0),
            ("mode_peak_gain_db", 0.0), ("mode_phase_margin_deg", 0.0))]
    r = runner.invoke(app, loose)
    assert r.exit_code == 0, r.output
    with h5py.File(tmp_path / "b" / "margins.h5") as f:
        # what the exit 0 rests on: the judged loop stable, its rigid-body margins found
        assert f["/margins/discrete/stable"][()].all()
        for name in ("aero_gain_margin", "rigid_gain_margin", "phase_margin",
                     "rigid_delay_margin"):
            assert np.isfinite(f[f"/margins/discrete/rigid_body/{name}"][()]).all(), name
        assert f["/margins/pass"][()].all()


def test_vertices_and_monte_carlo_cases_are_seeded_and_stable():
    """The shipped vehicle's case set, counted from its config by hand: every dispersion
    one at a time at its scan points (a uniform or normal one at its two extremes, a
    searched one at its search points less the nominal 0), the sensor slope once per
    sensor unit and mode and the effector displacement once per mode, then the 2^m corners
    of ``vertex_corners``; then the Monte Carlo cases."""
    loaded = load_config(CONFIGS / "launcher.yaml", ["analyses.margins.monte_carlo=5",
                                                     "analyses.margins.seed=7"])
    v, st = loaded.config.vehicle, loaded.config.analyses.margins
    cases = M.design_cases(v, st, loaded.where)
    units = [v.sensors.imu.station_m] + ([v.sensors.imu.blend.station_m]
                                         if v.sensors.imu.blend else [])
    gyro = v.sensors.rate_gyro
    if gyro is not None:                  # a rate gyro on a unit of its own adds its slopes
        units += [x for x in [gyro.station_m] + ([gyro.blend.station_m] if gyro.blend
                                                  else []) if x not in units]
    per_key = {"sensor_slope": len(units) * st.n_modes, "effector_displacement": st.n_modes}
    n_one = 0
    for key, d in v.dispersions.items():
        points = d.search_points - (d.search_points % 2) if d.kind == "search" else 2
        n_one += per_key.get(key, 1) * points
    corners = [k for k in st.vertex_corners if k in v.dispersions]
    n_vert = n_one + 2 ** len(corners)
    assert len(cases) == 1 + n_vert + 5
    assert len(v.dispersions) == 16 and len(units) == 2 and st.n_modes == 4   # 1 + 96 + 5
    assert cases[0] == ("nominal", {})
    # one at a time at +-range (uniform) and +-3 sigma (normal)
    one = dict(cases[1:1 + n_one])
    assert one["vertex:normal_force_slope=-0.3"] == {"normal_force_slope": pytest.approx(-0.3)}
    assert one["vertex:mass=+0.06"] == {"mass": pytest.approx(0.06)}
    # the first corner: every corner dispersion at its lower end
    first = cases[1 + n_one]
    assert first[0] == "vertex:corner" + "-" * len(corners)
    assert first[1]["normal_force_slope"] == pytest.approx(-0.3)
    assert first[1]["mass"] == pytest.approx(-0.06)
    mc = 1 + n_vert
    assert [c[0] for c in cases[mc:]] == [f"mc{i:05d}" for i in range(5)]
    again = M.design_cases(v, st.model_copy(update={"monte_carlo": 9}), loaded.where)
    # a Monte Carlo case does not depend on how many cases there are (SeedSequence.spawn)
    assert again[mc:mc + 5] == cases[mc:]
    other = M.design_cases(v, st.model_copy(update={"seed": 8}), loaded.where)
    assert other[mc] != cases[mc]


def test_every_dispersion_key_changes_the_loop():
    """Each key the model understands moves the nominal loop's frequency response."""
    from launcher_cli.config.schema import DISPERSION_KEYS
    from launcher_cli.model.flight_point import Conditions, flight_points
    from launcher_cli.model.vehicle import autopilot_at
    from launcher_cli.physics.pitch_loop import disperse, loop

    cfg = load_config(CONFIGS / "launcher.yaml").config
    fp = flight_points(cfg, [Conditions(72.0, 938.0, 45000.0, 2.9)])[0]
    ap = autopilot_at(cfg, fp)
    w = np.logspace(-1, 2.3, 400)
    base = loop(fp, ap).response(w)
    for key in DISPERSION_KEYS:
        if key == "delay":
            continue                      # applied to the loop by analyses.margins.evaluate
        got = loop(disperse(fp, {key: 0.1}, 30.4), ap).response(w)
        assert np.max(np.abs(got - base) / np.abs(base)) > 1e-4, key


def test_discrete_margins_converge_to_the_continuous_ones():
    """At a rising sample rate the exact sampled loop's margins approach those of the
    continuous loop with its half-sample delay (difference shrinking with dt)."""
    from launcher_cli.model.flight_point import Conditions, flight_points
    from launcher_cli.model.vehicle import autopilot_at
    from launcher_cli.physics.margins import discrete_loop_margins
    from launcher_cli.physics.pitch_loop import discrete_loop, loop

    cfg = load_config(CONFIGS / "launcher.yaml").config
    fp = flight_points(cfg, [Conditions(100.0, 1600.0, 20000.0, 5.0)], n_modes=0,
                       slosh=False)[0]
    diffs = []
    for rate in RATES:
        ap = autopilot_at(cfg, fp)
        ap = type(ap)(ap.attitude_gain, ap.rate_gain, ap.attitude_filter, ap.rate_filter, rate,
                      ap.computation_delay)
        c = loop_margins(loop(fp, ap).to_control(), loop(fp, ap).delay)
        d_sys = discrete_loop(fp, ap)
        d = discrete_loop_margins((d_sys.A, d_sys.B, d_sys.C, d_sys.D), d_sys.dt)
        diffs.append(abs(c.phase_margin - d.phase_margin))
    # second order in dt (the half-sample delay is the first-order term): each 2x faster
    # sampling divides the difference by about 4 (measured 7.1, 4.5, 4.1), where a first
    # order error would halve it: at least 3 here
    assert all(b < a / 3 for a, b in zip(diffs, diffs[1:], strict=False)), diffs
    assert diffs[-1] < 0.2                         # degrees (measured 0.10)


#: the sample rates [Hz] of the convergence test: the sampled-loop engine loses a phase
#: crossing at 1 kHz and above on this loop (test_discrete_margins_at_high_sample_rates)
RATES = (100.0, 200.0, 400.0, 800.0)


@pytest.mark.xfail(strict=True, raises=MarginsError, reason=(
    "physics.margins.discrete_loop_margins: 'phase crossing lost in refinement' near "
    "1.0-1.7 krad/s on the rigid loop at 100 s sampled at 1 kHz and above (the crossing "
    "lost was dropped silently before issue 22; now it raises): an engine defect"))
def test_discrete_margins_at_high_sample_rates():
    """The sampled-loop engine evaluates the loop of the convergence test sampled at 1, 1.6,
    2 and 3.2 kHz (reference: the same loop's continuous margins with its half-sample
    delay, which the engine finds; 0.1 deg, the trend of the convergence test)."""
    from launcher_cli.model.flight_point import Conditions, flight_points
    from launcher_cli.model.vehicle import autopilot_at
    from launcher_cli.physics.margins import discrete_loop_margins
    from launcher_cli.physics.pitch_loop import discrete_loop, loop

    cfg = load_config(CONFIGS / "launcher.yaml").config
    fp = flight_points(cfg, [Conditions(100.0, 1600.0, 20000.0, 5.0)], n_modes=0,
                       slosh=False)[0]
    for rate in (1000.0, 1600.0, 2000.0, 3200.0):
        ap = autopilot_at(cfg, fp)
        ap = type(ap)(ap.attitude_gain, ap.rate_gain, ap.attitude_filter, ap.rate_filter, rate,
                      ap.computation_delay)
        c = loop_margins(loop(fp, ap).to_control(), loop(fp, ap).delay)
        d_sys = discrete_loop(fp, ap)
        d = discrete_loop_margins((d_sys.A, d_sys.B, d_sys.C, d_sys.D), d_sys.dt)
        assert abs(c.phase_margin - d.phase_margin) < 0.1, rate


@pytest.mark.parametrize("sets, text", [
    (["analyses.margins.times_s=[500.0]"], "outside analyses.margins.flight_points"),
    (["vehicle.sensors.imu.station_m=5.8", "analyses.margins.flight_points={time_s: "
      "[250.0], velocity_m_s: [4000.0], dynamic_pressure_Pa: [10.0], mach: [12.0]}"],
     "vehicle.sensors.imu.blend.station_m = 11.5 m is off the vehicle at t = 250 s (the parts "
     "still attached span 5.5..11.2 m)"),
    (["vehicle.sensors.imu={station_m: 5.8}", "analyses.margins.flight_points={time_s: "
      "[250.0], velocity_m_s: [4000.0], dynamic_pressure_Pa: [10.0], mach: [12.0]}"],
     "vehicle.sensors.rate_gyro.station_m = 20.25 m is off the vehicle at t = 250 s"),
    (["vehicle.sensors.rate_gyro.blend.weight=[0.3]"], "weight has 1 values for 8 times"),
    (["vehicle.sensors.rate_gyro.blend.station_m=40.0"], "the blended rate gyro"),
    (["vehicle.sensors.imu.blend.station_m=-1.0"], "the blended IMU"),
    (["vehicle.sensors.imu.blend.time_s=[20.0, 20.0]"],
     "time_s must be strictly increasing (20.0 is followed by 20.0)"),
    (["vehicle.sensors.imu={station_m: 5.8}", "vehicle.sensors.rate_gyro={station_m: 5.8, "
      "blend: {station_m: 12.0, time_s: [250.0], weight: [0.5]}}",
      "analyses.margins.flight_points={time_s: [250.0], velocity_m_s: [4000.0], "
      "dynamic_pressure_Pa: [10.0], mach: [12.0]}"],
     "vehicle.sensors.rate_gyro.blend.station_m = 12 m is off the vehicle at t = 250 s"),
    (["vehicle.dispersions.wobble={kind: uniform, range_fraction: 0.1}"],
     "unknown dispersion 'wobble'; the model understands mass"),
    (["vehicle.dispersions.mass={kind: normal, sigma_fraction: -0.1}"], "sigma_fraction"),
    (["vehicle.autopilot.filters.attitude.0.zeta_n=-0.05"], "zeta_n"),
])
def test_bad_input_exit_2(tmp_path, sets, text):
    args = ["margins", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path), "--set", TABLE,
            "--set", NO_TIMES, "--no-plots", "--quiet"]
    for s in sets:
        args += ["--set", s]
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert text in r.output
    assert "line" in r.output or "--set" in r.output
    assert not list(tmp_path.glob("*.h5"))


def test_pade_order_follows_the_band_with_loop_gain():
    """A dispersed shipped loop at t = 100 s has a phase-stabilised bending mode at 85 rad/s,
    where omega x delay = 3.4: Pade orders 1-3 put a closed-loop pair there in the right
    half-plane, orders 4-11 do not, and neither does the Nyquist count. The verdict must be
    the converged one (checked here against order 12 with python-control)."""
    import control

    from launcher_cli.model.flight_point import Conditions, flight_points
    from launcher_cli.model.vehicle import autopilot_at
    from launcher_cli.physics.pitch_loop import disperse, loop

    cfg = load_config(CONFIGS / "launcher.yaml").config
    fp = flight_points(cfg, [Conditions(100.0, 1698.7, 2614.7, 5.198, 1.95e6)])[0]
    vals = {"mass": 0.06, "normal_force_slope": -0.3, "control_effectiveness": 0.3,
            "bending_frequency": 0.15}
    sys = loop(disperse(fp, vals, 30.4), autopilot_at(cfg, fp))
    rep = loop_margins((sys.A, sys.B, sys.C, sys.D), sys.delay)
    num, den = control.pade(sys.delay, 12)
    cl = control.feedback(control.series(control.ss(control.tf(num, den)), sys.to_control()),
                          1).poles()
    assert rep.stable == bool(np.all(cl.real < 0))
    assert rep.n_unstable_closed_loop == int(np.sum(cl.real > 0))
    assert rep.pade_order >= 4


def test_readme_margins_examples_run(monkeypatch):
    """The Python examples of the margins page (docs/margins.md) run as written."""
    import re

    from .conftest import ROOT

    section = (ROOT / "docs" / "margins.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) >= 2
    monkeypatch.chdir(ROOT)
    for code in blocks:
        exec(compile(code, "docs/margins.md", "exec"), {"print": lambda *a, **k: None})


def test_margins_file_opens_as_labelled_arrays(run_dir):
    """The results contract: xarray + h5netcdf open every group; the margins are labelled
    by flight time, case and mode (dimension scales)."""
    from .test_hardening import open_groups

    g = open_groups(run_dir / "margins.h5")
    m = g["/margins"]
    assert m["phase_margin"].dims == ("time", "case_names")
    assert m["mode_peak_gain"].dims == ("time", "case_names", "mode_names")
    assert m["pass"].dims == ("time", "case_names", "requirement_names")
    assert str(m["case_names"].values[0]) == "nominal"
    assert m["delay_margin"].attrs["units"] == "s"
    assert g["/margins/discrete"]["stable"].shape == m["stable"].shape


@pytest.mark.parametrize("sets", [
    [],                                            # shipped: both blended alike
    ["vehicle.sensors.rate_gyro.blend={station_m: 14.0, time_s: [20.0, 100.0], "
     "weight: [0.6, 0.2]}"],                       # each channel its own partner and schedule
    ["vehicle.sensors.imu.blend=null"],
    ["vehicle.sensors.imu=null"],                  # the rate gyro (and its blend) is the IMU
    ["vehicle.sensors.rate_gyro=null"],            # the IMU (and its blend) gives the rate
])
def test_blended_sensors_slopes_against_the_nodal_shape(sets):
    """``vehicle.sensors.<imu|rate_gyro>.blend``: a sensor's slope is (1 - w) Z'(x_sensor) +
    w Z'(x_blend), w interpolated in the schedule; a sensor standing in for a missing one
    brings its blend.  Reference: each mode's slope at the stations by central differences of
    the nodal mode shape of ``lvdyn modes`` (np.gradient, interpolated), not its Hermite slope
    field; tolerance 2 % of the largest slope at the stations involved.  The shipped schedule
    cancels the first mode's blended slope to 5 % of the single sensor's at every margins
    slice."""
    from launcher_cli.analyses.modes import compute_modes
    from launcher_cli.model.flight_point import Conditions, flight_points

    cfg = load_config(CONFIGS / "launcher.yaml", sets).config
    sens = cfg.vehicle.sensors
    channels = {"imu_slope": sens.imu or sens.rate_gyro,
                "gyro_slope": sens.rate_gyro or sens.imu}
    times = [20.0, 51.0, 66.0, 100.0]              # 66 s lies between schedule points
    conds = [Conditions(t, 500.0, 30000.0, 1.5) for t in times]
    pts = flight_points(cfg, conds, n_modes=2, slosh=False)
    res = compute_modes(cfg.vehicle, times, 2, cfg.analyses.margins.element_length_m)
    for k, (t, fp) in enumerate(zip(times, pts, strict=True)):
        sl = res.slices[k]
        for j, m in enumerate(fp.modes):
            def slope(x, j=j, sl=sl):
                return float(np.interp(x, sl.nodes, np.gradient(sl.shape[j], sl.nodes)))
            for field, g in channels.items():
                xs = [g.station_m] + ([g.blend.station_m] if g.blend is not None else [])
                w = 0.0 if g.blend is None else float(np.interp(t, g.blend.time_s,
                                                                g.blend.weight))
                ref = (1 - w) * slope(xs[0]) + w * slope(xs[-1])
                scale = max(abs(slope(x)) for x in xs)
                assert abs(getattr(m, field) - ref) <= 0.02 * scale, (field, t, j)
                if not sets and j == 0 and t in g.blend.time_s:
                    assert abs(getattr(m, field)) <= 0.05 * abs(slope(g.station_m)), t


# ----------------------------------------------------------------------------- messages, plots
def test_summary_states_the_shortfall_and_how_each_mode_is_judged():
    """The summary's requirement lines against values computed here from the stored
    datasets of the same run: the worst judged margin (the sampled bending-free loop's
    minimum over the cases), its shortfall ``limit - worst`` (printed to 3 significant
    digits: exact to that rounding), and a mode whose peak is above 0 dB said to be judged
    by its phase margin (the smallest stored sampled-loop phase margin of that mode)."""
    from launcher_cli.analyses.margins import run as run_margins

    at_72 = ("analyses.margins.flight_points={time_s: [72.0], velocity_m_s: [938.0], "
             "dynamic_pressure_Pa: [45000.0], mach: [2.9]}")
    loaded = load_config(CONFIGS / "launcher.yaml", [at_72, NO_TIMES] + SMALL_DISPERSIONS)
    out = run_margins(loaded)
    lines = {ln.split()[1].rstrip(":"): ln for ln in out.summary
             if ln.strip().split()[:1] in (["pass"], ["FAIL"])}
    d = out.datasets
    lim = float(d["/margins/requirements/limit"].data[4])
    worst = float(np.nanmin(d["/margins/discrete/rigid_body/rigid_delay_margin"].data))
    assert worst < lim                       # the shipped loop misses it at 72 s
    line = lines["rigid_delay_margin"]
    assert line.lstrip().startswith("FAIL")
    assert f"worst {worst:.4g} s" in line
    assert f"{lim - worst:.3g} s below the limit {lim:g} s" in line
    modes = list(d["/margins/mode_names"].data)
    j = modes.index("slosh_oxidiser")
    peak = d["/margins/discrete/mode_peak_gain"].data[:, :, j]
    pm = d["/margins/discrete/mode_phase_margin"].data[:, :, j]
    assert (peak > 0).all()                  # phase-stabilised in every case
    line = lines["mode:slosh_oxidiser"]
    assert "phase-stabilised" in line and "judged by its phase margin" in line
    assert f"smallest {np.nanmin(pm):.1f} deg" in line and "-6 dB" not in line
    assert lines["stable"].split(":")[1].strip().startswith("closed loop")
    assert "limit 1" not in lines["stable"]


@pytest.mark.parametrize("phase", [np.linspace(-2500.0, 500.0, 301), np.array([-180.0, 0.0,
                                                                                -360.0])])
def test_wrapped_phase_lies_in_its_window_and_is_congruent(phase):
    """wrap_phase against the definition: in [-360, 0) and equal to the input modulo 360
    (1e-9 deg: a subtraction of multiples of 360 from numbers below 3000)."""
    from launcher_cli.io.margins_plots import PHASE_WINDOW, wrap_phase

    w = wrap_phase(phase)
    assert (w >= PHASE_WINDOW[0]).all() and (w < PHASE_WINDOW[1]).all()
    turns = (phase - w) / 360.0
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)


def test_plots_and_report_show_the_verdicts_numbers(run_dir):
    """The figures' envelope is the min/max over the cases of the stored per-case values
    the verdict judges (the sampled bending-free loop's, exact: a min and max of the same
    numbers); the report's sampled-loop table fills 'all met' from /margins/pass and its
    criteria name the loop judged."""
    from launcher_cli.io.margins_plots import group_getter, margin_envelope
    from launcher_cli.io.report import Section
    from launcher_cli.io.report_sections import read_margins

    with h5py.File(run_dir / "margins.h5") as f:
        get = group_getter(f["/margins"])
        for name in ("aero_gain_margin", "rigid_gain_margin", "phase_margin",
                     "rigid_delay_margin"):
            v, lo, hi = margin_envelope(get, name)
            stored = f[f"/margins/discrete/rigid_body/{name}"][()]
            np.testing.assert_array_equal(v, stored)
            with np.errstate(all="ignore"):
                np.testing.assert_array_equal(lo, np.nanmin(stored, axis=1))
                np.testing.assert_array_equal(hi, np.nanmax(stored, axis=1))
        sec = Section("margins", "launcher.yaml", "margins")
        read_margins(f, sec)
        passed = f["/margins/pass"][()].all(axis=(1, 2))
        passed_c = f["/margins/pass_continuous"][()].all(axis=(1, 2))
    tables = {t.caption.split(" ")[0]: t for t in sec.tables}
    for key, ok in (("Sampled", passed), ("Continuous", passed_c)):
        col = [row[-1] for row in tables[key].rows]
        assert col == ["pass" if x else "fail" for x in ok], key
    crit = {v.requirement: v.criterion for v in sec.verdicts}
    assert all("(sampled loop)" in c for c in crit.values())
    assert "phase-stabilised" in crit["mode:slosh_oxidiser"]
    assert "bending modes removed" in crit["phase_margin"]
    assert len(sec.figures) >= 4                  # margins, mode peaks, Nichols, Bode
