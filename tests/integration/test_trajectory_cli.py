"""``lvdyn trajectory`` end to end (typer's CliRunner): the shipped ascent's results
contract, bad input, ``modes`` and ``margins`` taking their slices from the trajectory file;
the 6-DOF physics against its references in-process is tests/unit/test_trajectory.py.

References and tolerances:

- test_shipped_ascent_results_contract: the layout (shapes per time sample, one sample per
  time stamp, the events named); the quaternion's norm 1 to 1e-12 (rounding of the
  normalised state); the orbit within 25 km and 0.5 deg of the paper's 700 km / 98.2 deg
  target (the guidance's accuracy on this vehicle); lift-off mass within 1 % of 135.6 t.
- test_trajectory_file_opens_as_labelled_arrays: the declared layout (``units``,
  dimensions); exact.
- test_modes_take_their_time_slices_from_the_trajectory: the (patched) flight-condition
  times; exact.
- test_margins_take_their_flight_points_from_the_trajectory_file: ``np.interp`` of the
  file's dynamic pressure at the slice times, 1e-12 relative (the same interpolation of the
  same numbers); a file of another vehicle is exit 2 naming the differing key.
- the bad-input and exit-code tests: the contract of docs/errors.md (exit 2, one line naming
  the key or ``--set``, nothing written; exit 1 naming what failed); exact (exit codes and
  messages).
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
