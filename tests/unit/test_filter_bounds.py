"""The bounds of ``scripts/filter_opt_bound.py`` (docs/filter-opt.md "The shipped vehicle")
against independent computations.

test: reference, tolerance, why

- test_closed_form_rigid_loop_is_the_model_loop: ``pitch_loop.loop`` (state space) of the
  rigid, drift-free loop with unit filters; 1e-9 relative (two evaluations of the same
  rational function and delay, rounding only).
- test_closed_form_margins_match_loop_margins: ``physics.margins.loop_margins`` (crossings
  refined to machine precision) on that loop; 2e-4 relative on PM and delay margin, 0.01 dB
  on the gain margins: the closed form interpolates crossings linearly in log w on 6,000
  points over 5.6 decades (step 2.2e-3 in ln w; the error of a linear interpolation is
  below step^2 x curvature, ~1e-5 here, 2e-4 leaves a factor 20).
- test_pure_rate_feedback_reaches_the_phase_available: with K_a = 0 the PD's lead is exactly
  90 deg, so loop_margins' delay margin equals the bound (1e-4 relative: its crossing
  refined, the bound evaluated at it); with K_a > 0 it is below the bound (strict).
- test_slope_floor_is_the_worst_corner: a dense search over every unit's error in the box
  (41 points per unit, corners included); the maximum of a convex function on a box is at
  a corner, so equal to 1e-12.
- test_blend_floor_is_the_least_worst_case_over_weights: brute force over 20,001 weights x
  the box's corners; the closed form is the minimum, found to the grid step x (|s1| + |s2|).
- test_ideal_lag_is_the_phase_of_a_minimum_phase_filter: the closed-form phase of a
  minimum-phase lag filter (Bode's relation is exact for it); 0.05 deg (quadrature and
  truncation of the gain's tails, derived in the test).
- test_slosh_gain_bound_without_slosh_leaves_the_rigid_delay_margin: loop_margins on the
  model loop; 2e-4 relative (as the closed-form margins).
- test_section_lead_bound_is_the_most_lead_in_the_box: brute force over the box's grid
  (corners included); 1e-9 deg (the maximum is at a corner, the same value).
- test_delay_bound_is_the_best_feasible_gain_pair: loop_margins on the returned pair in
  every case gives its worst-case delay margin (2e-4 relative, as above) and a finer gain
  grid finds no feasible pair better by more than the grid's resolution (5 %).
- test_gain_sweep_is_the_rigid_shortfall_of_the_exact_engine: ``loop_margins`` on
  ``pitch_loop.loop`` per pair and case (the exact engine; the sweep uses the batched one);
  1e-6 absolute on the normalised shortfall (both refine crossings to machine precision).
"""

from __future__ import annotations

import importlib.util
import itertools
import sys
from dataclasses import replace

import numpy as np
import pytest

from launcher_cli.physics.margins import loop_margins
from launcher_cli.physics.pitch_loop import Autopilot, FlightPoint, disperse, loop

from ..conftest import ROOT

_spec = importlib.util.spec_from_file_location(
    "filter_opt_bound", ROOT / "scripts" / "filter_opt_bound.py")
assert _spec is not None and _spec.loader is not None
B = importlib.util.module_from_spec(_spec)
sys.modules["filter_opt_bound"] = B
_spec.loader.exec_module(B)


def _fp(mu_alpha: float = 1.5, mu_c: float = 1.1) -> FlightPoint:
    inertia, arm = 1.0e5, 8.0
    return FlightPoint(time=50.0, velocity=500.0, dynamic_pressure=3e4, mach=1.5,
                       thrust=0.0, axial_force=0.0, mass=1.0e4, cg=10.0,
                       pitch_inertia=inertia, body_mass=1.0e4, body_cg=10.0,
                       body_inertia=inertia, normal_force_slope=mu_alpha * inertia / 1.0,
                       cp_station=9.0, effector="fins", effector_station=10.0 + arm,
                       effector_force=mu_c * inertia / arm, actuator_kind="second",
                       actuator_frequency=70.0, actuator_damping=0.7,
                       actuator_time_constants=(0.002,), actuator_delay=0.02,
                       imu_station=5.0, gyro_station=5.0, imu_bandwidth=None,
                       gyro_bandwidth=300.0, imu_anti_alias=78.5, gyro_anti_alias=78.5,
                       phase="fins")


AP = Autopilot(9.0, 3.6, sample_rate=50.0, computation_delay=0.01)


def _model(fp: FlightPoint, ap: Autopilot):
    lp = loop(fp, ap, drift=False)
    return lp, loop_margins((lp.A, lp.B, lp.C, lp.D), lp.delay)


def test_closed_form_rigid_loop_is_the_model_loop():
    fp = _fp()
    assert fp.mu_alpha == pytest.approx(1.5) and fp.mu_c == pytest.approx(1.1)
    w = np.geomspace(0.01, 300.0, 500)
    lp, _ = _model(fp, AP)
    ref = lp.response(w)
    got = B.rigid_response(fp, np.array([AP.attitude_gain]), np.array([AP.rate_gain]), w,
                           B.total_delay(fp, AP))[0]
    assert np.max(np.abs(got / ref - 1)) < 1e-9


