"""In-process tests; the CLI runs of the same subject are in
tests/integration/test_filter_opt_cli.py.  References and tolerances:

``lvdyn filter-opt``: known answer, C1/C2 from poles and zeros, reproducibility, closing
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
- test_every_candidate_is_recorded_with_its_feasibility: each recorded candidate's
  objective and feasibility against its design scored again by ``score`` and ``feasible``
  (exact: the same deterministic evaluation); the best-so-far of the record against the
  returned design (Deb's rule, exact).
- test_section_rows_name_the_mode_each_section_serves: hand-made sections whose kind and
  mode are known by construction (a notch at 30 rad/s beside modes at 8 and 28 rad/s, a
  low-pass from 20 to 80 rad/s acting at their geometric mean 40 rad/s, a unit section);
  the gain at the mode against the closed form of one section at j w (1e-12 dB: the same
  arithmetic in another order).
- test_same_seed_same_result, test_stop_when_feasible_... (history prefix), test_the_
  returned_design_is_the_best_feasible_candidate: exact equality, provably: the same
  process runs the same seeded sequence of operations twice.
- test_gain_design_finds_the_closed_form_optimum_between_schedule_points: the closed form
  of a rigid PD loop's margins (written in the test); the engine equals it to 1e-6
  (measured 1e-15), the optimiser's objective within DE's tol 1e-3 of the closed form's
  least shortfall, the free point within 2 % of 2 K_r* - K_r(8 s).
- test_gain_points_merge_..., test_gain_design_slices_are_kept_off_the_verdicts_slices: the
  schedule and the shared slices by hand; exact.
"""

from __future__ import annotations

import numpy as np
import pytest

from launcher_cli.analyses import filter_opt as FO
from launcher_cli.analyses import margins as M
from launcher_cli.config.schema import FilterOptSettings, MarginRequirements, MarginsSettings
from launcher_cli.physics.filter_design import DesignSpace
from launcher_cli.physics.pitch_loop import Autopilot, FlightPoint, Mode, Section, disperse

from ..conftest import CONFIGS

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


def single_mode_problem(fo: FilterOptSettings) -> FO.Problem:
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
    prob = single_mode_problem(fo)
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
    full_p = single_mode_problem(FilterOptSettings(**kw))
    stop_p = single_mode_problem(FilterOptSettings(**kw, stop_when_feasible=True))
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
    prob = single_mode_problem(fo)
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
    opt = FO.optimise(single_mode_problem(fo), x0)
    ok = [o for o in seen if o > thr]
    assert ok and opt.score.objective == pytest.approx(min(ok), rel=1e-12)


def test_same_seed_same_result():
    fo = FilterOptSettings(popsize=3, maxiter=3, polish_maxiter=2, seed=11)
    a = FO.optimise(single_mode_problem(fo), single_mode_problem(fo).space.encode(
        (Section(70.0, 0.05, 70.0, 0.5),), (Section(70.0, 0.05, 70.0, 0.5),
                                            Section(100.0, 0.7, 100.0, 0.7))))
    prob = single_mode_problem(fo)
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


@pytest.mark.parametrize("objective", ["weighted_sum", "closest"])
def test_design_cases_and_verification_vehicles_are_disjoint(objective):
    """filter-opt's design cases (the vertex set x bending sweep it is tuned on) and margins'
    --verify vehicles (their own stream) share no vehicle: a design's verdict is never its
    own cases.  Reference: the two sets compared value by value (exact: a vehicle is the
    same only if every dispersion value is)."""
    from launcher_cli.analyses.margins.verify import verification_draws
    from launcher_cli.config import load_config
    from launcher_cli.model.flight_point import vehicle_dispersions

    loaded = load_config(CONFIGS / "launcher.yaml",
                         [f"analyses.filter_opt.objective={objective}"])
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


def test_every_candidate_is_recorded_with_its_feasibility(single_mode):
    prob, _, opt = single_mode
    c = opt.candidates
    assert [x.evaluation for x in c] == list(range(1, opt.evaluations + 1))
    assert c[0].stage == "initial" and {x.stage for x in c} <= {
        "initial", "differential_evolution", "slsqp"}
    ff = opt.first_feasible
    assert ff is not None and not any(x.feasible for x in c[:ff.evaluation - 1])
    for cand in (c[0], ff, c[-1]):
        s = FO.score(prob, cand.x)
        assert s.objective == cand.objective and FO.feasible(s) == cand.feasible
    best = min((not x.feasible, x.objective) for x in c)
    assert (not FO.feasible(opt.score), opt.score.objective) == best


