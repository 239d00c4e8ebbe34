"""In-process tests; the CLI runs of the same subject are in
tests/integration/test_sdre_cli.py.  References and tolerances:

SDRE-FOS: Riccati and gains against scipy/python-control, FOS exactness, the benchmark's
SDC, zero-order hold against scipy.signal, the seed example, integration convergence, and
bad input.

Tolerances against a reference (u = machine epsilon; a third party's accuracy is never
asserted, only used, as its own residual computed here allows):

- test_expm_small_matches_scipy: scipy.linalg.expm; 2 x 16 n max(kappa_exp, 1) u relative,
  kappa_exp from scipy.linalg.expm_cond (each result's error ~ condition x backward error).
- test_zoh_matches_scipy_cont2discrete_at_both_rates: scipy.signal.cont2discrete; the same
  expm bound on [g h], x (N + 1) at the slow rate (ours is the N-th power).
- test_fos_blocks_are_the_errata_definitions: the blocks from numpy matrix powers;
  componentwise 2 N (n + 1) u |C| |g|^j (|h|) (rounding of both product orders).
- test_sdre_gain_on_lti_plant_equals_discrete_lqr, test_compiled_step_matches_numpy_
  implementation, test_batched_newton_matches_scipy, test_integral_gain_on_lti_plant_equals_
  lqr_of_the_augmented_system: scipy.linalg.solve_discrete_are, control.dlqr, SLICOT SB02OD
  (``dare``); P and K within the sum of both solutions' first-order error bounds, each
  ||res||_F / sep (sep: smallest singular value of I - kron(Acl', Acl'), computed here),
  x 2 (``_same_dare_solution``).  Ours: its residual within the rounding of the residual's
  own evaluation (4 n u |G'||P||G| ..., Higham 2002, 3.5).
- test_compiled_step_matches_numpy_implementation (FOS gains): kernel against the numpy path,
  8 cond(C0)^2 u relative (normal equations, Higham 2002, 20.4).
- test_closed_loop_eigenvalues_with_fos_are_those_of_g_minus_hk_plus_zeros: numpy eig of
  the lifted loop against eig(G - HK) and zeros; kappa(lambda) ||big|| u (cond(C0)^2 + n^2),
  kappa from left and right eigenvectors (the spectral projector for the semisimple zero).
- test_benchmark_sdc_reproduces_f_on_random_states: A(x) x = f(x) exactly in exact
  arithmetic; 256 u (|A| |x| + |f|) componentwise (measured at most 31 u).
- test_observability_index_and_fos_rank_test_are_one_tolerance: integer indices decided by
  sigma_min / sigma_max against RANK_TOL = 1e-7; the nearest ratios are 8.9e-8 (N = 8) and
  1.3e-7 (N = 9), 11 % and 30 % from it, while rounding moves a ratio by ~u / ratio (2e-9).
- test_fos_estimate_is_exact_on_noise_free_lti_plant, test_fos_estimate_exact_with_a_
  second_order_actuator: against the RK4 truth; 1e-10 absolute (measured 1.2e-14) and 1e-8
  of each state's range: the truth's own RK4 truncation at 10 steps per Delta with the
  60 rad/s actuator (measured 6.56e-9, the same to five digits on every BLAS kernel tried:
  truncation, not rounding).
- The other closed-loop runs (settling, README figures) are lvdyn's own results; their
  docstrings state the measured values and margins.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.signal import cont2discrete

from launcher_cli.config import load_config
from launcher_cli.physics.expressions import ExpressionError, ExpressionPlant, compile_expression
from launcher_cli.physics.plants import MissileBenchmark
from launcher_cli.physics.sdre import (
    dare,
    dare_newton,
    expm_small,
    fos_gains,
    gain,
    observability_index,
    zoh_fast_slow,
)
from launcher_cli.physics.sdre_sim import (
    ControllerSettings,
    TruthSettings,
    sdrefos_step,
    simulate_sdre_fos,
)

from ..conftest import CONFIGS

# a lightly damped, open-loop unstable LTI plant (4 states, 1 input)
A_LTI = np.array([[0.0, 1.0, 0.0, 0.0], [2.0, -0.1, 0.5, 0.0], [0.0, 0.0, -1.0, 1.0],
                  [0.0, 0.3, -4.0, -0.2]])
B_LTI = np.array([[0.0], [1.0], [0.0], [0.5]])
C_LTI = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
Q = np.diag([100.0, 100.0, 23.0, 100.0])
R = np.array([[6e3]])
EPS = np.finfo(float).eps


def _dare_residual(g, h, q, r, p):
    """``G'PG - G'PH (R + H'PH)^-1 H'PG + Q - P`` written out here (not lvdyn's
    riccati_residual), and the rounding of its own evaluation (Higham 2002, 3.5:
    ``|fl(AB) - AB| <= n u |A| |B|``, summed over the terms) [Frobenius norms]."""
    n = g.shape[0]
    hp = h.T @ p
    k = np.linalg.solve(r + hp @ h, hp @ g)
    res = g.T @ p @ g - g.T @ p @ h @ k + q - p
    ag, ap = np.abs(g), np.abs(p)
    rounding = 4 * n * EPS * (np.linalg.norm(ag.T @ ap @ ag)
                              + np.linalg.norm(ag.T @ ap @ np.abs(h) @ np.abs(k))
                              + np.linalg.norm(q) + np.linalg.norm(p))
    return np.linalg.norm(res), rounding


def _dare_error(g, h, q, r, p):
    """First-order bounds on the distance of an approximate DARE solution ``p`` (any
    solver's) from the stabilising solution, computed from its own residual:
    ``(||P - P*||_F, ||K(P) - K*||_F)``.  The residual's derivative at ``P*`` is ``dP ->
    Acl' dP Acl - dP`` (``Acl = G - HK``), so ``||P - P*|| <= ||res|| / sep`` with ``sep`` the
    smallest singular value of ``I - kron(Acl', Acl')``; ``dK = (R + H'PH)^-1 H' dP Acl``.
    The residual is floored at its evaluation's rounding (what a solution at round-off
    shows)."""
    n = g.shape[0]
    m = r + h.T @ p @ h
    k = np.linalg.solve(m, h.T @ p @ g)
    acl = g - h @ k
    sep = np.linalg.svd(np.eye(n * n) - np.kron(acl.T, acl.T), compute_uv=False)[-1]
    res, rounding = _dare_residual(g, h, q, r, p)
    dp = max(res, rounding) / sep
    dk = (np.linalg.norm(np.linalg.solve(m, h.T), 2) * dp * np.linalg.norm(acl, 2)
          + 4 * n * EPS * np.linalg.cond(m) * np.linalg.norm(k))
    return dp, dk


def _same_dare_solution(g, h, q, r, p1, p2, k1=None, k2=None):
    """P1 and P2 (and their gains K1, K2, if given) are the same stabilising solution within
    the sum of their own first-order error bounds (x 2 for the second-order terms and for
    evaluating sep at a computed Acl)."""
    e1, e2 = _dare_error(g, h, q, r, p1), _dare_error(g, h, q, r, p2)
    tol_p, tol_k = 2 * (e1[0] + e2[0]), 2 * (e1[1] + e2[1])
    assert np.linalg.norm(p1 - p2) <= tol_p, (np.linalg.norm(p1 - p2), tol_p)
    if k1 is not None and k2 is not None:
        assert np.linalg.norm(k1 - k2) <= tol_k, (np.linalg.norm(k1 - k2), tol_k)


def test_expm_small_matches_scipy():
    """Ours and scipy's expm each have a relative error of order kappa_exp(m) n u (the
    condition number, scipy.linalg.expm_cond, computed here, times the backward error of
    scaling and squaring; Higham 2008, ch. 10); the two within 2 x 16 n max(kappa, 1) u
    (measured 14 kappa u at scale 40, where kappa = 199: a fixed 1e-12 was 0.6 used)."""
    rng = np.random.default_rng(3)
    for scale in (1e-3, 0.3, 5.0, 40.0):
        m = scale * rng.standard_normal((5, 5))
        ref = sla.expm(m)
        tol = 2 * 16 * 5 * max(sla.expm_cond(m), 1.0) * EPS
        assert np.linalg.norm(expm_small(m) - ref) <= tol * np.linalg.norm(ref), scale


def test_zoh_matches_scipy_cont2discrete_at_both_rates():
    """Both are the exponential of the augmented matrix [[A, B], [0, 0]] dt (scipy's at
    each rate, ours at Delta and its N-th power for T): [g h] within the expm bound of
    test_expm_small_matches_scipy, 2 x 16 n max(kappa_exp, 1) u of ||E||, times N + 1 for
    the powers' products (measured 5e-17 and 1.9e-16 of ||E||)."""
    fm = zoh_fast_slow(A_LTI, B_LTI, C_LTI, 0.005, 4)
    for dt, n_pow, (g, h) in ((0.005, 1, (fm.g, fm.h)), (0.02, 4, (fm.G, fm.H))):
        gd, hd, *_ = cont2discrete((A_LTI, B_LTI, C_LTI, np.zeros((2, 1))), dt, "zoh")
        aug = np.zeros((5, 5))
        aug[:4, :4], aug[:4, 4:] = A_LTI * dt, B_LTI * dt
        e_ref = np.block([[gd, hd], [np.zeros((1, 4)), np.eye(1)]])
        tol = (n_pow + 1) * 2 * 16 * 5 * max(sla.expm_cond(aug), 1.0) * EPS
        err = np.linalg.norm(np.hstack([g, h]) - np.hstack([gd, hd]))
        assert err <= tol * np.linalg.norm(e_ref), (dt, err, tol)


def test_fos_blocks_are_the_errata_definitions():
    fm = zoh_fast_slow(A_LTI, B_LTI, C_LTI, 0.005, 4)
    g, h = fm.g, fm.h
    c0 = np.vstack([C_LTI @ np.linalg.matrix_power(g, j) for j in range(4)])
    d0 = np.vstack([C_LTI @ sum((np.linalg.matrix_power(g, i) @ h for i in range(j)),
                                np.zeros((4, 1))) for j in range(4)])
    # the same g, h products in another order: componentwise within the rounding of both,
    # 2 N (n + 1) u |C| |g|^j (|h|) (Higham 2002, 3.5; measured: identical)
    ag, ah = np.abs(g), np.abs(h)
    s_c0 = np.vstack([np.abs(C_LTI) @ np.linalg.matrix_power(ag, j) for j in range(4)])
    s_d0 = np.vstack([np.abs(C_LTI) @ sum((np.linalg.matrix_power(ag, i) @ ah for i in range(j)),
                                          np.zeros((4, 1))) for j in range(4)])
    tol = 2 * 4 * (4 + 1) * EPS
    assert np.all(np.abs(fm.C0 - c0) <= tol * s_c0)
    assert np.all(np.abs(fm.D0 - d0) <= tol * s_d0)


def test_sdre_gain_on_lti_plant_equals_discrete_lqr():
    """The cold (direct solve, Newton-polished) and warm (compiled Newton) paths against
    scipy's solve_discrete_are and python-control's dlqr, each reference trusted to what its
    own Riccati residual allows (``_same_dare_solution``: ||dP|| <= ||res|| / sep; on this
    plant sep = 8.0e-3, scipy's relative residual 3e-13..7e-13 and python-control's
    4e-9..2e-8 depending on the BLAS kernel).  Ours must be at round-off: its residual
    within the rounding of the residual's own evaluation (measured 2.4e-16 relative)."""
    ctl = ControllerSettings(0.02, 4, Q, R, C_LTI, np.array([1.0]))
    k_cold, p, ly, lu, warm, *_ = sdrefos_step(A_LTI, B_LTI, ctl, None, Q, R)
    assert not warm
    fm = zoh_fast_slow(A_LTI, B_LTI, C_LTI, 0.005, 4)
    res, rounding = _dare_residual(fm.G, fm.H, Q, R, p)
    assert res <= rounding, (res, rounding)
    p_scipy = sla.solve_discrete_are(fm.G, fm.H, Q, R)
    k_scipy = np.linalg.solve(R + fm.H.T @ p_scipy @ fm.H, fm.H.T @ p_scipy @ fm.G)
    _same_dare_solution(fm.G, fm.H, Q, R, p, p_scipy, k_cold, k_scipy)
    k_ref, s_ref, _ = control.dlqr(fm.G, fm.H, Q, R)
    _same_dare_solution(fm.G, fm.H, Q, R, p, s_ref, k_cold, k_ref)
    k_warm, p_warm, _, _, warm, *_ = sdrefos_step(A_LTI, B_LTI, ctl, 0.9 * k_cold, Q, R)
    assert warm
    _same_dare_solution(fm.G, fm.H, Q, R, p_warm, p_scipy, k_warm, k_scipy)


def test_closed_loop_eigenvalues_with_fos_are_those_of_g_minus_hk_plus_zeros():
    """Lifted closed loop on z = (x_k, x_{k-1}, u_{k-1}) with the FOS estimate."""
    ctl = ControllerSettings(0.02, 4, Q, R, C_LTI, np.array([1.0]))
    k, _, ly, lu, *_ = sdrefos_step(A_LTI, B_LTI, ctl, None, Q, R)
    fm = zoh_fast_slow(A_LTI, B_LTI, C_LTI, 0.005, 4)
    n = 4
    # x_hat_k = Ly (C0 x_{k-1} + D0 u_{k-1}) + Lu u_{k-1};  u_k = -K x_hat_k
    est_x = ly @ fm.C0
    est_u = ly @ fm.D0 + lu
    big = np.zeros((2 * n + 1, 2 * n + 1))
    big[:n, n:2 * n] = fm.G @ est_x - fm.H @ k @ est_x
    big[:n, 2 * n:] = fm.G @ est_u - fm.H @ k @ est_u
    big[n:2 * n, n:2 * n] = est_x
    big[n:2 * n, 2 * n:] = est_u
    big[2 * n:, n:2 * n] = -k @ est_x
    big[2 * n:, 2 * n:] = -k @ est_u
    ev = np.sort_complex(np.linalg.eigvals(big))
    ref = np.sort_complex(np.concatenate([np.linalg.eigvals(fm.G - fm.H @ k),
                                          np.zeros(n + 1)]))
    # an eigenvalue moves by at most kappa times a perturbation of the matrix (computed
    # here: ||x|| ||y|| / |y'x| for the simple ones, the norm of the spectral projector for
    # the semisimple zero, rank(big) = rank(big^2) = n): the FOS identities Ly C0 = G and
    # Ly D0 + Lu = H hold to the normal equations' cond(C0)^2 u (Higham 2002, 20.4), and
    # each eigensolver is backward stable to about n u ||big|| (measured 5e-13, tol 1.5e-9)
    w, vl, vr = sla.eig(big, left=True, right=True)
    simple = np.abs(w) > 1e-3
    yx = np.sum(vl.conj() * vr, axis=0)[simple]
    kappa = np.max(np.linalg.norm(vl[:, simple], axis=0) * np.linalg.norm(vr[:, simple], axis=0)
                   / np.abs(yx))
    proj = (vr[:, simple] / yx) @ vl[:, simple].conj().T
    kappa = max(kappa, np.linalg.norm(np.eye(2 * n + 1) - proj, 2))
    tol = kappa * np.linalg.norm(big) * EPS * (np.linalg.cond(fm.C0) ** 2 + big.shape[0] ** 2)
    np.testing.assert_allclose(np.sort(np.abs(ev)), np.sort(np.abs(ref)), rtol=0, atol=tol)
    assert np.all(np.abs(np.linalg.eigvals(fm.G - fm.H @ k)) < 1)


def test_compiled_step_matches_numpy_implementation():
    """The numba kernel against the numpy path (zoh_fast_slow, dare_newton, fos_gains).
    Riccati: every solution (kernel, numpy Newton, SLICOT's SB02OD through ``dare``) within
    the sum of their own residual bounds (``_same_dare_solution``), the kernel's reported
    residual at round-off (< 1e-13; measured 1e-16).  FOS gains: two evaluations of the
    normal equations, each within ``cond(C0)^2 u`` relative (Higham 2002, 20.4; x 8), the
    gains built on them (Lu = H - Ly D0, Lk = G - Ly C0k) within that times |Ly| |D0|
    (|C0k|) absolute."""
    from launcher_cli.physics.sdre import RANK_TOL, fos_gains_partial
    from launcher_cli.physics.sdre_kernel import fast_step

    def fos_close(got, ref, c0e, ly_ref, rhs):
        tol = 8 * (np.linalg.cond(c0e) ** 2 + 4 * 4) * EPS
        err = np.linalg.norm(got - ref)
        assert err <= tol * (np.linalg.norm(ref) + np.linalg.norm(ly_ref) *
                             np.linalg.norm(rhs)), (err, tol)

    fm = zoh_fast_slow(A_LTI, B_LTI, C_LTI, 0.005, 4)
    p_ref = dare(fm.G, fm.H, Q, R)
    k_ref = gain(fm.G, fm.H, R, p_ref)
    every = np.arange(4)
    k, p, ly, lu, status, res, *_ = fast_step(A_LTI, B_LTI, C_LTI, 0.005, 4, Q, R,
                                             0.97 * k_ref, 4, every, RANK_TOL)
    assert status == 0 and res < 1e-13
    p_np, k_np, _ = dare_newton(fm.G, fm.H, Q, R, 0.97 * k_ref)
    ly_np, lu_np = fos_gains(fm)
    _same_dare_solution(fm.G, fm.H, Q, R, p, p_ref, k, k_ref)
    _same_dare_solution(fm.G, fm.H, Q, R, p, p_np, k, k_np)
    fos_close(ly, ly_np, fm.C0, ly_np, np.zeros(1))
    fos_close(lu, lu_np, fm.C0, ly_np, fm.D0)
    # the last state known, the Riccati equation of states 0, 1, 3 only
    sub = np.array([0, 1, 3])
    gs, hs, qs = fm.G[np.ix_(sub, sub)], fm.H[sub], Q[np.ix_(sub, sub)]
    ps_ref = dare(gs, hs, qs, R)
    ks_ref = gain(gs, hs, R, ps_ref)
    k, ps, ly, lu, status, _, _, _, lk = fast_step(A_LTI, B_LTI, C_LTI, 0.005, 4, qs, R,
                                                   0.97 * ks_ref, 3, sub, RANK_TOL)
    assert status == 0 and k[0, 2] == 0.0
    _same_dare_solution(gs, hs, qs, R, ps, ps_ref, k[:, sub], ks_ref)
    ly_r, lu_r, lk_r = fos_gains_partial(fm, 3)
    c0e = fm.C0[:, :3]
    fos_close(ly, ly_r, c0e, ly_r, np.zeros(1))
    fos_close(lu, lu_r, c0e, ly_r, fm.D0)
    fos_close(lk, lk_r, c0e, ly_r, fm.C0[:, 3:])
    # a rank-deficient C0 is reported, not silently used
    status = fast_step(A_LTI, B_LTI, C_LTI, 0.005, 1, Q, R, k_ref, 4, every, RANK_TOL)[4]
    assert status == 2


def test_batched_newton_matches_scipy():
    """Eight perturbed plants at once; each P against scipy's solve_discrete_are within the
    sum of both residual bounds (``_same_dare_solution``), not a fixed 1e-10."""
    rng = np.random.default_rng(5)
    gs, hs, ks = [], [], []
    for _ in range(8):
        a = A_LTI + 0.2 * rng.standard_normal((4, 4))
        fm = zoh_fast_slow(a, B_LTI, C_LTI, 0.005, 4)
        gs.append(fm.G)
        hs.append(fm.H)
        ks.append(gain(fm.G, fm.H, R, dare(fm.G, fm.H, Q, R)))
    g, h = np.array(gs), np.array(hs)
    p, k, ok = dare_newton(g, h, Q, R, 0.95 * np.array(ks))
    assert ok.all()
    for i in range(8):
        ref = sla.solve_discrete_are(g[i], h[i], Q, R)
        _same_dare_solution(g[i], h[i], Q, R, p[i], ref, k[i], gain(g[i], h[i], R, ref))


def lti_plant():
    a = [[repr(float(v)) for v in row] for row in A_LTI]
    f = [" + ".join(f"{float(A_LTI[i, j])!r}*x{j}" for j in range(4)) for i in range(4)]
    return ExpressionPlant.build(["x0", "x1", "x2", "x3"], ["u"], {}, f,
                                 [[repr(float(v))] for v in B_LTI[:, 0]], a, [])


def test_fos_estimate_is_exact_on_noise_free_lti_plant():
    plant = lti_plant()
    ctl = ControllerSettings(0.02, 4, Q, R, C_LTI, np.array([10.0]))
    tr = TruthSettings(steps_per_sub=50)
    rec = simulate_sdre_fos(plant, plant, np.array([0.1, 0.0, -0.05, 0.02]), 4.0,
                            lambda t: 0.0, ctl, tr, alpha_index=None)
    err = np.abs(rec.estimate[1:] - rec.state[1:])
    assert err.max() < 1e-10
    assert np.abs(rec.state[-1]).max() < 0.5 * np.abs(rec.state[0]).max()


def test_observability_index_and_fos_rank_test_are_one_tolerance():
    """One output of the 4-state plant: rank 4 from N = 4 samples on, but sigma_min /
    sigma_max of C0 is 7e-9 there (2.5e-8 at 5 ...): the index is the first N whose C0
    passes RANK_TOL (9, ratio 1.3e-7), and the FOS accepts exactly that N, not N - 1, with
    the same message as the index check (the tolerances were 1e-10 and 1e-7 before)."""
    from launcher_cli.physics.sdre import RANK_TOL, SdreFailure, rank_ratio

    fm = zoh_fast_slow(A_LTI, B_LTI, C_LTI, 0.005, 4)
    assert observability_index(fm.g, C_LTI) == 2
    n1 = observability_index(fm.g, C_LTI[:1])
    assert n1 == 9
    assert rank_ratio(zoh_fast_slow(A_LTI, B_LTI, C_LTI[:1], 0.005, n1 - 1).C0) <= RANK_TOL
    fos_gains(zoh_fast_slow(A_LTI, B_LTI, C_LTI[:1], 0.005, n1))       # accepted
    with pytest.raises(SdreFailure, match="C0 cannot rebuild the state") as bad:
        fos_gains(zoh_fast_slow(A_LTI, B_LTI, C_LTI[:1], 0.005, n1 - 1))
    with pytest.raises(SdreFailure, match="C0 cannot rebuild the state") as unobs:
        observability_index(fm.g, C_LTI[:1], n_max=n1 - 1)
    assert "RANK_TOL" in str(bad.value) and "RANK_TOL" in str(unobs.value)
    with pytest.raises(SdreFailure, match="C0 cannot rebuild the state"):
        fos_gains(zoh_fast_slow(A_LTI, B_LTI, C_LTI, 0.005, 1))
    # at a fixed period T (Delta = T/N): the index the analysis checks is the N the FOS
    # accepts, and N - 1 fails with the same test
    from launcher_cli.physics.sdre import fos_index

    # (T = 20 ms never passes with one output: 1.3e-8 at any N; T = 50 ms does at N = 4)
    with pytest.raises(SdreFailure, match="not observable over one period"):
        fos_index(A_LTI, B_LTI, C_LTI[:1], 0.02)
    nt = fos_index(A_LTI, B_LTI, C_LTI[:1], 0.05)
    assert nt == 4
    fos_gains(zoh_fast_slow(A_LTI, B_LTI, C_LTI[:1], 0.05 / nt, nt))
    with pytest.raises(SdreFailure, match="RANK_TOL"):
        fos_gains(zoh_fast_slow(A_LTI, B_LTI, C_LTI[:1], 0.05 / (nt - 1), nt - 1))


def test_benchmark_sdc_reproduces_f_on_random_states():
    p = MissileBenchmark()
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-2, 2), rng.uniform(1.0, 4.5),
                      rng.uniform(-0.5, 0.5)])
        a, b = p.sdc(x)
        fx = p.f(x)
        # exact in exact arithmetic: the rounding of f, of the SDC entries' own formulas and
        # of the product, 256 u of |A| |x| + |f| (measured at most 31 u)
        assert np.all(np.abs(a @ x - fx) <= 256 * EPS * (np.abs(a) @ np.abs(x) + np.abs(fx)))
        np.testing.assert_allclose(b, p.b(x), rtol=1e-15, atol=0)