@pytest.mark.parametrize("ka,kr", [(9.0, 3.6), (4.0, 2.0), (12.0, 6.0)])
def test_closed_form_margins_match_loop_margins(ka, kr):
    fp = _fp()
    ap = replace(AP, attitude_gain=ka, rate_gain=kr)
    _, ref = _model(fp, ap)
    r = B.rigid_margins(fp, np.array([ka]), np.array([kr]), B.total_delay(fp, ap))
    assert r.pm_deg[0] == pytest.approx(ref.phase_margin, rel=2e-4)
    assert r.dm_s[0] == pytest.approx(ref.delay_margin, rel=2e-4)
    assert r.wc[0] == pytest.approx(ref.crossover_omega, rel=2e-4)
    assert r.aero_gm_db[0] == pytest.approx(ref.aero_gain_margin, abs=0.01)
    assert r.rigid_gm_db[0] == pytest.approx(ref.rigid_gain_margin, abs=0.01)


def test_pure_rate_feedback_reaches_the_phase_available():
    fp = _fp(mu_alpha=-0.5)           # aerodynamically stable: pure rate feedback closes
    for kr in (2.0, 5.0, 8.0):
        ap = replace(AP, attitude_gain=0.0, rate_gain=kr)
        _, ref = _model(fp, ap)
        bound, _ = B.phase_available_dm(fp, ap, ref.crossover_omega)
        assert ref.delay_margin == pytest.approx(bound, rel=1e-4)
        ap2 = replace(ap, attitude_gain=1.0)
        _, ref2 = _model(fp, ap2)
        assert ref2.delay_margin < B.phase_available_dm(fp, ap2, ref2.crossover_omega)[0]


@pytest.mark.parametrize("slopes,weights", [((0.012, -0.006), (0.33, 0.67)),
                                            ((0.01, 0.004), (0.5, 0.5)),
                                            ((-0.02, 0.03, 0.005), (0.2, 0.3, 0.5))])
def test_slope_floor_is_the_worst_corner(slopes, weights):
    e = 0.2
    grid = np.linspace(-e, e, 41)
    best = max(abs(sum(w * s * (1 + x) for w, s, x in zip(weights, slopes, es, strict=True)))
               for es in itertools.product(grid, repeat=len(slopes)))
    assert B.slope_floor(np.array(slopes), np.array(weights), e) == pytest.approx(best,
                                                                                  abs=1e-12)


@pytest.mark.parametrize("s1,s2", [(0.012, -0.006), (-0.003, 0.02), (0.01, 0.004)])
def test_blend_floor_is_the_least_worst_case_over_weights(s1, s2):
    e = 0.2
    w = np.linspace(0.0, 1.0, 20001)
    worst = np.max([np.abs((1 - w) * s1 * (1 + a) + w * s2 * (1 + b))
                    for a in (-e, e) for b in (-e, e)], axis=0)
    floor, w_best = B.blend_floor(s1, s2, e)
    step = (abs(s1) + abs(s2)) * (w[1] - w[0])
    assert floor == pytest.approx(worst.min(), abs=step)
    assert floor <= worst.min() + 1e-15
    assert worst[np.argmin(np.abs(w - w_best))] == pytest.approx(floor, abs=step)


def test_delay_bound_is_the_best_feasible_gain_pair():
    fp = _fp()
    cases = [{}, {"normal_force_slope": 0.3, "control_effectiveness": -0.3},
             {"normal_force_slope": -0.3, "control_effectiveness": 0.3}, {"delay": 0.2}]
    db = B.delay_margin_bound(fp, AP, 20.0, cases, np.geomspace(0.25, 4, 21))
    assert db.n_feasible > 0
    worst = np.inf
    for vals in cases:
        fpd = disperse(fp, {k: v for k, v in vals.items() if k != "delay"}, 20.0)
        ap = replace(AP, attitude_gain=db.ka, rate_gain=db.kr)
        lp = loop(fpd, ap, drift=False)
        ref = loop_margins((lp.A, lp.B, lp.C, lp.D), lp.delay * (1 + vals.get("delay", 0.0)))
        assert ref.phase_margin >= 30.0 and ref.aero_gain_margin >= 6.0
        worst = min(worst, ref.delay_margin)
    assert db.best_dm_s == pytest.approx(worst, rel=2e-4)
    fine = B.delay_margin_bound(fp, AP, 20.0, cases, np.geomspace(0.25, 4, 61))
    assert fine.best_dm_s <= db.best_dm_s * 1.05


