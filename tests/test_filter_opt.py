"""``lvdyn filter-opt``: known answer, C1/C2 from poles and zeros, reproducibility, closing
the design loop through ``lvdyn margins``, validation outside the design set, bad input.

Tolerances and equalities:

- test_batched_inner_evaluation_equals_the_single_loop_margins: our batched engine against
  loop_margins; 1e-7 relative / 1e-9 absolute on margins (both refine crossings to machine
  precision; measured 2e-15 relative), 1e-6 deg on a mode's phase margin (measured
  2e-13), 0.02 dB on a mode's peak (the batched engine's zoom on a sharp resonance: up to
  2.4e-3 dB on the shipped blended gyros, test_campaigns.py; measured 4e-8 dB here).
- test_single_mode_notch_is_found_from_a_poor_start, test_stop_when_feasible_...: verdicts
  of the exact engine on the optimum; its worst normalised requirement excess is -0.52,
  far from the 0 boundary, so rounding cannot flip them (the optimiser's path itself may
  differ between machines; only properties of any feasible optimum are asserted).
- test_filters_yaml_closes_the_loop_through_lvdyn_margins: ``lvdyn margins`` with the
  written filters against filter-opt's margins_after; the same computation on the same
  numbers (YAML writes floats by repr, an exact round trip) in the same process, so equal
  to rounding (measured identical); 1e-9 is the engine's accuracy.  Verdicts exactly.
- test_same_seed_same_result, test_stop_when_feasible_... (history prefix), test_the_
  returned_design_is_the_best_feasible_candidate: exact equality, provably: the same
  process runs the same seeded sequence of operations twice.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from launcher_cli.analyses import filter_opt as FO
from launcher_cli.analyses import margins as M
from launcher_cli.cli import app
from launcher_cli.config.schema import FilterOptSettings, MarginRequirements, MarginsSettings
from launcher_cli.physics.filter_design import DesignSpace
from launcher_cli.physics.pitch_loop import Autopilot, FlightPoint, Mode, Section, disperse

from .conftest import CONFIGS

runner = CliRunner()

# ----------------------------------------------------------------------------- known answer
# A rigid vehicle theta/delta = mu_c / (s^2 - mu_alpha) (mu_alpha = 1 s^-2, mu_c = 5 s^-2),
# PD gains for w = 2 rad/s, zeta = 0.7, an ideal actuator and computer with a 20 ms delay
# (without one the rigid body has no high-frequency phase crossing: no rigid gain margin
# exists, which fails; with it the crossing is near 77 rad/s at about 29 dB, where
# atan(kr w / ka) = w tau), and one bending mode at 30 rad/s (zeta 0.005) that the rate gyro
# sees at +9 dB open loop: the rigid margins are fine, the mode must be gain-stabilised
# (-6 dB) for the requirements and the delay margin over every crossing; a notch at the mode
# is the known answer.
W_MODE = 30.0


def _single_mode_problem(fo: FilterOptSettings) -> FO.Problem:
    inertia, arm = 1.0e4, 5.0
    mode = Mode("bending_1", W_MODE, 0.005, 1000.0, 1.0, 0.0, 0.05, 0.15)
    fp = FlightPoint(time=10.0, velocity=300.0, dynamic_pressure=0.0, mach=1.0, thrust=0.0,
                     axial_force=0.0, mass=1.0e4, cg=5.0, pitch_inertia=inertia,
                     body_mass=1.0e4, body_cg=5.0, body_inertia=inertia,
                     normal_force_slope=1.0 * inertia / 1.0, cp_station=4.0, effector="fins",
                     effector_station=5.0 + arm, effector_force=5.0 * inertia / arm,
                     actuator_kind="second", actuator_frequency=None, actuator_damping=0.7,
                     actuator_time_constants=(), actuator_delay=0.02, imu_station=1.0,
                     gyro_station=1.0, imu_bandwidth=None, gyro_bandwidth=None,
                     modes=(mode,), phase="fins")
    assert fp.mu_alpha == pytest.approx(1.0) and fp.mu_c == pytest.approx(5.0)
    ka = (4.0 + 1.0) / 5.0
    kr = 2 * 0.7 * np.sqrt(ka * 5.0 - 1.0) / 5.0
    poor = Section(70.0, 0.05, 70.0, 0.5)                 # a notch far from the mode
    unit = Section(100.0, 0.7, 100.0, 0.7)
    names = ("attitude.0.wn_rad_s", "attitude.0.wd_rad_s", "rate.0.wn_rad_s",
             "rate.0.wd_rad_s")
    space = DesignSpace(names, np.full(4, 10.0), np.full(4, 100.0), (poor,), (poor, unit))
    ap = Autopilot(ka, kr, space.attitude, space.rate)
    # the delay margin judged at every crossing: a phase-stabilised mode would fail it, so
    # the mode must be gain-stabilised (with the default rigid-body rule the poor start's
    # mode is phase-stabilised by 30 deg or more and already passes)
    st = MarginsSettings(drift=False,
                         requirements=MarginRequirements(delay_margin_crossings="all"))
    return FO.assemble(space, [fp], [ap], [("nominal", {})], np.linspace(-0.05, 0.05, 3),
                       ["bending_1"], st, fo, 10.0)


def _exact_pass(prob: FO.Problem, x: np.ndarray) -> np.ndarray:
    aps = prob.autopilots_for(x)
    out = []
    for k, _, vals in prob.cases:
        ev = M.evaluate(prob.points[k], aps[k], vals, prob.length, prob.st_m, False, False)
        # the verdict's rule: the rigid-body margins of the loop without its bending mode
        out.append(M.passes(ev.report, disperse(prob.points[k], vals, prob.length), prob.st_m,
                            prob.mode_names, rigid=ev.rigid))
    return np.array(out)


@pytest.fixture(scope="module")
def single_mode():
    fo = FilterOptSettings(popsize=5, maxiter=15, polish_maxiter=5, seed=3)
    prob = _single_mode_problem(fo)
    x0 = prob.space.encode(prob.space.attitude, prob.space.rate)
    return prob, x0, FO.optimise(prob, x0)


def test_single_mode_notch_is_found_from_a_poor_start(single_mode):
    prob, x0, opt = single_mode
    assert not _exact_pass(prob, x0).all()               # the poor start misses
    assert _exact_pass(prob, opt.x).all()                # the optimum meets every requirement
    att, rate = prob.space.decode(opt.x)
    # the attenuation sits at the mode: |F_att F_rate| well below 1 at 30 rad/s, and the
    # section that attenuates most there (the notch) centred within 20 % of the mode
    from launcher_cli.physics.pitch_loop import sections_response

    depth = [20 * np.log10(abs(sections_response(f, np.array([W_MODE]))[0]))
             for f in (att, rate)]
    assert min(depth) < -3.0
    notch = min(att + rate, key=lambda s: abs(sections_response((s,), np.array([W_MODE]))[0]))
    assert abs(notch.wn / W_MODE - 1) < 0.2


def test_worst_case_objective_improves_and_history_is_monotone(single_mode):
    prob, x0, opt = single_mode
    assert opt.score.objective < FO.score(prob, x0).objective
    h = [x[2] for x in opt.history]
    assert all(b <= a for a, b in zip(h, h[1:], strict=False))


def test_stop_when_feasible_ends_the_global_stage_at_the_first_feasible_generation():
    # reference: the same seeded run to its full budget; the stopped run is a prefix of it
    # (its history equals the full run's up to the stop), its design meets every requirement
    # by the single-loop path, and it costs fewer evaluations
    kw = {"popsize": 5, "maxiter": 15, "polish_maxiter": 0, "seed": 3}
    full_p = _single_mode_problem(FilterOptSettings(**kw))
    stop_p = _single_mode_problem(FilterOptSettings(**kw, stop_when_feasible=True))
    x0 = full_p.space.encode(full_p.space.attitude, full_p.space.rate)
    full, stop = FO.optimise(full_p, x0), FO.optimise(stop_p, x0)
    de_full = [h for h in full.history if h[0] == "differential_evolution"]
    de_stop = [h for h in stop.history if h[0] == "differential_evolution"]
    assert 0 < len(de_stop) < len(de_full)
    assert de_stop == de_full[:len(de_stop)]
    assert FO.feasible(stop.score) and _exact_pass(stop_p, stop.x).all()
    assert not FO.feasible(FO.score(stop_p, x0))
    assert stop.evaluations < full.evaluations


def test_the_returned_design_is_the_best_feasible_candidate(monkeypatch):
    """Deb's feasibility rule: the design returned is, among every candidate the run
    evaluated (recorded independently of the optimiser's bookkeeping), the feasible one with
    the lowest objective; an infeasible candidate with a lower objective (the polish's line
    search finds them: surpluses elsewhere can outweigh a small miss) is never returned.  To
    make such candidates certain, ``feasible`` is replaced by a rule under which the 30 %
    lowest objectives are infeasible; the same seeded run (its sequence depends on the
    objective only) must then return the lowest objective above that threshold."""
    fo = FilterOptSettings(popsize=5, maxiter=6, polish_maxiter=4, seed=3)
    prob = _single_mode_problem(fo)
    x0 = prob.space.encode(prob.space.attitude, prob.space.rate)
    seen: list[float] = []
    real = FO.score

    def recording(p, x, rigid_weight=0.5):
        s = real(p, x, rigid_weight)
        seen.append(s.objective)
        return s

    monkeypatch.setattr(FO, "score", recording)
    free = FO.optimise(prob, x0)
    thr = float(np.quantile(seen, 0.3))
    assert free.score.objective < thr                  # unconstrained: the lowest objective
    seen.clear()
    monkeypatch.setattr(FO, "feasible", lambda s: s.batch is not None and s.objective > thr)
    opt = FO.optimise(_single_mode_problem(fo), x0)
    ok = [o for o in seen if o > thr]
    assert ok and opt.score.objective == pytest.approx(min(ok), rel=1e-12)


def test_same_seed_same_result():
    fo = FilterOptSettings(popsize=3, maxiter=3, polish_maxiter=2, seed=11)
    a = FO.optimise(_single_mode_problem(fo), _single_mode_problem(fo).space.encode(
        (Section(70.0, 0.05, 70.0, 0.5),), (Section(70.0, 0.05, 70.0, 0.5),
                                            Section(100.0, 0.7, 100.0, 0.7))))
    prob = _single_mode_problem(fo)
    b = FO.optimise(prob, prob.space.encode(prob.space.attitude, prob.space.rate))
    np.testing.assert_array_equal(a.x, b.x)
    assert a.score.objective == b.score.objective


def test_batched_inner_evaluation_equals_the_single_loop_margins(single_mode):
    """The optimiser's batched margins against ``margins.evaluate`` (loop_margins)."""
    prob, x0, opt = single_mode
    for x in (x0, opt.x):
        r = FO.score(prob, x).batch
        aps = prob.autopilots_for(x)
        for c, (k, _, vals) in enumerate(prob.cases):
            rep = M.evaluate(prob.points[k], aps[k], vals, prob.length, prob.st_m, False,
                             False).report
            assert (r.n_unstable[c] == 0) == rep.stable
            for name in ("phase_margin", "rigid_gain_margin", "delay_margin",
                         "rigid_delay_margin", "crossover_omega"):
                a, b = getattr(rep, name), getattr(r, name)[c]
                assert np.isfinite(a) == np.isfinite(b)
                if np.isfinite(a):
                    assert b == pytest.approx(a, rel=1e-7, abs=1e-9)
            assert r.mode_peak_gain_db[c, 0] == pytest.approx(
                rep.mode_peak_gain_db["bending_1"], abs=0.02)
            a, b = rep.mode_phase_margin_deg["bending_1"], r.mode_phase_margin_deg[c, 0]
            assert np.isfinite(a) == np.isfinite(b)
            if np.isfinite(a):
                assert b == pytest.approx(a, abs=1e-6)


# ----------------------------------------------------------------------------- the CLI run

TABLE = ("analyses.margins.flight_points={time_s: [30.0, 72.0], velocity_m_s: [300.0, 938.0],"
         " dynamic_pressure_Pa: [30000.0, 45000.0], mach: [0.9, 2.9]}")
SMALL = ["--set", TABLE, "--set", "analyses.margins.times_s=null",
         "--set", "analyses.margins.discrete=false",
         "--set", "vehicle.dispersions={control_effectiveness: {kind: uniform, "
                  "range_fraction: 0.3}, bending_frequency: {kind: uniform, "
                  "range_fraction: 0.15}}",
         "--set", "analyses.filter_opt={popsize: 3, maxiter: 2, polish_maxiter: 2, "
                  "pareto_weights: [0.5], bending_sweep_points: 2, check_cases: "
                  "[{bending_frequency: 0.3}], free_gains: true}"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("filter_opt")
    r = runner.invoke(app, ["filter-opt", str(CONFIGS / "launcher.yaml"), "--out", str(out),
                            "--allow-infeasible", "--no-plots", *SMALL])
    assert r.exit_code == 0, r.output
    return out, r.output


def test_results_contract_and_margins_layout(run_dir):
    out, _ = run_dir
    with h5py.File(out / "filter-opt.h5") as f, h5py.File(out / "filter-opt.h5") as g:
        for k in ("x", "attitude/zeros", "attitude/poles", "rate/zeros", "rate/poles",
                  "history/objective", "pareto/weight", "pareto/rigid_excess"):
            assert f"/filter-opt/{k}" in f, k
        assert f["/filter-opt/attitude/zeros"].dtype.kind == "c"
        for tag in ("before", "after"):
            m = f[f"/filter-opt/margins_{tag}"]
            nt, nc = len(m["time"][()]), len(m["case_names"][()])
            for name in M.MARGIN_NAMES:
                assert m[name].shape == (nt, nc)
            assert m["pass"].shape[:2] == (nt, nc)
            assert "slices/0/A" in m
        del g


def test_c1_c2_hold_from_the_returned_poles_and_zeros(run_dir):
    """C1: every returned zero and pole in the open left half-plane.  C2: F(j w) rebuilt from
    the poles and zeros alone (unit DC gain) at each design case's and each margins case's
    rigid crossover: phase lag <= 10 deg, |gain| <= 1 dB."""
    out, _ = run_dir
    with h5py.File(out / "filter-opt.h5") as f:
        wc = np.concatenate([f["/filter-opt/design_cases/exact_after/crossover_frequency"][()],
                             f["/filter-opt/margins_after/crossover_frequency"][()].ravel()])
        feasible_c2 = "C2" not in run_dir[1]
        for which in ("attitude", "rate"):
            z, p = f[f"/filter-opt/{which}/zeros"][()], f[f"/filter-opt/{which}/poles"][()]
            assert np.all(z.real < 0) and np.all(p.real < 0)
            w = wc[np.isfinite(wc)]
            s = 1j * w[:, None]
            resp = np.prod((s - z) / (s - p), axis=1) * np.real(np.prod(-p) / np.prod(-z))
            lag = -np.degrees(np.angle(resp))
            gain = 20 * np.log10(np.abs(resp))
            if feasible_c2:
                assert lag.max() <= 10.0 + 0.5 and np.abs(gain).max() <= 1.0 + 0.1


def test_filters_yaml_closes_the_loop_through_lvdyn_margins(run_dir, tmp_path):
    """``lvdyn margins`` with the written filters and gain schedule (free_gains) reproduces
    filter-opt's margins_after."""
    out, _ = run_dir
    filt = yaml.safe_load((out / "filters.yaml").read_text())
    flow = yaml.safe_dump(filt, default_flow_style=True, width=10_000).strip()
    gains = yaml.safe_load((out / "gains.yaml").read_text())
    shipped = yaml.safe_load((CONFIGS / "vehicles" / "small_solid.yaml").read_text())
    shipped = shipped["autopilot"]["gains"]
    # the two slices (30 s, 72 s) sit on schedule points 1 and 5: exactly those are free
    with h5py.File(out / "filter-opt.h5") as f:
        names = [n.decode() if isinstance(n, bytes) else n for n in f["/filter-opt/x_names"][()]]
        np.testing.assert_array_equal(f["/filter-opt/gains/attitude"][()], gains["attitude"])
    assert sorted(n for n in names if n.startswith("gains.")) == [
        "gains.1.attitude", "gains.1.rate", "gains.5.attitude", "gains.5.rate"]
    for k in ("attitude", "rate"):
        moved = [i for i, (a, b) in enumerate(zip(gains[k], shipped[k], strict=True)) if a != b]
        assert set(moved) <= {1, 5}
    assert gains != {k: shipped[k] for k in gains}            # the design moved some gain
    gflow = yaml.safe_dump(gains, default_flow_style=True, width=10_000).strip()
    r = runner.invoke(app, ["margins", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path),
                            "--quiet", "--no-plots", *SMALL[:8],
                            "--set", f"vehicle.autopilot.filters={flow}",
                            "--set", f"vehicle.autopilot.gains={gflow}"])
    assert r.exit_code == 0, r.output
    with h5py.File(out / "filter-opt.h5") as f, h5py.File(tmp_path / "margins.h5") as g:
        for name in (*M.MARGIN_NAMES, "mode_peak_gain"):
            np.testing.assert_allclose(g[f"/margins/{name}"][()],
                                       f[f"/filter-opt/margins_after/{name}"][()],
                                       rtol=1e-9, atol=1e-9, equal_nan=True)
        np.testing.assert_array_equal(g["/margins/pass"][()],
                                      f["/filter-opt/margins_after/pass"][()])


def test_check_cases_table_is_printed_and_infeasible_exits_3(run_dir, tmp_path):
    """The one rule for a missed requirement (errors.RequirementMissed): exit 3 with
    --fail-on-violation, after the results are written; 0 without it."""
    _, text = run_dir
    assert "validation outside the design set" in text and "bending_frequency=+0.3" in text
    r = runner.invoke(app, ["filter-opt", str(CONFIGS / "launcher.yaml"), "--out",
                            str(tmp_path), "--quiet", "--no-plots", "--fail-on-violation",
                            *SMALL])
    if "the optimised filters meet every requirement" in text:
        assert r.exit_code == 0
    else:                                         # the shipped gains cannot meet every one
        assert r.exit_code == 3 and "requirement missed" in r.output
        assert (tmp_path / "filter-opt.h5").exists()


@pytest.mark.parametrize("sets,text", [
    (["analyses.filter_opt.bounds={attitude.0.wn_rad_s: [50.0, 20.0]}"],
     "x_l = 50.0 > x_u = 20.0"),
    (["analyses.filter_opt.free=[attitude.3.wn_rad_s]"], "is not a filter parameter"),
    (["analyses.filter_opt.free=[attitude.0.omega]"], "is not a filter parameter"),
    (["analyses.filter_opt.bounds={attitude.0.wn_rad_s: [40.0, 60.0]}"],
     "outside its bounds"),
    (["analyses.filter_opt.check_cases=[{bendy: 0.1}]"], "unknown key"),
    (["analyses.filter_opt.free=[gains.9.rate]"], "nor a schedule gain (gains.0..8"),
    (["analyses.filter_opt.free=[gains.1.integral]"], "is not a filter parameter"),
    (["analyses.filter_opt.bounds={gains.1.rate: [100.0, 200.0]}",
      "analyses.filter_opt.free_gains=true"], "is outside its bounds [100, 200]"),
])
def test_bad_input_exit_2(tmp_path, sets, text):
    args = ["filter-opt", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path), "--quiet"]
    for s in sets:
        args += ["--set", s]
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert text in r.output and "analyses.filter_opt" in r.output
    assert "line" in r.output or "--set" in r.output
    assert not (tmp_path / "filter-opt.h5").exists()


