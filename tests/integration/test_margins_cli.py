"""The CLI runs (typer's CliRunner) of the tests below; the in-process tests are in
tests/unit/test_margins.py.  References and tolerances:

``lvdyn margins`` end to end: results contract, cases, requirements, bad input.

Tolerances and equalities:

- test_stored_loop_reproduces_the_stored_margins: our engine on the stored matrices against
  the stored margins; 1e-9 relative / absolute, the engine's accuracy (crossings refined to
  machine precision; our two engines agree to it, test_loop_margins.py), what another
  tool's evaluation of the same loop may differ by (here the same computation in the same
  process: measured identical).
- test_delay_requirement_judges_the_configured_crossings: the stored crossings' minimum;
  1e-12 (a minimum of the same stored numbers: exact, measured identical).
- test_plots_and_report_show_the_verdicts_numbers: the stored per-case values (min/max,
  pass flags); exact.
- test_stored_sampled_response_is_the_stored_sampled_loop: the sampled loop's stored
  frequency response (Bode/Nichols) against python-control's evaluation of the stored
  discrete matrices at z = exp(j omega dt), every 10th grid point below Nyquist; tolerance
  the conditioning of the evaluation itself: the forward error bound of a backward-stable
  solve of (zI - A) x = B on the balanced system (scipy's matrix_balance: the response is
  invariant under that similarity, its condition number is the problem's, not the state
  scaling's), 2 n cond eps ||C|| ||x|| / |L| for both sides, plus the dB and degree round
  trip 4 eps (|phase| + |gain| ln10/20); measured within 1e-7 of that bound (1e-9 .. 2e-5).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from launcher_cli.cli import app
from launcher_cli.physics.margins import loop_margins

from ..conftest import CONFIGS
from ..unit.test_margins import NO_TIMES, SMALL_DISPERSIONS

runner = CliRunner()
TABLE = ("analyses.margins.flight_points={time_s: [30.0, 72.0, 100.0], velocity_m_s: "
         "[300.0, 938.0, 1600.0], dynamic_pressure_Pa: [30000.0, 45000.0, 20000.0], "
         "mach: [0.9, 2.9, 5.0]}")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("margins")
    sets = [x for d in SMALL_DISPERSIONS for x in ("--set", d)]
    r = runner.invoke(app, ["margins", str(CONFIGS / "launcher.yaml"), "--out", str(out),
                            "--set", TABLE, "--set", NO_TIMES, "--quiet"] + sets)
    assert r.exit_code == 0, r.output
    return out


def test_stored_sampled_response_is_the_stored_sampled_loop(run_dir):
    import control
    from scipy.linalg import matrix_balance

    eps = np.finfo(float).eps
    with h5py.File(run_dir / "margins.h5") as f:
        for k in range(len(f["/margins/time"])):
            s, g = f[f"/margins/slices/{k}/sampled"], f[f"/margins/frequency_response/{k}"]
            a, b, c, d, dt, delay = (s[x][()] for x in ("A", "B", "C", "D", "dt", "delay"))
            w, gain, phase = g["omega"][()], g["sampled_gain_db"][()], g["sampled_phase_deg"][()]
            assert np.all(np.isnan(gain[w >= np.pi / dt])), "NaN above the Nyquist frequency"
            assert np.all(np.isfinite(gain[w < np.pi / dt]))
            ref_sys = control.ss(a, b[:, :1], c[:1], d[:1, :1], dt)
            n = len(a)
            _, (scale, _) = matrix_balance(a, permute=False, separate=True)
            ab, bb, cb = a * scale[None, :] / scale[:, None], b[:, 0] / scale, c[0] * scale
            for i in np.flatnonzero(np.isfinite(gain))[::10]:
                z = np.exp(1j * w[i] * dt)
                ref = complex(ref_sys(z)) * np.exp(-1j * w[i] * delay)
                ours = 10 ** (gain[i] / 20) * np.exp(1j * np.radians(phase[i]))
                m = z * np.eye(n) - ab
                x = np.linalg.solve(m, bb)
                amp = np.linalg.norm(cb) * np.linalg.norm(x) / abs(cb @ x + d[0, 0])
                tol = 2 * 2 * n * np.linalg.cond(m) * eps * amp + 4 * eps * (
                    abs(np.radians(phase[i])) + abs(gain[i]) * np.log(10) / 20)
                assert abs(ours - ref) <= tol * abs(ref), (k, w[i], abs(ours - ref) / abs(ref))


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


def test_readme_margins_examples_run(monkeypatch):
    """The Python examples of the margins page (docs/margins.md) run as written."""
    import re

    from ..conftest import ROOT

    section = (ROOT / "docs" / "margins.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) >= 2
    monkeypatch.chdir(ROOT)
    for code in blocks:
        exec(compile(code, "docs/margins.md", "exec"), {"print": lambda *a, **k: None})


def test_margins_file_opens_as_labelled_arrays(run_dir):
    """The results contract: xarray + h5netcdf open every group; the margins are labelled
    by flight time, case and mode (dimension scales)."""
    from .test_results_files import open_groups

    g = open_groups(run_dir / "margins.h5")
    m = g["/margins"]
    assert m["phase_margin"].dims == ("time", "case_names")
    assert m["mode_peak_gain"].dims == ("time", "case_names", "mode_names")
    assert m["pass"].dims == ("time", "case_names", "requirement_names")
    assert str(m["case_names"].values[0]) == "nominal"
    assert m["delay_margin"].attrs["units"] == "s"
    assert g["/margins/discrete"]["stable"].shape == m["stable"].shape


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