@pytest.mark.parametrize("z,p", [(2.0, 20.0), (8.0, 30.0)])
def test_ideal_lag_is_the_phase_of_a_minimum_phase_filter(z, p):
    """Bode's gain-phase relation (REFERENCES.md C-BODE) on a minimum-phase lag filter
    F = (s/p + 1)/(s/z + 1) rearranged as an attenuation: its gain alone gives its phase.
    Reference: arg F(j w0) in closed form; 0.05 deg: the trapezoid on 20,000 log-spaced
    points (step 8e-4 in ln w) and the truncation of the gain's tails at 0.05 and 2,000
    rad/s (the kernel ln coth(|u|/2) ~ 2 exp(-|u|) there: below 0.01 deg)."""
    w = np.geomspace(0.05, 2000.0, 20000)
    f = (1j * w / p + 1) / (1j * w / z + 1)
    need = -20 * np.log10(np.abs(f))
    for w0 in (1.0, 4.0, 15.0):
        ref = -np.degrees(np.angle((1j * w0 / p + 1) / (1j * w0 / z + 1)))
        assert B.ideal_lag_deg(need, w, w0) == pytest.approx(ref, abs=0.05)


def test_slosh_gain_bound_without_slosh_leaves_the_rigid_delay_margin():
    """No pendulum: nothing to attenuate, no lag, and the delay margin left is the rigid
    loop's own.  Reference: loop_margins on the model loop; 2e-4 relative (the closed
    form's crossing interpolation, test_closed_form_margins_match_loop_margins)."""
    fp = _fp()
    _, ref = _model(fp, AP)
    gb = B.slosh_gain_bound(fp, AP)
    assert gb.need_db == 0.0 and gb.lag_deg == 0.0
    assert gb.dm_left_s == pytest.approx(ref.delay_margin, rel=2e-4)


def test_section_lead_bound_is_the_most_lead_in_the_box():
    """Reference: brute force over the design space's box (21 points per coefficient,
    log-spaced frequencies, corners included) of one Eq. 20 section's complex value at j w
    (broadcast, its angle); the bound is attained at a corner, so equal to 1e-9 deg, and
    no point of the box exceeds it."""
    w = 0.25
    fb, znb, zdb = (5.0, 200.0), (0.005, 1.5), (0.05, 1.5)
    bound = B.section_lead_bound_deg(w, fb, znb, zdb)
    wn, zn, wd, zd = np.meshgrid(np.geomspace(*fb, 21), np.linspace(*znb, 21),
                                 np.geomspace(*fb, 21), np.linspace(*zdb, 21), indexing="ij")
    s = 1j * w
    f = (wd / wn) ** 2 * (s * s + 2 * zn * wn * s + wn**2) / (s * s + 2 * zd * wd * s + wd**2)
    best = float(np.degrees(np.angle(f)).max())
    assert best == pytest.approx(bound, abs=1e-9)
    assert 8.0 < bound < 9.0


def test_gain_sweep_is_the_rigid_shortfall_of_the_exact_engine():
    """The gain sweep (issue 23 item 2: do PD gains meeting the rigid-body requirements
    exist at a slice?) against ``loop_margins`` on ``pitch_loop.loop`` of each pair and case
    (the exact single-loop engine, not the batched one the sweep uses): the worst normalised
    shortfall of aero GM, rigid GM, PM and delay margin; 1e-6 absolute (both refine their
    crossings to machine precision: measured agreement 1e-7 relative on margins,
    test_filter_opt), inf exactly where a case is unstable.  The grid has feasible and
    infeasible pairs."""
    from launcher_cli.config.schema import MarginsSettings

    fp = _fp()
    st = MarginsSettings(drift=False, discrete=False)
    ap = replace(AP, sample_rate=0.0)
    cases = [{}, {"control_effectiveness": 0.3}]
    ka, kr = np.array([2.0, 9.0]), np.array([0.5, 3.6, 12.0])
    sh = B.gain_sweep(fp, ap, cases, 1.0, st, ka, kr)
    q = st.requirements
    for i, a in enumerate(ka):
        for j, r in enumerate(kr):
            worst = -np.inf
            for c in cases:
                fpd = disperse(fp, c, 1.0)
                _, m = _model(fpd, replace(ap, attitude_gain=a, rate_gain=r))
                if m.n_unstable_closed_loop:
                    worst = np.inf
                    break
                terms = [(q.phase_margin_deg - m.phase_margin) / q.phase_margin_deg]
                if np.isfinite(m.aero_gain_margin):
                    terms.append((q.aero_gain_margin_db - m.aero_gain_margin) / 6.0)
                if np.isfinite(m.rigid_gain_margin):
                    terms.append((q.rigid_gain_margin_db - m.rigid_gain_margin) / 6.0)
                if np.isfinite(m.delay_margin):
                    terms.append((q.delay_margin_s - m.delay_margin) / q.delay_margin_s)
                worst = max(worst, *terms)
            if np.isinf(worst):
                assert np.isinf(sh[i, j]), (a, r)
            else:
                assert sh[i, j] == pytest.approx(worst, abs=1e-6), (a, r)
    assert np.any(sh <= 0) and np.any(sh > 0)
