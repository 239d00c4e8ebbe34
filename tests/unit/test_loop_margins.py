"""Margin engine (``launcher_cli.physics.margins``) against independent references.

Each test names its reference and tolerance.  The rigid pitch loop throughout:
theta/delta = mu_c / (s^2 - mu_alpha) (aerodynamically unstable), a second-order actuator
(70 rad/s, zeta 0.7) and a PD law Ka + Kr s, negative feedback.

How each tolerance against a third party or a reference is derived (u = machine epsilon;
the loop matrices come from python-control's realization, whose rounding-size entries
count as a perturbation of the loop):

- test_frequency_response_matches_closed_form: the closed form; 8 n u cond(w) relative per
  frequency, cond the normwise condition of C (jwI - A)^-1 B + D (``_evaluation_cond``).
- test_rigid_loop_closed_form: the closed form and brentq (xtol 1e-14); the DC margin to
  8 n u cond(0) in dB; crossings 1e-10 relative and margins 1e-8 (ours refined to machine
  precision: the error is the evaluation's, cond u |L| / |dL/dw|, below 1e-13; measured
  ratios to the tolerance at most 1e-4).
- test_rigid_loop_against_python_control: control.stability_margins; twice the sum of its
  own error (the Newton step of Im L or |L| - 1 at its frequency, and its margin's
  difference from the closed form there plus slope x frequency error) and ours (1e-10, 1e-8).
- test_delay_margin_puts_a_pole_on_the_axis: control.pade + control.feedback poles; twice
  the sum of the pole's Newton step on 1 + L Pade (evaluated by hand), the Pade's shift of
  the root, ours |1 + L e^(-sT)| / slope and the rounding of those evaluations.
- test_disk_margin_closed_form_and_python_control: the closed form (1e-10); control.
  disk_margins on a grid: the grid's missed maximum |f''| h^2 / 8 (x 2, f'' from the
  closed form) plus 8 n u cond at the peak, carried to the disk gain and phase margins by
  their derivatives.
- test_discrete_margins_converge_to_half_sample_delay: control.c2d (scipy expm); the DC
  margin within the first-order propagation of expm's 16 (n + 1) max(kappa_exp, 1) u and
  of our 8 n u cond(0) (2e-10..6e-10 dB); the convergence rate is a property of the limit.
- test_bending_mode_peak_and_stability, test_marginal_closed_loop_pole_does_not_contradict_
  the_nyquist_count, test_pade_order (test_margins.py): python-control's closed-loop poles
  only counted by sign; the nearest to the axis (0.096; 4.9e-8 against the next at 1.7e-3,
  window 1e-6) lie orders of magnitude beyond the poles' own errors (Newton steps of
  1 + L Pade at each pole: at most 4e-9).
- test_two_modes_with_overlapping_bands_share_their_crossings, test_rigid_delay_margin_
  leaves_out_a_phase_stabilised_mode: crossings of control.frequency_response refined by
  brentq (1e-13); 1e-6 deg and 1e-8 relative, 10^6 above the measured differences (the
  tf polynomials' Horner evaluation is accurate to ~1e-14 relative at these frequencies).
- test_batch_equals_loop_margins_on_random_loops: our two engines (Hessenberg solve against
  eigen-decomposition, cond(V) < 1e5 kept modal): 1e-9, above 1e5 u and 2500 x the
  measured differences.
- test_batch_threads_give_the_same_arrays: exact equality: the same process runs the same
  per-loop operations (stacked eig/solve call LAPACK per matrix, the kernel loops per
  loop); the threads only partition the loops.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import brentq, minimize_scalar

from launcher_cli.physics.margins import (
    MarginsError,
    batch_margins,
    discrete_loop_margins,
    frequency_response,
    loop_margins,
)

from ..conftest import DATA

MU_A, MU_C, W_A, Z_A, KA, KR = 3.38, 4.56, 70.0, 0.7, 1.5, 0.4
S = control.tf("s")
ACT = W_A**2 / (S**2 + 2 * Z_A * W_A * S + W_A**2)
RIGID = (KA + KR * S) * ACT * MU_C / (S**2 - MU_A)


def l_closed_form(w: float | np.ndarray, delay: float = 0.0) -> np.ndarray:
    """L(jw) of the rigid loop written out by hand."""
    w = np.asarray(w, dtype=float)
    act = W_A**2 / (W_A**2 - w**2 + 2j * Z_A * W_A * w)
    return (KA + 1j * KR * w) * act * MU_C / (-(w**2) - MU_A) * np.exp(-1j * w * delay)


def _kinds(rep, kind):
    return [c for c in rep.crossings if c.kind == kind]


def _pm(l_value: complex) -> float:
    return 180.0 - (-math.degrees(np.angle(l_value))) % 360.0


EPS = np.finfo(float).eps


def l_of_s(s: complex) -> complex:
    """The rigid loop's L(s) at any complex s, written out by hand."""
    return (KA + KR * s) * W_A**2 / (s * s + 2 * Z_A * W_A * s + W_A**2) * MU_C / (s * s - MU_A)