def test_section_rows_name_the_mode_each_section_serves():
    from launcher_cli.analyses.filter_opt.sections import section_rows

    notch, low, unit = (Section(30.0, 0.05, 30.0, 0.5), Section(80.0, 0.7, 20.0, 0.7),
                        Section(100.0, 0.7, 100.0, 0.7))
    frames = [("slosh_a", 8.0, 20.0), ("bending_1", 28.0, 20.0), ("bending_1", 33.0, 60.0),
              ("bending_2", 45.0, 60.0)]
    rows = section_rows((notch,), (low, unit), frames)
    assert [(r.channel, r.index, r.kind) for r in rows] == [
        ("attitude", 0, "notch"), ("rate", 0, "low-pass"), ("rate", 1, "unit")]
    assert rows[0].acting_frequency == 30.0 and rows[0].serves == "bending_1"
    assert (rows[0].mode_frequency, rows[0].mode_time) == (28.0, 20.0)   # |ln 30/28| < ln 33/30
    assert rows[1].acting_frequency == pytest.approx(40.0, rel=1e-15)
    assert (rows[1].serves, rows[1].mode_frequency) == ("bending_2", 45.0)
    assert rows[2].serves == "none" and np.isnan(rows[2].mode_frequency)
    s = 1j * 28.0
    ref = (30.0**2 / 30.0**2) * (s * s + 2 * 0.05 * 30 * s + 900) / (s * s + 2 * 0.5 * 30 * s
                                                                      + 900)
    assert rows[0].gain_at_mode_db == pytest.approx(20 * np.log10(abs(ref)), abs=1e-12)


# ----------------------------------------------------------------------------- closest design
def _closest_1d(fo: FilterOptSettings) -> FO.Problem:
    """The single-mode problem with one free parameter: the rate filter's pole frequency
    w_d in [40, 70] rad/s (its zeros a light notch at 70 rad/s), scored by the closest
    objective (the worst normalised shortfall, judged as margins judges a case)."""
    prob = single_mode_problem(fo)
    rate = (Section(70.0, 0.05, 45.0, 0.5), Section(100.0, 0.7, 100.0, 0.7))
    prob.space = DesignSpace(("rate.0.wd_rad_s",), np.array([40.0]), np.array([70.0]),
                             prob.space.attitude, rate)
    prob.lo, prob.hi = prob.space.lower.copy(), prob.space.upper.copy()
    return prob


def test_closest_objective_finds_the_exhaustive_search_optimum():
    """Reference: exhaustive search of the same objective on a 13-point grid over the one
    free parameter (h = 2.5 rad/s).  Tolerance: the true minimum lies within h/2 of a grid
    point, so it differs from the grid's least value by at most L h / 2, L the largest
    slope between neighbouring grid points (the objective is Lipschitz between them: no
    margin appears or vanishes on [40, 70]; every grid design is stable and meets C2)."""
    fo = FilterOptSettings(objective="closest", popsize=4, maxiter=3, polish_maxiter=3,
                           seed=1)
    prob = _closest_1d(fo)
    grid = np.linspace(40.0, 70.0, 13)
    j = np.array([FO.score(prob, np.array([x])).objective for x in grid])
    assert np.all(j < 10.0)                  # no stability or C2 penalty on the grid
    tol = float(np.max(np.abs(np.diff(j)))) / 2    # L h / 2 with L = max |dJ| / h
    x0 = np.array([45.0])
    opt = FO.optimise(prob, x0)
    assert abs(opt.score.objective - j.min()) <= tol + 1e-12
    assert opt.score.objective < FO.score(prob, x0).objective
    # the closest objective is the worst shortfall itself (no penalty here)
    assert opt.score.objective == pytest.approx(float(opt.score.worst.max()), abs=1e-15)