def test_benchmark_trim_is_an_equilibrium_of_alpha_and_q():
    p = MissileBenchmark()
    xr, ur = p.trim(0.15, np.array([0.1, 0.0, 2.7, 0.0]))
    xd = p.f(xr) + p.b(xr) @ ur
    assert abs(xd[0]) < 1e-14 and abs(xd[1]) < 1e-14


@pytest.fixture(scope="module")
def seed_example():
    from launcher_cli.analyses.sdre_fos import compute_sdre
    return compute_sdre(load_config(CONFIGS / "sdre_benchmark.yaml"))


def test_seed_example_tracks_in_all_cases(seed_example):
    res = seed_example
    by = {c.name: c for c in res.cases}
    assert {"nominal", "aero_150", "aero_50"} <= set(by)
    for name in ("nominal", "aero_150", "aero_50"):
        m = by[name].metrics
        # regulation about the nominal trim: a plant at half the aerodynamics trims
        # elsewhere, so its steady-state error is larger but bounded
        assert m["steady_state_error_rad"] < 0.01, (name, m)
        if name != "aero_50":
            assert m["settling_time_s"] < 1.0, (name, m)
        assert m["peak_control"] < np.radians(20.0), "commands stay inside the 20 deg limit"
        assert np.abs(by[name].record.fine_state[:, 0]).max() < 0.35     # bounded alpha
        assert np.all(np.isfinite(by[name].record.fine_state))