def _newton_step(f, x: float) -> float:
    """|f(x) / f'(x)|: how far x is from a simple root of f (a reference's own error,
    computed from an independent evaluation of f; central difference for f')."""
    h = 1e-6 * max(abs(x), 1.0)
    return abs(f(x) / ((f(x + h) - f(x - h)) / (2 * h)))


def _evaluation_cond(sys, w: np.ndarray) -> np.ndarray:
    """Normwise relative condition of L(jw) = C (jwI - A)^-1 B + D in A, B, C, D (what a
    backward-stable evaluation, or a realization rounded to u, moves L by, per u)."""
    a, b, c, d = (np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C, sys.D))
    n = a.shape[0]
    na, nb, nc = np.linalg.norm(a, 2), np.linalg.norm(b), np.linalg.norm(c)
    out = []
    for wi in np.atleast_1d(w):
        r = np.linalg.inv(1j * wi * np.eye(n) - a)
        x, y = r @ b, c @ r
        num = (np.linalg.norm(y) * na * np.linalg.norm(x) + nc * np.linalg.norm(x)
               + np.linalg.norm(y) * nb + abs(d[0, 0]))
        out.append(num / abs((c @ x + d)[0, 0]))
    return np.array(out)


def test_frequency_response_matches_closed_form():
    # reference: the hand-written L(jw); tolerance per frequency 8 n u cond(w), cond the
    # evaluation's condition number (_evaluation_cond: python-control's realization holds
    # rounding-size entries, and our solve is backward stable): 2e-13 at low frequency, up
    # to 1.5e-9 at 1e4 rad/s where |L| ~ w^-3 (measured at most 0.25 u cond)
    sys = control.ss(RIGID)
    w = np.geomspace(1e-3, 1e4, 500)
    got = frequency_response(sys.A, sys.B, sys.C, sys.D, w, delay=0.02)
    ref = l_closed_form(w, 0.02)
    tol = 8 * sys.A.shape[0] * EPS * _evaluation_cond(sys, w)
    assert np.all(np.abs(got - ref) <= tol * np.abs(ref))


@pytest.mark.parametrize("delay", [0.0, 0.02])
def test_rigid_loop_closed_form(delay):
    # references: DC aero margin 20 log10(Ka mu_c / mu_alpha) exactly (1e-12 dB); the gain
    # crossover from brentq on |L| = 1 of the closed form and the phase crossing from brentq on
    # Im L = 0 (both 1e-10 relative), the margins from L there (1e-8 deg / dB)
    rep = loop_margins(RIGID, delay=delay)
    aero = 20 * math.log10(KA * MU_C / MU_A)
    # L(0) from python-control's realization: 8 n u cond(0) relative, in dB (20 / ln 10)
    tol_db = 20 / math.log(10) * 8 * 4 * EPS * float(_evaluation_cond(control.ss(RIGID), 0.0)[0])
    assert rep.aero_gain_margin == pytest.approx(aero, abs=tol_db)
    dc = [c for c in _kinds(rep, "phase") if c.omega == 0.0]
    assert len(dc) == 1 and dc[0].margin == pytest.approx(-aero, abs=tol_db)
    wc = brentq(lambda w: abs(l_closed_form(w, delay)) - 1.0, 0.5, 10.0, xtol=1e-14)
    gains = _kinds(rep, "gain")
    assert len(gains) == 1
    assert gains[0].omega == pytest.approx(wc, rel=1e-10)
    pm = _pm(complex(l_closed_form(wc, delay)))
    assert rep.phase_margin == pytest.approx(pm, abs=1e-8)
    assert rep.crossover_omega == pytest.approx(wc, rel=1e-10)
    assert rep.delay_margin == pytest.approx(math.radians(pm) / wc, rel=1e-8)
    # phase crossings above the crossover: Im L = 0 with Re L < 0
    grid = np.geomspace(3.0, 700.0, 20000)
    im = l_closed_form(grid, delay).imag
    roots = [brentq(lambda w: l_closed_form(w, delay).imag, grid[i], grid[i + 1], xtol=1e-14)
             for i in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]]
    roots = [w for w in roots if l_closed_form(w, delay).real < 0]
    high = [c for c in _kinds(rep, "phase") if c.omega > 0]
    assert len(high) == len(roots)
    for c, w in zip(high, roots, strict=True):
        assert c.omega == pytest.approx(w, rel=1e-10)
        assert c.margin == pytest.approx(-20 * math.log10(abs(l_closed_form(w, delay))),
                                         abs=1e-8)
    assert rep.rigid_gain_margin == pytest.approx(min(c.margin for c in high), abs=1e-12)
    # both counts: one unstable open-loop pole, one CCW encirclement, closed loop stable
    assert rep.stable and rep.n_unstable_open_loop == 1 and rep.nyquist_encirclements == 1
    assert (rep.pade_order > 0) == (delay > 0)


