"""Margin engine (``launcher_cli.physics.margins``) against independent references.

Each test names its reference and tolerance.  The rigid pitch loop throughout:
theta/delta = mu_c / (s^2 - mu_alpha) (aerodynamically unstable), a second-order actuator
(70 rad/s, zeta 0.7) and a PD law Ka + Kr s, negative feedback.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from launcher_cli.physics.margins import (
    MarginsError,
    batch_margins,
    discrete_loop_margins,
    frequency_response,
    loop_margins,
)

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


def test_frequency_response_matches_closed_form():
    # reference: the hand-written L(jw); tolerance 1e-12 relative
    sys = control.ss(RIGID)
    w = np.geomspace(1e-3, 1e4, 500)
    got = frequency_response(sys.A, sys.B, sys.C, sys.D, w, delay=0.02)
    np.testing.assert_allclose(got, l_closed_form(w, 0.02), rtol=1e-12)


@pytest.mark.parametrize("delay", [0.0, 0.02])
def test_rigid_loop_closed_form(delay):
    # references: DC aero margin 20 log10(Ka mu_c / mu_alpha) exactly (1e-12 dB); the gain
    # crossover from brentq on |L| = 1 of the closed form and the phase crossing from brentq on
    # Im L = 0 (both 1e-10 relative), the margins from L there (1e-8 deg / dB)
    rep = loop_margins(RIGID, delay=delay)
    aero = 20 * math.log10(KA * MU_C / MU_A)
    assert rep.aero_gain_margin == pytest.approx(aero, abs=1e-12)
    dc = [c for c in _kinds(rep, "phase") if c.omega == 0.0]
    assert len(dc) == 1 and dc[0].margin == pytest.approx(-aero, abs=1e-12)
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
    # reference: control.stability_margins(returnall=True) on the delay-free loop, 1e-6 rel
    rep = loop_margins(RIGID)
    gm, pm, _sm, w180, wc, _ws = control.stability_margins(RIGID, returnall=True)
    ph = _kinds(rep, "phase")
    np.testing.assert_allclose([c.omega for c in ph], np.sort(w180), rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose([c.margin for c in ph], 20 * np.log10(gm[np.argsort(w180)]),
                               rtol=1e-6)
    g = _kinds(rep, "gain")
    np.testing.assert_allclose([c.omega for c in g], wc, rtol=1e-6)
    np.testing.assert_allclose([c.margin for c in g], pm, rtol=1e-6)
    gm1, pm1, _, _, wc1, _ = control.stability_margins(RIGID)
    assert rep.phase_margin == pytest.approx(pm1, rel=1e-6)
    assert rep.crossover_omega == pytest.approx(wc1, rel=1e-6)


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
    # reference: 1 + L(jwc) e^(-jwc (tau + DM)) = 0 (1e-9), and the closed loop with a
    # 12th-order Pade (control.pade) has a pole within 1e-6 of the imaginary axis at wc
    tau = 0.02
    rep = loop_margins(RIGID, delay=tau)
    wc, dm = rep.crossover_omega, rep.delay_margin
    assert abs(1 + l_closed_form(wc, tau + dm)) < 1e-9
    num, den = control.pade(tau + dm, 12)
    cl = control.feedback(RIGID * control.tf(num, den), 1).poles()
    k = int(np.argmin(np.abs(cl - 1j * wc)))
    assert abs(cl[k].real) < 1e-6 and cl[k].imag == pytest.approx(wc, rel=1e-6)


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
    # python-control disk_margins (skew 0) on a dense grid: ours (refined maximum) is at most
    # the grid value and within 1e-5 of it
    r2 = loop_margins(RIGID)
    dm, dgm, dpm = control.disk_margins(RIGID, np.linspace(0.5, 6.0, 3001))
    assert r2.disk_margin <= dm * (1 + 1e-12)
    assert r2.disk_margin == pytest.approx(dm, rel=1e-5)
    assert r2.disk_gain_margin_db == pytest.approx(dgm, rel=1e-4)
    assert r2.disk_phase_margin_deg == pytest.approx(dpm, rel=1e-4)


def test_discrete_margins_converge_to_half_sample_delay():
    # reference: the continuous loop with a half-sample delay; the ZOH-discretised loop's
    # crossover, phase margin and rigid GM approach it as dt shrinks (each error falls by at
    # least 2.5x per halving of dt); the DC aero margin is exact (ZOH keeps the DC gain)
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
        assert rd.aero_gain_margin == pytest.approx(rc.aero_gain_margin, abs=1e-9)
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
    from launcher_cli.physics.margins import _nyquist_count, _subdivide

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
    from pathlib import Path

    z = np.load(Path(__file__).parent / "data" / "marginal_slosh_loop.npz")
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
