"""The CLI runs (typer's CliRunner) of the tests below; the in-process tests are in
tests/unit/test_trajectory.py.  The references and tolerances of both modules:

6-DOF trajectory: rocket equation, torque-free motion, orbits with and without J2,
US76 against published values, attitude algebra against scipy, geodetic against pymap3d,
the shipped ascent, bad input; the physics tests run on both right-hand sides (the readable
reference ``physics.flight.reference.rhs`` and the compiled ``physics.flight.compiled``),
and the compiled path flies the reference's ascent.  The kernels both share (geodetic,
atmosphere, gravity, quaternion, interpolation) are each tested against an independent
implementation (pymap3d, fluids, closed-form orbits, scipy's Rotation, numpy).

Tolerances against a reference (u = machine epsilon):

- test_rocket_equation_..., test_torque_free_axisymmetric_body, test_point_mass_orbit_...,
  test_attitude_kinematics_...: scipy's DOP853 at rtol 1e-12 on our right-hand sides
  against closed forms; the stated rtol per step accumulates over the 9..1188 steps to
  ~N rtol (at most 1.2e-9); 1e-9 relative (1e-8 absolute on w, 1e-9 on the DCM); measured
  at most 2e-11.
- test_j2_nodal_regression_...: 1 %, the first-order secular J2 rate against the
  orbit-averaged drift of the integrated orbit (measured 1.5e-4).
- test_us76_against_published_table: the table's printed digits, 1e-3 (speed of sound
  1e-4).
- test_us76_kernel_matches_fluids: ``fluids.ATMOSPHERE_1976`` (an independent
  implementation of the same formulas, run by numpy with its own SIMD exp/log/power, chosen
  by the CPU) against the compiled kernel (libm): a few ulps times the exponents (<= 34),
  below 1e-14; 1e-13.
- test_quaternion_algebra_against_scipy_rotation: scipy's Rotation, products of unit
  quaternion components (a few u); atol 1e-14 (with assert_allclose's default rtol 1e-7).
- test_fast_geodetic_matches_pymap3d: pymap3d's forward map is a closed form (error ~u R =
  1e-9 m, 1e-16 rad), so the tolerances (1e-9 deg, 1 mm) are our closed-form inverse's;
  the compiled kernel and its Python (``py_func``) run: the same IEEE operations, equal.
- test_interpolation_kernel_is_numpys_interp: ``np.interp`` itself; equal to the bit (the
  kernel repeats numpy's arithmetic, which the compiled tables rely on to agree with the
  reference's ``np.interp`` tables).
- test_guidance_layout_round_trips: the laws themselves: a law rebuilt from its packed
  vector (``unpack``) packs to the same vector and commands the same frame (equal: the
  same numbers in the same code).
- test_pymap3d_against_published_wgs84_values: the published constants' digits (1e-4 m, and
  1e-6 m for a); pymap3d's inverse at the pole (iterative, used by physics.earth) to the 1 mm
  the trajectory needs, not to its last digits (measured 1.8e-7 m).
- test_the_compiled_path_flies_the_reference_ascent: fixed-step RK4, so the step times do
  not depend on the right-hand side: exactly equal on any machine; states 1e-6 m, 1e-9 rad
  (the two right-hand sides agree to rounding, amplified by the ascent).
- test_compiled_dop853_is_scipys_dop853: the same algorithm: equal evaluation counts as
  long as no step's error norm lies within the estimate's rounding of the acceptance
  threshold 1 (the step times differ by 1.3e-5 relative, i.e. error norms by ~1e-4; the
  nearest norm to 1 is 1.6e-2 away, measured); times 1e-4, states 1e-6 m.
- test_compiled_integrator_stops_at_the_ground_like_scipy: the ground times (54.234151,
  54.234149 s) differ by 2.6e-6 s, 8.5e-4 s from a 0.01 s rounding boundary of the message.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

import launcher_cli.model.ascent as ASC
from launcher_cli.cli import app

from ..conftest import CONFIGS

runner = CliRunner()


@pytest.fixture(scope="module")
def ascent(tmp_path_factory):
    out = tmp_path_factory.mktemp("traj")
    r = runner.invoke(app, ["trajectory", str(CONFIGS / "launcher.yaml"), "--out", str(out),
                            "--no-plots", "--quiet"])
    assert r.exit_code == 0, r.output
    return out / "trajectory.h5"


def test_shipped_ascent_results_contract(ascent):
    with h5py.File(ascent) as f:
        t = f["/trajectory/time"][()]
        assert np.all(np.diff(t) > 0), "one sample per time stamp (events included)"
        for k, shape in (("position_eci", (len(t), 3)), ("velocity_eci", (len(t), 3)),
                         ("quaternion", (len(t), 4)), ("omega_body", (len(t), 3))):
            assert f[f"/trajectory/{k}"].shape == shape
        q = f["/trajectory/quaternion"][()]
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        qbar = f["/trajectory/dynamic_pressure"][()]
        assert 2e4 < qbar.max() < 1e5                 # tens of kPa for this class
        alt = f["/trajectory/altitude"][()]
        assert alt.min() > -1.0 and alt.max() > 150e3
        names = [n.decode() for n in f["/trajectory/events/name"][()]]
        assert "stage1 burn-out" in names and "apogee" in names
        assert "upper-module cut-off (circular)" in names
        # the paper's mission: the orbit reached against the 700 km, 98.2 deg target
        per = f["/trajectory/orbit/perigee_altitude_m"][()]
        apo = f["/trajectory/orbit/apogee_altitude_m"][()]
        inc = np.degrees(f["/trajectory/orbit/inclination_rad"][()])
        assert abs(per - 700e3) < 25e3 and abs(apo - 700e3) < 25e3, (per, apo)
        assert abs(inc - 98.2) < 0.5
        pitch = np.degrees(f["/trajectory/pitch_angle"][()])
        # vertical on the pad; at cut-off within 30 deg of the horizontal (v_go steering
        # also removes radial velocity, 15.6 deg here)
        assert pitch[0] == pytest.approx(90.0, abs=0.5) and abs(pitch[-1]) < 30.0
        m = f["/trajectory/mass"][()]
        assert m[0] == pytest.approx(135.6e3, rel=0.01) and 1.5e3 < m[-1] < 3e3
        for k in ("perigee_altitude_m", "apogee_altitude_m", "inclination_rad"):
            assert f"/trajectory/orbit/{k}" in f
        fc = f["/trajectory/flight_conditions"]
        assert fc["mu_alpha"].attrs["units"] == "s-2"
        assert len(fc["time"]) > 10
        # max qbar is among the flight-condition times
        assert np.min(np.abs(fc["time"][()] - t[np.argmax(qbar)])) < 0.6


@pytest.mark.parametrize("sets, text", [
    (["vehicle.stages.0.motor.thrust_vac_N.time_s=[0.0, 5.0, 3.0, 40.0, 70.0, 95.0, 105.0, "
      "110.0]"], "monotonic"),
    (["vehicle.stages.1.propellant_mass_kg=-5.0"], "propellant_mass_kg"),
    (["vehicle.fairing.jettison_time_s=-3.0"], "jettison_time_s"),
    (["mission.launch_site.latitude_deg=95.0"], "latitude_deg"),
    (["mission.guidance.vertical_rise_s=-1.0"], "vertical_rise_s"),
])
def test_bad_input_exit_2(tmp_path, sets, text):
    args = ["trajectory", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path)]
    for s in sets:
        args += ["--set", s]
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert text in r.output
    assert not (tmp_path / "trajectory.h5").exists()


def test_modes_take_their_time_slices_from_the_trajectory(tmp_path, monkeypatch):
    """modes with times_from: trajectory uses the flight-condition times (here patched to
    a short list so the test does not fly the ascent twice)."""
    import launcher_cli.model.ascent_history as AH

    monkeypatch.setattr(ASC, "fly", lambda loaded: None)
    monkeypatch.setattr(AH, "flight_conditions",
                        lambda loaded, res: {"time": np.array([0.0, 51.0])})
    r = runner.invoke(app, ["modes", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path),
                            "--quiet", "--no-plots",
                            "--set", "analyses.modes.times_from=trajectory",
                            "--set", "analyses.modes.element_length_m=0.5"])
    assert r.exit_code == 0, r.output
    with h5py.File(tmp_path / "modes.h5") as f:
        np.testing.assert_array_equal(f["/modes/time"][()], [0.0, 51.0])


def test_margins_take_their_flight_points_from_the_trajectory_file(ascent, tmp_path):
    """``lvdyn margins --trajectory FILE``: the slices are the file's flight-condition times
    at its conditions; a file of another vehicle is exit 2 naming the first differing key."""
    args = ["margins", str(CONFIGS / "launcher.yaml"), "--trajectory", str(ascent),
            "--set", "analyses.margins.vertices=false", "--set",
            "analyses.margins.times_s=[20.0, 60.0]", "--no-plots", "--quiet"]
    r = runner.invoke(app, args + ["--out", str(tmp_path / "ok")])
    assert r.exit_code == 0, r.output
    with h5py.File(ascent) as f:
        t, q = f["/trajectory/time"][()], f["/trajectory/dynamic_pressure"][()]
    with h5py.File(tmp_path / "ok" / "margins.h5") as f:
        np.testing.assert_allclose(f["/margins/time"][()], [20.0, 60.0])
        for k, tt in enumerate((20.0, 60.0)):
            qs = f[f"/margins/slices/{k}"].attrs["dynamic_pressure_Pa"]
            assert qs == pytest.approx(np.interp(tt, t, q), rel=1e-12)
    r = runner.invoke(app, args + ["--out", str(tmp_path / "bad"), "--set",
                                   "vehicle.payload.mass_kg=1400.0"])
    assert r.exit_code == 2, r.output
    assert "different vehicle" in r.output and "vehicle.payload.mass_kg" in r.output
    assert not (tmp_path / "bad" / "margins.h5").exists()


def test_trajectory_file_opens_as_labelled_arrays(ascent):
    """The results contract: the time histories carry /trajectory/time as a dimension scale
    (xarray + h5netcdf open the group as labelled arrays)."""
    import xarray as xr

    with xr.open_dataset(ascent, engine="h5netcdf", group="/trajectory",
                         phony_dims="sort") as ds:
        assert ds["altitude"].dims == ("time",)
        assert ds["position_eci"].shape[1] == 3        # components: phony dims
        assert ds["altitude"].attrs["units"] == "m"
    with xr.open_dataset(ascent, engine="h5netcdf", group="/trajectory/flight_conditions",
                         phony_dims="sort") as ds:
        assert ds["dynamic_pressure"].dims == ("time",)