def test_rigid_loop_against_python_control():
    # reference: control.stability_margins(returnall=True) on the delay-free loop.  Its own
    # error, from the closed form: a crossing's frequency is off by the Newton step of Im L
    # (phase) or |L| - 1 (gain) there, a margin by its difference from the closed form at
    # that frequency plus the margin's slope times the frequency's error.  Ours is within
    # 1e-10 relative (frequency) and 1e-8 (dB, deg) of the closed form
    # (test_rigid_loop_closed_form); the tolerance is twice the sum.
    rep = loop_margins(RIGID)
    gm, pm, _sm, w180, wc, _ws = control.stability_margins(RIGID, returnall=True)

    def check(w_ours, m_ours, w_ref, m_ref, root_of, margin_at):
        dw = _newton_step(root_of, w_ref)
        h = 1e-6 * max(w_ref, 1.0)
        slope = abs(margin_at(w_ref + h) - margin_at(w_ref - h)) / (2 * h)
        dm = abs(m_ref - margin_at(w_ref)) + slope * dw
        assert abs(w_ours - w_ref) <= 2 * (dw + 1e-10 * w_ref), (w_ours, w_ref, dw)
        assert abs(m_ours - m_ref) <= 2 * (dm + 1e-8), (m_ours, m_ref, dm)

    def phase_margin_at(w):
        return _pm(complex(l_closed_form(w)))

    def gain_margin_at(w):
        return -20 * math.log10(abs(l_closed_form(w)))

    ph = _kinds(rep, "phase")
    order = np.argsort(w180)
    assert len(ph) == len(w180)
    for c, w, g_lin in zip(ph, w180[order], gm[order], strict=True):
        check(c.omega, c.margin, float(w), 20 * math.log10(g_lin),
              lambda x: float(l_closed_form(x).imag), gain_margin_at)
    g = _kinds(rep, "gain")
    assert len(g) == len(wc)
    for c, w, p_ref in zip(g, wc, pm, strict=True):
        check(c.omega, c.margin, float(w), float(p_ref),
              lambda x: float(abs(l_closed_form(x))) - 1.0, phase_margin_at)
    gm1, pm1, _, _, wc1, _ = control.stability_margins(RIGID)
    check(rep.crossover_omega, rep.phase_margin, float(wc1), float(pm1),
          lambda x: float(abs(l_closed_form(x))) - 1.0, phase_margin_at)


def test_conditionally_stable_reports_aero_and_rigid_margins():
    # the aero-unstable PD loop with a 20 ms delay is conditionally stable: stable, the gain
    # may fall by the aero margin or rise by the rigid margin; scaling the gain by either
    # (reference: closed-loop poles of the scaled loop, 0.5 dB either side) flips stability
    rep = loop_margins(RIGID, delay=0.02)
    assert rep.stable
    assert 0 < rep.aero_gain_margin < rep.rigid_gain_margin
    assert math.isfinite(rep.rigid_gain_margin) and rep.rigid_gain_margin > 6
    for db, stable in [(-rep.aero_gain_margin + 0.5, True), (-rep.aero_gain_margin - 0.5, False),
                       (rep.rigid_gain_margin - 0.5, True), (rep.rigid_gain_margin + 0.5, False)]:
        r = loop_margins(RIGID * 10 ** (db / 20), delay=0.02)
        assert r.stable is stable, db


def _bending_loop(notch: bool):
    wb, zb, kb = 25.0, 0.005, -2.0   # kb < 0: the mode's slope sign makes it destabilising
    plant = MU_C / (S**2 - MU_A) + kb / (S**2 + 2 * zb * wb * S + wb**2)
    loop = (KA + KR * S) * ACT * plant
    if notch:
        loop = loop * (S**2 + 2 * 0.05 * wb * S + wb**2) / (S**2 + 2 * 0.5 * wb * S + wb**2)
    return loop, wb