def test_integration_converges_at_fourth_order():
    """Ideal actuator (no clipping): truth trajectories with 2, 4, 8 RK4 steps per Delta."""
    p = MissileBenchmark()
    c = np.zeros((3, 4))
    c[0, 1] = c[1, 2] = c[2, 3] = 1.0
    ctl = ControllerSettings(0.02, 4, Q, R, c, np.array([1.0]))
    ends = []
    for steps in (2, 4, 8, 32):
        rec = simulate_sdre_fos(p, p, np.array([0.1, 0.01, 2.5, -0.01]), 0.5, lambda t: 0.1,
                                ctl, TruthSettings(steps_per_sub=steps))
        ends.append(rec.fine_state[-1])
    e = [np.abs(x - ends[-1]).max() for x in ends[:-1]]
    assert e[0] / e[1] > 10 and e[1] / e[2] > 10, e


def test_expression_checker_rejects_forbidden_constructs():
    names = {"x", "y"}
    assert compile_expression("sin(x) * y**2 - 3 % 2", names)({"x": 0.5, "y": 2.0}) == \
        pytest.approx(np.sin(0.5) * 4 - 1)
    for bad, msg in (("__import__('os')", "calling '__import__'"), ("x.real", "Attribute"),
                     ("[x, y]", "List"), ("lambda: 1", "Lambda"), ("z + 1", "unknown name 'z'"),
                     ("sin(x, out=y)", "keyword"), ("'a'", "Constant"),
                     ("x if y else 1", "IfExp")):
        with pytest.raises(ExpressionError, match=msg):
            compile_expression(bad, names)