def test_closest_shortfall_is_positive_exactly_where_the_pass_rule_fails():
    """Reference: the one pass rule (``Requirements.judge``, margins' verdict) on the same
    judged margins; exact (the same numbers compared with the same limits)."""
    fo = FilterOptSettings(objective="closest")
    prob = single_mode_problem(fo)
    reqs = M.requirement_table(prob.st_m, prob.mode_names)
    x0 = prob.space.encode(prob.space.attitude, prob.space.rate)
    seen_fail = seen_pass = False
    for x in (x0, np.array([70.0, 70.0, 28.0, 28.0]), np.array([70.0, 70.0, 20.0, 70.0])):
        _, ms = FO.judged_margins(prob, prob.autopilots_for(x))
        e, names = FO.shortfall_table(prob, ms)
        for c, m in enumerate(ms):
            ok = dict(zip(reqs.names, reqs.judge(m), strict=True))
            for k, name in enumerate(names):
                assert (e[c, k] <= 0) == ok[name], (x, c, name, e[c, k])
                seen_fail |= not ok[name]
                seen_pass |= ok[name]
    assert seen_fail and seen_pass


def test_closest_objective_judges_exactly_the_design_cases(monkeypatch):
    """Design/verification separation in the closest mode: the objective judges the
    problem's design cases and nothing else (every loop it evaluates is one of them, each
    once per candidate), so a --verify vehicle (disjoint from them,
    test_design_cases_and_verification_vehicles_are_disjoint) never enters the design.
    Reference: the cases handed to the batched engine, recorded; exact."""
    import launcher_cli.analyses.filter_opt as fo_mod

    seen: list[dict[str, float]] = []
    real = fo_mod.evaluate_batch

    def recording(fp, ap, cases, *a, **kw):
        seen.extend(cases)
        return real(fp, ap, cases, *a, **kw)

    monkeypatch.setattr(fo_mod, "evaluate_batch", recording)
    prob = single_mode_problem(FilterOptSettings(objective="closest"))
    FO.score(prob, prob.space.encode(prob.space.attitude, prob.space.rate))
    assert seen == [c[2] for c in prob.cases]


# ----------------------------------------------------------------------------- gain design
# The rigid vehicle of single_mode_problem without its mode: theta/delta = mu_c / (s^2 -
# mu_alpha) (mu_alpha = 1 s^-2, mu_c = 5 s^-2), a second-order actuator A (50 rad/s, 0.7)
# and a continuous computer with a 0.1 s delay, unit filters.  With PD gains the loop is
#     L(jw) = -mu_c A(jw) exp(-jw tau) (K_a + jw K_r) / (w^2 + mu_alpha),
# so every rigid margin is a function of (K_a, K_r) written below without the loop model:
# aero GM 20 log10(mu_c K_a / mu_alpha) (|L(0)|, phase -180 deg), the phase crossing w_p
# (atan(w K_r / K_a) - w tau - arg(wn^2 - w^2 + 2j zeta wn w) = 0) and its GM
# -20 log10 |L(jw_p)|, the gain crossing w_c (|L| = 1 below w_p) with PM = 180 deg +
# arg L(jw_c) and the delay margin PM / w_c.  K_a = 1 is fixed, the rate gain free: too
# little rate gain misses the phase margin, too much costs gain margin, so the closest
# design is an interior optimum of the worst normalised shortfall.
MU_A, MU_C, TAU, KA, W_ACT, Z_ACT = 1.0, 5.0, 0.1, 1.0, 50.0, 0.7


def _rigid_l(w: float, kr: float) -> complex:
    act = W_ACT**2 / (W_ACT**2 - w * w + 2j * Z_ACT * W_ACT * w)
    return complex(-MU_C * act * np.exp(-1j * w * TAU) * (KA + 1j * w * kr) / (w * w + MU_A))


def closed_form_shortfall(kr: float) -> float:
    """The closest objective's worst normalised shortfall of the rigid PD loop, from the
    closed form of L(jw) (limits 6 dB, 6 dB, 30 deg, 0.1 s)."""
    from scipy.optimize import brentq

    agm = 20 * np.log10(MU_C * KA / MU_A)

    def lead(w: float) -> float:     # arg L + pi, continuous from 0 (the phase crossings)
        return float(np.arctan(w * kr / KA) - w * TAU
                     - np.arctan2(2 * Z_ACT * W_ACT * w, W_ACT**2 - w * w))
    # lead > 0 just above 0 (K_r / K_a > tau + 2 zeta / wn) and < 0 at w tau = pi / 2
    wp = brentq(lead, 1e-6, np.pi / (2 * TAU), xtol=1e-14)
    gm = -20 * np.log10(abs(_rigid_l(wp, kr)))
    wc = brentq(lambda w: abs(_rigid_l(w, kr)) - 1.0, 1e-3, wp, xtol=1e-14)
    pm = lead(wc)
    return float(max((6 - agm) / 6, (6 - gm) / 6, (30 - np.degrees(pm)) / 30,
                     (0.1 - pm / wc) / 0.1))