@pytest.mark.parametrize("notch", [False, True])
def test_bending_mode_peak_and_stability(notch):
    loop, wb = _bending_loop(notch)
    rep = loop_margins(loop, modes={"bending1": wb})
    # reference peak: brute-force sweep of 200,001 points over the band, refined by bounded
    # scalar search on -|L| around the best point; tolerance 1e-6 dB
    sys = control.ss(loop)
    grid = np.linspace(wb / 1.25, wb * 1.25, 200_001)
    mag = np.abs(frequency_response(sys.A, sys.B, sys.C, sys.D, grid))
    k = int(np.argmax(mag))
    res = minimize_scalar(
        lambda w: -abs(frequency_response(sys.A, sys.B, sys.C, sys.D, np.array([w]))[0]),
        bounds=(grid[k - 1], grid[k + 1]), method="bounded", options={"xatol": 1e-12})
    assert rep.mode_peak_gain_db["bending1"] == pytest.approx(20 * math.log10(-res.fun),
                                                             abs=1e-6)
    # reference stability: closed-loop poles of control.feedback (independent of the engine)
    cl = control.feedback(loop, 1).poles()
    n_unstable = int(np.sum(cl.real > 0))
    assert rep.n_unstable_closed_loop == n_unstable
    assert rep.n_unstable_closed_loop == rep.n_unstable_open_loop - rep.nyquist_encirclements
    if notch:
        assert rep.stable and rep.mode_peak_gain_db["bending1"] < -6
        assert math.isnan(rep.mode_phase_margin_deg["bending1"])
        assert "gain-stabilised" in rep.reasons["mode_phase_margin_deg:bending1"]
        assert rep.disk_margin > 0
    else:
        assert not rep.stable and n_unstable == 2 and rep.mode_peak_gain_db["bending1"] > 6
        assert {c.source for c in rep.crossings} == {"rigid", "bending1"}
        assert rep.disk_margin == 0.0


def test_delay_margin_puts_a_pole_on_the_axis():
    # reference: 1 + L(jwc) e^(-jwc (tau + DM)) = 0 (1e-9: ours, the crossing refined to
    # machine precision, measured 6.5e-15), and the closed loop with a 12th-order Pade
    # (control.pade) has a pole at jwc: within twice the sum of python-control's pole error
    # (the Newton step of 1 + L(s) Pade(s), evaluated here by hand), the Pade's own shift of
    # the root (|L| |e^(-jwT) - Pade(jw)| over the slope) and ours (|1 + L e^(-jwT)| over
    # the slope), each floored at the rounding of the evaluation [was: a fixed 1e-6]
    tau = 0.02
    rep = loop_margins(RIGID, delay=tau)
    wc, dm = rep.crossover_omega, rep.delay_margin
    assert abs(1 + l_closed_form(wc, tau + dm)) < 1e-9
    num, den = control.pade(tau + dm, 12)
    cl = control.feedback(RIGID * control.tf(num, den), 1).poles()
    k = int(np.argmin(np.abs(cl - 1j * wc)))

    def pade(s):
        return np.polyval(num, s) / np.polyval(den, s)

    def one_plus(s, delay_factor):
        return 1 + l_of_s(s) * delay_factor(s)

    def step(f, s):
        h = 1e-6 * abs(s)
        return abs(f(s) / ((f(s + h) - f(s - h)) / (2 * h)))

    s0 = 1j * wc
    slope = abs((one_plus(s0 + 1e-6 * wc, pade) - one_plus(s0 - 1e-6 * wc, pade)) / (2e-6 * wc))
    ref_err = step(lambda s: one_plus(s, pade), cl[k])
    pade_err = abs(l_of_s(s0)) * abs(np.exp(-s0 * (tau + dm)) - pade(s0)) / slope
    ours_err = abs(one_plus(s0, lambda s: np.exp(-s * (tau + dm)))) / slope
    # and the rounding of these evaluations themselves (Horner: 2 x 12 u sum |c_i| |s|^i)
    horner = sum(np.polyval(np.abs(c), abs(s0)) / abs(np.polyval(c, s0)) for c in (num, den))
    rounding = EPS * (1 + abs(l_of_s(s0)) * (2 * 12 * horner + 16)) / slope
    tol = 2 * (ref_err + pade_err + ours_err + rounding)
    assert abs(cl[k] - s0) <= tol, (cl[k], s0, ref_err, pade_err, ours_err)