def test_actuated_plant_sdc_is_exact_and_adds_both_actuator_states():
    from launcher_cli.physics.plants import ActuatedPlant

    p = ActuatedPlant(MissileBenchmark(), np.array([150.0]), np.array([0.7]))
    rng = np.random.default_rng(8)
    for _ in range(20):
        x = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-1, 1), rng.uniform(1.5, 4),
                      rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-5, 5)])
        a, b = p.sdc(x)
        np.testing.assert_allclose(a @ x, p.f(x), rtol=1e-13, atol=1e-12)
        assert p.f(x)[4] == x[5]
    xr, ur = p.trim(0.1, np.array([0.1, 0.0, 2.5, 0.0, 0.0, 0.0]))
    assert xr[4] == pytest.approx(ur[0]) and xr[5] == 0.0
    assert p.state_names[-2:] == ["delta_actual", "delta_rate"]


def _lti_actuated(delay=0.0, t_end=2.0):
    """LTI plant, truth with a 60 rad/s second-order actuator (optionally delayed); the
    controller models it exactly."""
    from launcher_cli.physics.plants import ActuatedPlant

    plant = lti_plant()
    nom = ActuatedPlant(plant, np.array([60.0]), np.array([0.7]))
    q6 = np.diag([100.0, 100.0, 23.0, 100.0, 1.0, 1e-4])
    c6 = np.eye(6)[:3]                     # x0, x1, x2 measured (C0 well conditioned)
    ctl = ControllerSettings(0.02, 4, q6, R, c6, np.array([10.0]),
                             delay_periods=int(round(delay / 0.02)))
    tr = TruthSettings(steps_per_sub=10, actuator_wn=60.0, actuator_zeta=0.7,
                       actuator_delay=delay)
    return simulate_sdre_fos(plant, nom, np.array([0.1, 0.0, -0.05, 0.02]), t_end,
                             lambda t: 0.0, ctl, tr, alpha_index=None)