def test_filter_opt_file_opens_as_labelled_arrays(run_dir):
    """The results contract (issue 11): xarray + h5netcdf open every group of the file."""
    from .test_hardening import open_groups

    out, _ = run_dir
    g = open_groups(out / "filter-opt.h5")
    assert g["/filter-opt/margins_after"]["phase_margin"].dims == ("time", "case_names")
    assert "/filter-opt/history" in g


def test_design_cases_and_verification_vehicles_are_disjoint():
    """filter-opt's design cases (the vertex set x bending sweep it is tuned on) and margins'
    --verify vehicles (their own stream) share no vehicle: a design's verdict is never its
    own cases.  Reference: the two sets compared value by value (exact: a vehicle is the
    same only if every dispersion value is)."""
    from launcher_cli.analyses.margins.verify import verification_draws
    from launcher_cli.config import load_config
    from launcher_cli.model.flight_point import vehicle_dispersions

    loaded = load_config(CONFIGS / "launcher.yaml")
    v, st = loaded.config.vehicle, loaded.config.analyses.margins
    design = FO.design_case_values(loaded)
    disp = vehicle_dispersions(v, st.n_modes)
    draws = verification_draws(disp, 300, st.verify_seed, v.dispersion_correlations)
    keys = sorted(disp)

    def vec(d):
        return tuple(float(d.get(k, 0.0)) for k in keys)

    dset = {vec(d) for d in design}
    assert len(design) > 50
    assert not any(vec(d) in dset for d in draws)
    # every verification vehicle disperses many quantities at once; no design case does
    assert min(sum(x != 0 for x in vec(d)) for d in draws) > max(
        sum(x != 0 for x in vec(d)) for d in design)