def test_disk_margin_closed_form_and_python_control():
    # closed form: L = 1/(s (s + 1)): |(1 - L)/(2 (1 + L))|^2 = ((u + 1)^2 + u) / (4 ((1 - u)^2
    # + u)) with u = w^2, maximal at u = 1 -> alpha = 2 / sqrt(5) (1e-10); the pole at s = 0
    # exercises the shifted Nyquist contour
    rep = loop_margins(1 / (S * (S + 1)))
    assert rep.disk_margin == pytest.approx(2 / math.sqrt(5), rel=1e-10)
    a = 2 / math.sqrt(5)
    assert rep.disk_gain_margin_db == pytest.approx(20 * math.log10((1 + a / 2) / (1 - a / 2)),
                                                    rel=1e-10)
    assert rep.disk_phase_margin_deg == pytest.approx(math.degrees(2 * math.atan(a / 2)),
                                                      rel=1e-10)
    assert rep.stable and rep.n_unstable_open_loop == 0 and rep.nyquist_encirclements == 0
    # python-control disk_margins (skew 0) on a dense grid: the grid's maximum of
    # f = |(1 - L) / (2 (1 + L))| is at most the true one, so its alpha = 1 / max f is at
    # least ours (refined maximum), up to the rounding of evaluating f (8 n u cond at the
    # peak, _evaluation_cond), and above it by at most the grid's error: a maximum missed by
    # at most half a spacing h, |f''| h^2 / 8 (f'' from the closed form on that grid, x 2
    # for the higher-order terms).  The disk gain and phase margins follow alpha's error
    # through their derivatives.  [Was: 1e-12, 1e-5, 1e-4 relative.]
    r2 = loop_margins(RIGID)
    grid = np.linspace(0.5, 6.0, 3001)
    dm, dgm, dpm = control.disk_margins(RIGID, grid)
    lg = l_closed_form(grid)
    f = np.abs((1 - lg) / (2 * (1 + lg)))
    k = int(np.argmax(f))
    h = grid[1] - grid[0]
    f2 = abs(f[k + 1] - 2 * f[k] + f[k - 1]) / h**2
    rounding = 8 * 4 * EPS * float(_evaluation_cond(control.ss(RIGID), grid[k:k + 1])[0])
    d_alpha = dm * (2 * f2 * h**2 / 8 / f[k] + rounding)
    assert r2.disk_margin <= dm * (1 + rounding)
    assert abs(r2.disk_margin - dm) <= d_alpha, (r2.disk_margin, dm, d_alpha)
    a = r2.disk_margin
    dgm_da = 20 / math.log(10) * (0.5 / (1 + a / 2) + 0.5 / (1 - a / 2))
    dpm_da = math.degrees(1 / (1 + a * a / 4))
    assert abs(r2.disk_gain_margin_db - dgm) <= 2 * dgm_da * d_alpha
    assert abs(r2.disk_phase_margin_deg - dpm) <= 2 * dpm_da * d_alpha


def test_discrete_margins_converge_to_half_sample_delay():
    # reference: the continuous loop with a half-sample delay; the ZOH-discretised loop's
    # crossover, phase margin and rigid GM approach it as dt shrinks (each error falls by at
    # least 2.5x per halving of dt); the DC aero margin is exact (ZOH keeps the DC gain), to
    # the rounding of both DC gains (2e-10..6e-10 dB here)
    plant = control.ss(ACT * MU_C / (S**2 - MU_A))
    a, b = plant.A, plant.B
    c_theta = plant.C
    c_q = c_theta @ a                     # q = d theta / dt (the plant is strictly proper)
    k = KA * c_theta + KR * c_q
    errs = []
    for dt in [0.02, 0.01, 0.005]:
        d_sys = control.c2d(control.ss(a, b, k, 0), dt, method="zoh")
        rd = discrete_loop_margins(d_sys, dt)
        rc = loop_margins(control.ss(a, b, k, 0), delay=dt / 2)
        assert rd.stable and rc.stable
        assert rd.n_unstable_closed_loop == rd.n_unstable_open_loop - rd.nyquist_encirclements
        # the DC gain C (I - Phi)^-1 Gamma of python-control's ZOH (scipy's expm: [Phi
        # Gamma] within 16 (n + 1) max(kappa_exp, 1) u of ||E||) against ours -C A^-1 B (8 n
        # u cond(0)): first-order propagation of both, in dB
        n = a.shape[0]
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n], aug[:n, n:] = a * dt, b * dt
        e_norm = np.linalg.norm(np.block([[d_sys.A, d_sys.B], [np.zeros((1, n)), np.eye(1)]]))
        d_e = 16 * (n + 1) * max(sla.expm_cond(aug), 1.0) * EPS * e_norm
        y = k @ np.linalg.inv(np.eye(n) - d_sys.A)
        x = np.linalg.solve(np.eye(n) - d_sys.A, d_sys.B)
        rel = np.linalg.norm(y) * d_e * (np.linalg.norm(x) + 1) / abs((y @ d_sys.B)[0, 0])
        rel += 8 * n * EPS * float(_evaluation_cond(control.ss(a, b, k, 0), [0.0])[0])
        assert rd.aero_gain_margin == pytest.approx(rc.aero_gain_margin,
                                                    abs=20 / math.log(10) * rel)
        errs.append([abs(rd.crossover_omega / rc.crossover_omega - 1),
                     abs(rd.phase_margin - rc.phase_margin),
                     abs(rd.rigid_gain_margin - rc.rigid_gain_margin)])
    errs_a = np.array(errs)
    assert np.all(errs_a[1:] * 2.5 < errs_a[:-1])
    assert errs_a[-1, 1] < 0.05