@pytest.mark.parametrize("delay", [0.0, 0.02])
def test_fos_estimate_exact_with_a_second_order_actuator(delay):
    """Both actuator states in the controller's model: the estimate is exact to 1e-8 of
    each state's range after the first interval, with and without a one-period delay
    (compensated by prediction)."""
    rec = _lti_actuated(delay)
    span = np.ptp(rec.state, axis=0)
    err = np.abs(rec.estimate[1:] - rec.state[1:]).max(axis=0)
    assert np.all(err < 1e-8 * span), err / span
    assert np.abs(rec.state[-1, :4]).max() < 0.5 * np.abs(rec.state[0, :4]).max()


def test_integral_gain_on_lti_plant_equals_lqr_of_the_augmented_system():
    """The gain of the augmented (integral) model against scipy's ZOH and DARE, within both
    solutions' residual bounds (``_same_dare_solution``; was a fixed 1e-9)."""
    from launcher_cli.physics.sdre_sim import augment_integral

    aa, bb, qq = augment_integral(A_LTI, B_LTI, Q, 0, 50.0)
    ctl = ControllerSettings(0.02, 4, Q, R, C_LTI, np.array([1.0]), integral_weight=50.0)
    k, p_ours, *_ = sdrefos_step(aa, bb, ctl, None, qq, R)
    gd, hd, *_ = cont2discrete((aa, bb, np.eye(5), np.zeros((5, 1))), 0.02, "zoh")
    p = sla.solve_discrete_are(gd, hd, qq, R)
    # both in the equation of scipy's ZOH: ours' residual there also holds the two ZOHs'
    # difference (rounding), so the residual bounds cover it
    _same_dare_solution(gd, hd, qq, R, p_ours, p, k,
                        np.linalg.solve(R + hd.T @ p @ hd, hd.T @ p @ gd))
    assert k.shape == (1, 5)