def rigid_gain_problem(fo: FilterOptSettings, kr8: float = 0.2) -> FO.Problem:
    """One slice at t = 10 s between the schedule points 8 s (K_r = ``kr8``, fixed) and 12 s
    (K_r free in [0.05, 2] s): the slice flies their mean, as ``autopilot_at`` interpolates."""
    inertia, arm = 1.0e4, 5.0
    fp = FlightPoint(time=10.0, velocity=300.0, dynamic_pressure=0.0, mach=1.0, thrust=0.0,
                     axial_force=0.0, mass=1.0e4, cg=5.0, pitch_inertia=inertia,
                     body_mass=1.0e4, body_cg=5.0, body_inertia=inertia,
                     normal_force_slope=1.0 * inertia / 1.0, cp_station=4.0, effector="fins",
                     effector_station=5.0 + arm, effector_force=5.0 * inertia / arm,
                     actuator_kind="second", actuator_frequency=W_ACT,
                     actuator_damping=Z_ACT, actuator_time_constants=(),
                     actuator_delay=TAU, imu_station=1.0,
                     gyro_station=1.0, imu_bandwidth=None, gyro_bandwidth=None,
                     modes=(), phase="fins")
    gains = np.array([[KA, kr8, 0.0], [KA, 0.3, 0.0]])
    space = DesignSpace(("gains.1.rate",), np.array([0.05]), np.array([2.0]), (), (), gains)
    ap = Autopilot(KA, 0.5 * (kr8 + 0.3), (), ())
    st = MarginsSettings(drift=False)
    prob = FO.assemble(space, [fp], [ap], [("nominal", {})], np.zeros(1), [], st, fo, 10.0)
    prob.gain_times = np.array([8.0, 12.0])
    return prob


def test_gain_design_finds_the_closed_form_optimum_between_schedule_points():
    """Reference: the closed form of the rigid PD loop's margins (above), its worst
    normalised shortfall minimised over the slice's rate gain K_r(10 s) by a bounded scalar
    search (to 1e-9 s).  The engine's margins at any gain equal the closed form's to 1e-6
    (its crossings refined to machine precision; the closed form is exact), checked at the
    optimum and the start.  The optimiser (DE, tol 1e-3, then SLSQP) must reach the closed
    form's least shortfall within 1e-3 (DE's own convergence test: the population's
    objective spread below 1e-3 of its mean) and cannot beat it by more than the 1e-6
    agreement; the free 12 s point is then 2 K_r* - K_r(8 s), the slice lying midway."""
    from scipy.optimize import minimize_scalar

    fo = FilterOptSettings(objective="closest", popsize=5, maxiter=8, polish_maxiter=6,
                           seed=2)
    prob = rigid_gain_problem(fo)
    ref = minimize_scalar(closed_form_shortfall, bounds=(0.3, 1.1), method="bounded",
                          options={"xatol": 1e-9})
    grid = np.linspace(0.3, 1.1, 200)         # the bounded search found the global least
    assert ref.fun <= min(closed_form_shortfall(k) for k in grid) + 1e-9
    kr_star = float(ref.x)
    for x12 in (2 * kr_star - 0.2, 0.3):
        s = FO.score(prob, np.array([x12]))
        assert s.objective == pytest.approx(closed_form_shortfall(0.5 * (0.2 + x12)),
                                            abs=1e-6)
    opt = FO.optimise(prob, np.array([0.3]))
    assert opt.score.n_unstable_cases == 0
    assert ref.fun - 1e-6 <= opt.score.objective <= ref.fun + 1e-3
    assert float(opt.x[0]) == pytest.approx(2 * kr_star - 0.2, rel=0.02)
    sched = FO.gains_dict(prob, opt.x)
    assert sched is not None and sched["time_s"] == [8.0, 12.0]
    assert sched["rate"] == [0.2, float(opt.x[0])]