def _random_loop(rng: np.random.Generator, n_pairs: int = 3, n_real: int = 2):
    blocks = []
    for _ in range(n_pairs):
        w = rng.uniform(1.0, 60.0)
        z = rng.choice([0.005, 0.02, 0.1, 0.4])
        blocks.append(np.array([[-z * w, w * math.sqrt(1 - z * z)],
                                [-w * math.sqrt(1 - z * z), -z * w]]))
    for _ in range(n_real):
        blocks.append(np.array([[rng.uniform(-30.0, 2.0)]]))
    a0 = np.zeros((sum(x.shape[0] for x in blocks),) * 2)
    i = 0
    for blk in blocks:
        m = blk.shape[0]
        a0[i:i + m, i:i + m] = blk
        i += m
    n = a0.shape[0]
    t = np.eye(n) + 0.3 * rng.standard_normal((n, n)) / math.sqrt(n)
    a = t @ a0 @ np.linalg.inv(t)
    b = rng.standard_normal((n, 1))
    c = rng.standard_normal((1, n))
    w_mid = rng.uniform(1.0, 20.0)
    g = frequency_response(a, b, c, np.zeros((1, 1)), np.array([w_mid]))[0]
    return a, b, c / abs(g), np.zeros((1, 1))


def test_batch_equals_loop_margins_on_random_loops():
    # reference: loop_margins (Hessenberg evaluation, Illinois refinement) per loop against
    # batch_margins (eigen-decomposition, compiled Newton kernel); same crossings, 1e-9
    rng = np.random.default_rng(7)
    loops = [_random_loop(rng) for _ in range(50)]
    a, b, c, d = (np.stack([lp[k] for lp in loops]) for k in range(4))
    out = batch_margins(a, b, c, d)
    n_total = 0
    for i, lp in enumerate(loops):
        rep = loop_margins(lp)        # also checks pole count against Nyquist count
        assert rep.n_unstable_closed_loop == (rep.n_unstable_open_loop
                                              - rep.nyquist_encirclements)
        for kind, kw, km, kn in [("gain", "wc", "pm", "n_gain"), ("phase", "w180", "gm",
                                                                  "n_phase")]:
            ref = _kinds(rep, kind)
            assert int(out[kn][i]) == len(ref), (i, kind)
            got_w = out[kw][i, :len(ref)]
            np.testing.assert_allclose(got_w, [x.omega for x in ref], rtol=1e-9, atol=1e-12)
            got_m = out[km][i, :len(ref)]
            for gm, x in zip(got_m, ref, strict=True):
                assert abs(gm - x.margin) <= 1e-9 * max(1.0, abs(x.margin))
            n_total += len(ref)
        for key in ["aero_gain_margin", "rigid_gain_margin", "phase_margin", "delay_margin",
                    "rigid_delay_margin", "crossover_omega"]:
            x, y = float(out[key][i]), getattr(rep, key)
            assert (math.isnan(x) and math.isnan(y)) or abs(x - y) <= 1e-9 * max(1.0, abs(y))
    assert n_total > 100


def test_hidden_unstable_mode_enters_both_counts():
    # an uncontrollable unstable state: open-loop P and the closed-loop poles both hold it,
    # so Z = P - N still balances and the loop is reported unstable
    sys = control.ss(RIGID)
    n = sys.nstates
    a = np.zeros((n + 1, n + 1))
    a[:n, :n] = sys.A
    a[n, n] = 0.5
    b = np.vstack([sys.B, [[0.0]]])
    c = np.hstack([sys.C, [[1.0]]])
    rep = loop_margins((a, b, c, sys.D))
    assert rep.n_unstable_open_loop == 2 and rep.n_unstable_closed_loop == 1
    assert not rep.stable and rep.nyquist_encirclements == 1