LAUNCHER_TABLE = ("analyses.sdre_fos.plant.flight_points={time_s: [40.0, 51.0, 60.0], "
                  "velocity_m_s: [420.0, 534.47, 640.0], dynamic_pressure_Pa: [45000.0, "
                  "52074.3, 48000.0], mach: [1.4, 1.811, 2.1], thrust_N: [2.3e6, 2255473.0, "
                  "2.2e6]}")


def test_launcher_linearisation_is_the_rigid_margins_model():
    from launcher_cli.model.flight_point import Conditions, flight_points
    from launcher_cli.physics.pitch_loop import rigid_plant
    from launcher_cli.physics.plants import LauncherRigid

    cfg = load_config(CONFIGS / "launcher.yaml").config
    fp = flight_points(cfg, [Conditions(51.0, 534.47, 52074.3, 1.811, 2255473.0)],
                       n_modes=0, slosh=False)[0]
    ref = rigid_plant(fp, drift=True)
    assert ref.states == ["theta", "drift_velocity", "q"]
    p = LauncherRigid.from_flight_point(fp)
    a, b = p.sdc(np.zeros(3))
    np.testing.assert_allclose(a, ref.A, rtol=1e-12, atol=1e-12 * np.abs(ref.A).max())
    np.testing.assert_allclose(b, ref.B, rtol=1e-12, atol=0)
    # and the drift f's Jacobian at the origin (central differences)
    h = 1e-6
    jac = np.column_stack([(p.f(h * e) - p.f(-h * e)) / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(jac, ref.A, rtol=1e-6, atol=1e-9)


def test_launcher_case_tracks_with_attitude_and_rate_measured():
    """The shipped launcher case at max qbar (table given, no ascent flown): theta and q
    measured, the vehicle's fin actuator (70 rad/s, 0.7, 20 ms delay, 60 deg/s) modelled
    and its delay predicted, integral action: all three aero cases track."""
    from launcher_cli.analyses.sdre_fos import compute_sdre

    res = compute_sdre(load_config(CONFIGS / "launcher.yaml", [LAUNCHER_TABLE]))
    assert res.state_names[:3] == ["theta", "drift_velocity", "q"]
    assert "alpha" not in res.output_names
    for c in res.cases:
        assert c.metrics["steady_state_error_rad"] < 2e-3, (c.name, c.metrics)
    nominal = res.cases[0].record
    span = np.ptp(nominal.state, axis=0)
    assert np.all(np.abs(nominal.estimate[1:] - nominal.state[1:]).max(axis=0) < 1e-3 * span)


def test_launcher_dispersion_cases_draw_from_the_vehicle():
    from launcher_cli.analyses.sdre_fos import compute_sdre

    res = compute_sdre(load_config(CONFIGS / "launcher.yaml", [
        LAUNCHER_TABLE, "analyses.sdre_fos.cases={nominal: {}}", "analyses.sdre_fos.dispersion.n=2",
        "analyses.sdre_fos.duration_s=3.0"]))
    disp = [c for c in res.cases if c.name.startswith("dispersion_")]
    assert len(disp) == 2
    assert {"mass", "normal_force_slope", "control_effectiveness"} <= set(disp[0].dispersion)
    assert "bending_frequency" not in disp[0].dispersion      # no bending in the rigid plant
    assert all(np.all(np.isfinite(c.record.fine_state)) for c in disp)


def _bench_estimate_error(sets: list[str]) -> tuple[float, float]:
    """Noise-free nominal run of the paper benchmark: the worst alpha estimation error after
    the first interval as a fraction of alpha's range, and its median [rad]."""
    from dataclasses import replace

    from launcher_cli.analyses.sdre_fos import build_problem

    pb = build_problem(load_config(CONFIGS / "sdre_benchmark.yaml", sets))
    tr = replace(pb.truth, noise_sigma=None, bias=None, quantum=None)
    rec = simulate_sdre_fos(pb.truth_base, pb.nominal, pb.x0, 4.0, pb.command, pb.ctl, tr,
                            pb.alpha_index)
    err = np.abs(rec.estimate[1:, 0] - rec.state[1:, 0])
    return float(err.max() / np.ptp(rec.state[:, 0])), float(np.median(err))


def test_benchmark_estimate_with_the_real_actuator_is_as_good_as_with_an_ideal_one():
    """The issue's goal: with the 150 rad/s, 0.7, 300 deg/s actuator in the truth and in the
    controller's model, the estimate's worst alpha error is that of an ideal actuator (the
    SDC model's own error on the nonlinear plant: 1.25 % of alpha's range). Measured:
    1.263 % against 1.252 %; the margin, 5 %, is the spread the closed-loop trajectory alone
    moves it by (the same run without the rate limit: 1.291 %). The extra error of the
    former estimate (2.87 %, fos_actuator_states: outputs) was FOS rebuilding the actuator's
    two states from the samples: they show in the outputs only through derivatives of q
    and gamma, so the least squares amplifies the SDC model error; given them from the
    commands (the actuator model is exact), the plant's four states are rebuilt as well
    as with an ideal actuator. The former estimate must fail this test."""
    ideal, ideal_med = _bench_estimate_error(
        ["analyses.sdre_fos.actuator.natural_frequency_rad_s=null"])
    real, real_med = _bench_estimate_error([])
    lifted, _ = _bench_estimate_error(["analyses.sdre_fos.fos_actuator_states=outputs"])
    assert real <= 1.05 * ideal, (real, ideal)
    assert real_med <= 1.15 * ideal_med, (real_med, ideal_med)
    assert lifted > 1.5 * ideal, (lifted, ideal)


def test_benchmark_estimate_without_the_actuator_model_is_what_the_readme_says():
    """README (sdre-fos-sim, measured figures): with the real actuator in the truth but
    controller_actuator_model: false, the estimate assumes the deflection equals the command
    over the interval; noise-free nominal run: worst alpha error 96.7 % of alpha's range
    (at the command step, t = 1.02 s), median 1.84e-4 rad. Margin: 3 % on the worst, 10 %
    on the median."""
    worst, med = _bench_estimate_error(["analyses.sdre_fos.controller_actuator_model=false"])
    assert worst == pytest.approx(0.967, rel=0.03)
    assert med == pytest.approx(1.84e-4, rel=0.10)


def test_benchmark_integral_action_settles_the_half_aero_plant_on_the_command():
    """Integral action on the paper benchmark (Eq. 40-41 weights, integral weight 1e4
    (rad s)^-2): Mach and gamma are scheduling states, out of the Riccati model (with gamma
    in it the augmented model is not stabilisable). The x0.5 plant keeps 7.6e-3 rad of
    steady-state error under the paper's regulation about trim; with integral action it
    settles on the command: measured 3.3e-5 rad (mean over the last 0.4 s of an 8 s run,
    5.5 s after the last step; the integral mode is slow, about 1.4 s^-1, so 1.5 s after
    the step, the paper's 4 s run, it has not settled yet: 2.6e-2 rad). Bound 1e-4 rad."""
    from launcher_cli.analyses.sdre_fos import compute_sdre

    base = ["analyses.sdre_fos.cases={aero_50: {aero_scale: 0.5}}",
            "analyses.sdre_fos.duration_s=8.0"]
    with_i = compute_sdre(load_config(CONFIGS / "sdre_benchmark.yaml",
                                      base + ["analyses.sdre_fos.integral=1.0e4"]))
    m = with_i.cases[0].metrics
    assert m["steady_state_error_rad"] < 1e-4, m
    assert m["peak_control"] < np.radians(20.0)
    gains = with_i.cases[0].record.gain[:, 0, :]
    assert np.all(gains[:, 2:4] == 0.0)            # no gain on Mach and gamma
    without = compute_sdre(load_config(CONFIGS / "sdre_benchmark.yaml", base))
    assert without.cases[0].metrics["steady_state_error_rad"] > 1e-3
