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
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from launcher_cli.analyses import margins as M
from launcher_cli.cli import app
from launcher_cli.config import load_config
from launcher_cli.physics.margins import loop_margins

from .conftest import CONFIGS

runner = CliRunner()
TABLE = ("analyses.margins.flight_points={time_s: [30.0, 72.0, 100.0], velocity_m_s: "
         "[300.0, 938.0, 1600.0], dynamic_pressure_Pa: [30000.0, 45000.0, 20000.0], "
         "mach: [0.9, 2.9, 5.0]}")
NO_TIMES = "analyses.margins.times_s=null"     # the table's own times


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("margins")
    r = runner.invoke(app, ["margins", str(CONFIGS / "launcher.yaml"), "--out", str(out),
                            "--set", TABLE, "--set", NO_TIMES, "--quiet"])
    assert r.exit_code == 0, r.output
    return out


def test_results_contract(run_dir):
    with h5py.File(run_dir / "margins.h5") as f:
        assert f.attrs["filetype"] == "lvdyn/margins"
        t = f["/margins/time"][()]
        names = [n.decode() if isinstance(n, bytes) else n for n in f["/margins/case_names"][()]]
        nt, nc = len(t), len(names)
        assert nt == 3 and names[0] == "nominal"
        # four dispersions in the shipped vehicle: 2^4 vertices and the nominal
        assert nc == 17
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
    """``requirements.delay_margin_crossings``: the default judges the rigid-body delay margin
    (rigid-band and drift crossings); the pass flags stored in the file follow it exactly,
    and never the every-crossing minimum where the two differ (reference: the stored
    crossings, each with DM = PM / w, classified by their stored source)."""
    with h5py.File(run_dir / "margins.h5") as f:
        g = f["/margins"]
        names = [n.decode() if isinstance(n, bytes) else n for n in g["requirement_names"][()]]
        assert "rigid_delay_margin" in names and "delay_margin" not in names
        j = names.index("rigid_delay_margin")
        lim = float(g["requirements/limit"][j])
        rigid, every = g["rigid_delay_margin"][()], g["delay_margin"][()]
        ok = np.where(np.isfinite(rigid), rigid >= lim, True)
        np.testing.assert_array_equal(g["pass"][:, :, j], ok)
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
    base = ["margins", str(CONFIGS / "launcher.yaml"), "--set", TABLE, "--set", NO_TIMES,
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
            ("mode_peak_gain_db", 0.0))]
    r = runner.invoke(app, loose)
    with h5py.File(tmp_path / "b" / "margins.h5") as f:
        stable = f["/margins/stable"][()]
        crossover = np.isfinite(f["/margins/phase_margin"][()])
    # what no limit relaxes: closed-loop stability and a rigid-body crossover to take the
    # phase margin at (a missing one fails, README "Requirements")
    assert r.exit_code == (0 if stable.all() and crossover.all() else 3), r.output


def test_vertices_and_monte_carlo_cases_are_seeded_and_stable():
    loaded = load_config(CONFIGS / "launcher.yaml", ["analyses.margins.monte_carlo=5",
                                                     "analyses.margins.seed=7"])
    v, st = loaded.config.vehicle, loaded.config.analyses.margins
    cases = M.design_cases(v, st, loaded.where)
    assert [c[0] for c in cases[:2]] == ["nominal", "vertex----"]
    assert len(cases) == 1 + 16 + 5
    # the vertices sit at +-range (uniform) and +-3 sigma (normal)
    assert cases[1][1]["normal_force_slope"] == pytest.approx(-0.3)
    assert cases[1][1]["mass"] == pytest.approx(-0.06)
    again = M.design_cases(v, st.model_copy(update={"monte_carlo": 9}), loaded.where)
    # a Monte Carlo case does not depend on how many cases there are (SeedSequence.spawn)
    assert again[17:22] == cases[17:22]
    other = M.design_cases(v, st.model_copy(update={"seed": 8}), loaded.where)
    assert other[17] != cases[17]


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
    for rate in (50.0, 200.0, 800.0, 3200.0):
        ap = autopilot_at(cfg, fp)
        ap = type(ap)(ap.attitude_gain, ap.rate_gain, ap.attitude_filter, ap.rate_filter, rate,
                      ap.computation_delay)
        c = loop_margins(loop(fp, ap).to_control(), loop(fp, ap).delay)
        d_sys = discrete_loop(fp, ap)
        d = discrete_loop_margins((d_sys.A, d_sys.B, d_sys.C, d_sys.D), d_sys.dt)
        diffs.append(abs(c.phase_margin - d.phase_margin))
    # second order in dt (the half-sample delay is the first-order term): each 4x faster
    # sampling divides the difference by about 16 (measured 48, 18, 16); at least 5 here
    assert all(b < a / 5 for a, b in zip(diffs, diffs[1:], strict=False)), diffs
    assert diffs[-1] < 0.1                         # degrees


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