def test_classification_drift_and_modes():
    # a slow drift-like pole pair gives a gain crossing far below the rigid crossover: it is
    # "drift", the crossover stays the rigid one, its delay margin still counts
    drift = (S**2 + 0.02 * S + 0.01) / (S**2 + 0.002 * S + 0.0004)
    rep = loop_margins(RIGID * drift, modes={"bending1": 25.0})
    src = {c.source for c in rep.crossings if c.kind == "gain"}
    assert "drift" in src
    rigid = [c for c in rep.crossings if c.kind == "gain" and c.source == "rigid"]
    assert rep.crossover_omega == pytest.approx(max(c.omega for c in rigid))
    assert rep.delay_margin == pytest.approx(min(c.delay_margin for c in rep.crossings
                                                 if c.kind == "gain"))
    assert all(c.omega < 0.3 * rep.crossover_omega for c in rep.crossings if c.source == "drift")


def test_bad_input():
    with pytest.raises(ValueError, match="SISO"):
        loop_margins((np.eye(2), np.ones((2, 2)), np.ones((1, 2)), np.zeros((1, 1))))
    with pytest.raises(ValueError, match="delay"):
        loop_margins(RIGID, delay=-1.0)
    assert issubclass(MarginsError, ArithmeticError)


def test_batch_threads_give_the_same_arrays():
    """Sharing the loops among threads changes nothing (bit-identical arrays)."""
    rng = np.random.default_rng(11)
    n = 160
    a = np.stack([np.diag(-rng.uniform(0.5, 3.0, 4)) + 0.3 * rng.normal(size=(4, 4))
                  for _ in range(n)])
    b = rng.normal(size=(n, 4, 1))
    c = rng.normal(size=(n, 1, 4))
    d = np.zeros((n, 1, 1))
    one = batch_margins(a, b, c, d, 0.01, workers=1)
    two = batch_margins(a, b, c, d, 0.01, workers=2)
    for k in one:
        np.testing.assert_array_equal(one[k], two[k])


def test_nyquist_recount_on_a_finer_grid_finds_a_loop_between_two_points():
    """1 + L winding once around 0 inside one interval of the grid leaves both ends with
    the same phase, so the count on that grid misses it; the eight-fold grid of the recount
    (``_report`` retries with it before calling a disagreement) sees it."""
    from launcher_cli.physics.margins.stability import nyquist_count as _nyquist_count
    from launcher_cli.physics.margins.stability import subdivide as _subdivide

    w0, width = 10.0, 0.05

    def one_plus_l(w):          # one full turn of the phase across w0 +- a few widths
        w = np.asarray(w, dtype=float)
        return 2.0 * np.exp(2j * np.pi / (1.0 + np.exp(-(w - w0) / width)))

    coarse = np.array([0.0, 1.0, w0 - 0.5, w0 + 0.5, 1e3])
    assert _nyquist_count(one_plus_l, coarse, complex(2.0)) == 0      # missed
    grid = _subdivide(coarse, 8)
    assert np.all(np.diff(grid) > 0) and set(coarse) <= set(grid)
    assert _nyquist_count(one_plus_l, grid, complex(2.0)) == 2       # one turn, both halves


def test_marginal_closed_loop_pole_does_not_contradict_the_nyquist_count():
    """A dispersed shipped loop (t = 85 s, vertex--+-, an optimised notch; stored in
    tests/data) has a slosh pair at Re = +4.9e-8, within the marginal tolerance of the axis:
    the pole count calls it marginal, the Nyquist count on the axis includes it. Pade orders
    2-26 (python-control) and a 2e6-point brute-force Nyquist sum agree on that; the verdict
    is stable with the marginal pair named, not a MarginsError."""

    z = np.load(DATA / "marginal_slosh_loop.npz")
    delay = float(z["delay"]) * float(z["dscale"])
    modes = {f"m{i}": float(w) for i, w in enumerate(z["modes"])}
    rep = loop_margins((z["A"], z["B"], z["C"], z["D"]), delay, modes=modes,
                       omega_range=(float(z["rng"][0]), float(z["rng"][1])))
    assert rep.stable and rep.n_unstable_closed_loop == 0
    assert "stability boundary" in rep.reasons["stable"]
    num, den = control.pade(delay, 12)
    cl = control.feedback(control.series(control.ss(control.tf(num, den)),
                                         control.ss(z["A"], z["B"], z["C"], z["D"])), 1).poles()
    near = cl[np.abs(cl.real) < 1e-6]
    assert len(near) == 2 and np.all(np.abs(np.abs(near.imag) - 9.3886) < 1e-3)
    assert np.all(cl[np.abs(cl.real) >= 1e-6].real < 0)


def _gain_crossings(loop, tau):
    """Independent gain crossings of ``loop e^(-s tau)``: a 400,001-point grid of control's
    frequency response, each sign change of ln|L| refined by brentq (1e-13); (w, PM [deg])."""
    def lj(w):
        return complex(np.asarray(control.frequency_response(loop, [w]).complex).ravel()[0]
                       * np.exp(-1j * w * tau))

    grid = np.geomspace(0.01, 1000.0, 400_001)
    f = np.log(np.abs(np.asarray(control.frequency_response(loop, grid).complex).ravel()))
    idx = np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0]
    ws = [brentq(lambda w: math.log(abs(lj(w))), grid[i], grid[i + 1], xtol=1e-13)
          for i in idx]
    return [(w, _pm(lj(w))) for w in ws]