def test_gain_points_merge_into_the_schedule_and_every_key_changes_the_result():
    """gain_points_s adds points to the vehicle's schedule at its own value there (held
    before its first point: the merged schedule flies as the vehicle's), gain_points_start
    sets them and gain_bounds bounds them; each key moves the design space, and a key that
    could not change the result is exit 2.  Reference: the schedule by hand (exact)."""
    from launcher_cli.config import load_config
    from launcher_cli.errors import ConfigError

    base = "analyses.filter_opt={times_s: [5.5, 9.5], free: [gains.0.attitude, gains.0.rate]"
    loaded = load_config(CONFIGS / "launcher.yaml", [
        base + ", gain_points_s: [3.0]}"])
    sched = loaded.config.vehicle.autopilot.gains
    t, g = FO.merged_schedule(loaded)
    assert list(t) == [3.0, *sched.time_s]
    assert list(g[0, :2]) == [sched.attitude[0], sched.rate[0]]      # held before the first
    space = FO.design_space(loaded)
    assert space.names == ("gains.0.attitude", "gains.0.rate")
    assert list(space.lower) == [0.5 * sched.attitude[0], 0.5 * sched.rate[0]]
    loaded2 = load_config(CONFIGS / "launcher.yaml", [
        base + ", gain_points_s: [3.0], gain_points_start: {rate: [90.0]}, "
        "gain_bounds: {rate: [1.0, 150.0]}}"])
    t2, g2 = FO.merged_schedule(loaded2)
    assert g2[0, 1] == 90.0 and g2[0, 0] == sched.attitude[0]
    space2 = FO.design_space(loaded2)
    assert (space2.lower[1], space2.upper[1]) == (1.0, 150.0)
    assert space2.upper[1] != space.upper[1]
    assert space2.lower[0] == space.lower[0]             # attitude: the factor still
    for sets, text in [
            (", gain_points_s: [20.0]}", "already in vehicle.autopilot.gains.time_s"),
            (", gain_points_s: [3.0], gain_points_start: {rate: [1.0, 2.0]}}",
             "2 values for 1 gain_points_s"),
            (", gain_points_s: [3.0], gain_bounds: {integral: [0.0, 1.0]}}",
             "no free integral gain takes it")]:
        with pytest.raises(ConfigError, match=text.replace(".", r"\.").replace("[", r"\[")):
            FO.design_space(load_config(CONFIGS / "launcher.yaml", [base + sets]))
    with pytest.raises(ConfigError, match="none of these points is free"):
        FO.design_space(load_config(CONFIGS / "launcher.yaml", [
            "analyses.filter_opt={times_s: [5.5], free: [gains.1.rate], "
            "gain_points_s: [3.0]}"]))


def test_gain_design_slices_are_kept_off_the_verdicts_slices():
    """Design/verification separation for the gain-schedule variables: a design with free
    gains on its own slices (or new schedule points) may not share a slice with margins'
    (the verdict's); ``shared_slices`` against a hand list (exact), and the run refusing a
    shared slice before any optimisation (exit 2 naming the key).  The margins slices here
    are a flight-point table, so no ascent is flown."""
    from launcher_cli.config import load_config
    from launcher_cli.errors import ConfigError

    assert FO.shared_slices([4.5, 5.5, 8.4605], [4.48, 6.47, 8.46]) == [8.4605]
    assert FO.shared_slices([4.5, 5.5], [4.48, 6.47]) == []
    table = ("analyses.margins.flight_points={time_s: [4.48, 30.0], velocity_m_s: [30.0, "
             "300.0], dynamic_pressure_Pa: [550.0, 30000.0], mach: [0.09, 0.9]}")
    for times, ok in (("[30.0]", False), ("[25.0]", True)):
        loaded = load_config(CONFIGS / "launcher.yaml", [
            table, "analyses.margins.times_s=null",
            f"analyses.filter_opt={{times_s: {times}, free: [gains.5.rate], maxiter: 0, "
            "popsize: 2, polish_maxiter: 0}"])
        if ok:
            prob = FO.build_problem(loaded, FO.M.conditions_for(loaded, times=[25.0])[0])
            assert prob.space.names == ("gains.5.rate",)
            continue
        with pytest.raises(ConfigError, match=r"analyses\.filter_opt\.times_s: 30 s also a "
                                              "margins slice"):
            FO.compute(loaded)