def test_two_modes_with_overlapping_bands_share_their_crossings():
    # two phase-stabilised modes 6 % apart (two tanks' slosh): each crossing is classified to
    # the nearer mode, but each mode's phase margin is the smallest |PM| of every gain
    # crossing in its own band (reference: _gain_crossings, banded by hand; 1e-6 deg)
    w1, w2, band = 25.0, 26.5, 0.25
    plant = (MU_C / (S**2 - MU_A) + 2.0 / (S**2 + 2 * 0.005 * w1 * S + w1**2)
             + 1.5 / (S**2 + 2 * 0.005 * w2 * S + w2**2))
    loop = (KA + KR * S) * ACT * plant
    rep = loop_margins(loop, delay=0.02, modes={"m1": w1, "m2": w2}, band=band)
    cr = _gain_crossings(loop, 0.02)
    own = {c.source for c in rep.crossings if c.kind == "gain"}
    for name, w0 in (("m1", w1), ("m2", w2)):
        ref = [abs(p) for w, p in cr if abs(math.log(w / w0)) <= math.log1p(band)]
        assert ref
        assert rep.mode_phase_margin_deg[name] == pytest.approx(min(ref), abs=1e-6)
    assert {"m1", "m2"} - own or min(
        abs(c.margin) for c in rep.crossings if c.kind == "gain" and c.source == "m1") != min(
        abs(c.margin) for c in rep.crossings if c.kind == "gain" and c.source == "m2")


def test_rigid_delay_margin_leaves_out_a_phase_stabilised_mode():
    # a mode whose slope sign stabilises it (kb > 0) crosses 0 dB in its band: it is
    # phase-stabilised.  Reference: the gain crossings of the loop found independently (a
    # 400,001-point grid of control's frequency response, each sign change of |L| - 1 refined
    # by brentq to 1e-13), classified by hand (within a factor 1.25 of the mode: the mode's),
    # each with DM = PM / w.  delay_margin is the smallest of all, rigid_delay_margin the
    # smallest of the rigid ones, both to 1e-8; the mode's is the smaller, so the two differ.
    wb, zb, kb = 25.0, 0.005, 2.0
    loop = (KA + KR * S) * ACT * (MU_C / (S**2 - MU_A) + kb / (S**2 + 2 * zb * wb * S + wb**2))
    tau = 0.02
    rep = loop_margins(loop, delay=tau, modes={"bending1": wb})

    def lj(w):
        return complex(np.asarray(control.frequency_response(loop, [w]).complex).ravel()[0]
                       * np.exp(-1j * w * tau))

    grid = np.geomspace(0.01, 1000.0, 400_001)
    mag = np.abs(np.asarray(control.frequency_response(loop, grid).complex).ravel())
    f = np.log(mag)
    idx = np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0]
    ws = [brentq(lambda w: math.log(abs(lj(w))), grid[i], grid[i + 1], xtol=1e-13)
          for i in idx]
    dms = []
    for w in ws:
        pm = _pm(lj(w))
        dms.append((math.radians(pm if pm >= 0 else pm + 360.0) / w,
                    abs(math.log(w / wb)) <= math.log(1.25)))
    mode_dm = [d for d, in_band in dms if in_band]
    rigid_dm = [d for d, in_band in dms if not in_band]
    assert mode_dm and rigid_dm
    assert min(mode_dm) < min(rigid_dm)
    assert rep.delay_margin == pytest.approx(min(d for d, _ in dms), rel=1e-8)
    assert rep.rigid_delay_margin == pytest.approx(min(rigid_dm), rel=1e-8)
    assert math.isfinite(rep.mode_phase_margin_deg["bending1"])


def test_frequency_response_at_a_pole_is_not_finite_and_exact_elsewhere():
    """A double integrator, L = 1/s^2 (closed form): at s = 0, a pole, the response is
    not finite (the compiled elimination must not raise on the zero pivot); at w = 1 and 2
    it is -1/w^2 to rounding (8 n u: the elimination of a 2 x 2 system)."""
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b, c, d = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), np.array([[0.0]])
    out = frequency_response(a, b, c, d, np.array([0.0, 1.0, 2.0]))
    assert not np.isfinite(out[0])
    np.testing.assert_allclose(out[1:], [-1.0, -0.25], rtol=16 * np.finfo(float).eps, atol=0)
