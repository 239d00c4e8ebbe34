"""Slosh-vehicle model: published pendulum values, Jacobian, analytic frequency,
conservation laws of the nonlinear equations, growth rate of a small disturbance.

Tolerances against a reference (u = machine epsilon):

- test_sp106_published_values_at_h_over_r_one: three published digits, 5e-4.
- test_sp106_deep_tank_limits: the limit formulas, 1e-12 (h/R = 20: tanh(18.4) = 1 to 2e-16).
- test_complex_step_jacobian_matches_finite_differences: central differences (h = 1e-6:
  truncation ~h^2, rounding ~u / h = 2e-10); rtol 1e-6, atol 1e-7.
- test_one_tank_frequency_is_a_over_l_corrected_for_coupling: numpy's eigenvalues of our
  Jacobian against the hand-derived formula; 2 kappa 8 n u ||J|| / omega + 16 u (kappa from
  the left and right eigenvectors, computed here: the eigensolver's backward error times
  the eigenvalue's condition; was a fixed 1e-10).  The m -> 0 limit: 1e-9 (m / m0 = 4e-13).
- test_free_motion_conserves_energy_and_angular_momentum: solve_ivp DOP853 at rtol 1e-12;
  the invariants within 2 x steps x rtol (the local errors the solver controls, summed
  over its steps, through quadratic invariants: 1.2e-9 for 610 steps; measured 1.4e-12).
- test_small_disturbance_grows_at_the_jacobian_rate: 1 % (the other modes' transient).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from launcher_cli.physics.slosh import (
    SloshParams,
    coupled_slosh_frequency,
    jacobian,
    pendulum_sp106,
    rhs,
    stephens_damping,
)

EPS = np.finfo(float).eps


def test_sp106_published_values_at_h_over_r_one():
    """Abramson (1966) NASA SP-106 / Dodge (2000): h/R = 1 gives m1/mL = 0.432,
    l1 = 0.571 R (three published digits: tolerance 5e-4)."""
    p = pendulum_sp106(radius=1.0, depth=1.0)
    assert p.mass_ratio == pytest.approx(0.432, abs=5e-4)
    assert p.length == pytest.approx(0.571, abs=5e-4)


def test_sp106_deep_tank_limits():
    """For h/R -> inf: m1/mL -> 2/(xi (xi^2-1) h/R), l1 -> R/xi, and the pendulum mass
    sits 2R/xi below the free surface (hinge - l1 = h/2 - (2R/xi) tanh(xi h / 2R))."""
    xi = 1.8412
    p = pendulum_sp106(radius=1.0, depth=20.0)
    assert p.length == pytest.approx(1.0 / xi, rel=1e-12)
    assert p.mass_ratio == pytest.approx(2.0 / (xi * (xi**2 - 1) * 20.0), rel=1e-12)
    mass_below_cg = p.length - p.hinge_above_cg
    assert mass_below_cg == pytest.approx(-(10.0 - 2.0 / xi * np.tanh(xi * 10.0)), rel=1e-12)


def test_stephens_damping_magnitude():
    """Smooth-wall damping of a deep, water-like tank is of order 1e-3 (TN D-1367)."""
    z = stephens_damping(radius=0.5, depth=1.0, nu=1e-6, accel=9.81)
    assert 5e-4 < z < 5e-3


def params(n_tanks=2, thrust=2500.0, k=(1500.0, 450.0), tau=0.1, cm=None):
    m = np.array([90.0, 50.0])[:n_tanks]
    l = np.array([0.4, 0.3])[:n_tanks]
    b = np.array([-1.2, 0.6])[:n_tanks]
    cm = np.array([0.002, 0.001])[:n_tanks] if cm is None else cm
    return SloshParams(2300.0, 6500.0, thrust, m, l, b, cm, -1.9, k[0], k[1], tau)


def test_complex_step_jacobian_matches_finite_differences():
    p = params()
    rng = np.random.default_rng(1)
    x = rng.normal(scale=0.3, size=7)
    jac = jacobian(x, p)
    fd = np.empty_like(jac)
    h = 1e-6
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        fd[:, j] = (rhs(x + e, p) - rhs(x - e, p)) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-7)


def test_one_tank_frequency_is_a_over_l_corrected_for_coupling():
    """No control, no damping: the Jacobian's slosh pair equals the hand-derived
    omega^2 = (a/l)(1 + m/m0 + m b (b - l)/I0); as m -> 0 it tends to sqrt(a/l)."""
    for b in (-1.2, 0.3, 0.9):
        p = SloshParams(2300.0, 6500.0, 2500.0, np.array([90.0]), np.array([0.4]),
                        np.array([b]), np.array([0.0]), -1.9, 0.0, 0.0, 0.0)
        jac = jacobian(np.zeros(4), p)
        ev = np.linalg.eigvals(jac)
        w = np.max(np.abs(ev.imag))
        a = 2500.0 / 2390.0
        ref = coupled_slosh_frequency(a, 90.0, 0.4, b, 2300.0, 6500.0)
        lam, vl, vr = sla.eig(jac, left=True, right=True)
        k = int(np.argmax(np.abs(lam.imag)))
        kappa = (np.linalg.norm(vl[:, k]) * np.linalg.norm(vr[:, k])
                 / abs(vl[:, k].conj() @ vr[:, k]))
        tol = 2 * kappa * 8 * 4 * EPS * np.linalg.norm(jac) / ref + 16 * EPS
        assert w == pytest.approx(ref, rel=tol)
    p = SloshParams(2300.0, 6500.0, 2500.0, np.array([1e-9]), np.array([0.4]),
                    np.array([0.5]), np.array([0.0]), -1.9, 0.0, 0.0, 0.0)
    ev = np.linalg.eigvals(jacobian(np.zeros(4), p))
    assert np.max(np.abs(ev.imag)) == pytest.approx(np.sqrt(2500.0 / 2300.0 / 0.4), rel=1e-9)


def _invariants(x, p):
    """Kinetic energy and angular momentum about the system CM, in the zero-momentum frame,
    rebuilt from positions and velocities of every body (independent of the equations)."""
    n = p.n
    th, q = x[0], x[1]
    phi, phid = x[2:2 + n], x[2 + n:2 + 2 * n]
    e1 = np.array([np.cos(th), np.sin(th)])
    e2 = np.array([-np.sin(th), np.cos(th)])
    psi = th + phi
    pv = np.stack([np.cos(psi), np.sin(psi)], axis=1)
    pp = np.stack([-np.sin(psi), np.cos(psi)], axis=1)
    rel = p.b[:, None] * e1 - p.l[:, None] * pv           # r_i - R
    vrel = p.b[:, None] * q * e2 - p.l[:, None] * (q + phid)[:, None] * pp
    mt = p.m0 + p.m.sum()
    rdot = -(p.m[:, None] * vrel).sum(0) / mt
    v = rdot + vrel
    c = (p.m[:, None] * rel).sum(0) / mt
    cross = lambda a, b: a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]  # noqa: E731
    h = p.i0 * q + p.m0 * cross(-c, rdot) + np.sum(p.m * cross(rel - c, v))
    e = 0.5 * p.m0 * rdot @ rdot + 0.5 * p.i0 * q**2 + 0.5 * np.sum(p.m * (v * v).sum(1))
    return e, h


def test_free_motion_conserves_energy_and_angular_momentum():
    """No thrust, control, damping or disturbance: large-angle nonlinear motion keeps
    energy and angular momentum to 1e-9 relative over many periods."""
    p = SloshParams(2300.0, 6500.0, 0.0, np.array([90.0, 50.0]), np.array([0.4, 0.3]),
                    np.array([-1.2, 0.6]), np.zeros(2), -1.9, 0.0, 0.0, 0.0)
    x0 = np.array([0.0, 0.05, 0.8, -0.5, 0.6, 1.1])
    sol = solve_ivp(lambda t, x: rhs(x, p), (0, 200.0), x0, method="DOP853", rtol=1e-12,
                    atol=1e-14, dense_output=True)
    e0, h0 = _invariants(x0, p)
    tol = 2 * len(sol.t) * 1e-12          # the solver's stated rtol, summed over its steps
    for t in np.linspace(0, 200.0, 21):
        e, h = _invariants(sol.sol(t), p)
        assert e == pytest.approx(e0, rel=tol)
        assert h == pytest.approx(h0, rel=tol)


def test_small_disturbance_grows_at_the_jacobian_rate():
    """Unstable configuration: a 1e-7 disturbance along the critical eigenvector grows at
    max Re(lambda) (projection on the left eigenvector), within 1 %."""
    p = SloshParams(2344.0, 6280.0, 2450.0, np.array([90.0]), np.array([0.19]),
                    np.array([0.5]), np.array([1.6e-4]), -2.0, 30000.0, 15000.0, 0.3)
    jac = jacobian(np.zeros(5), p)
    vals, wl, vr = sla.eig(jac, left=True, right=True)
    k = int(np.argmax(vals.real))
    assert vals[k].real > 0.005, "the test case must be unstable"
    x0 = 1e-7 * np.real(vr[:, k] / np.max(np.abs(vr[:, k])))
    t_end = 3.0 / vals[k].real
    sol = solve_ivp(lambda t, x: rhs(x, p), (0, t_end), x0, method="DOP853", rtol=1e-11,
                    atol=1e-18)
    z0 = np.conj(wl[:, k]) @ x0
    z1 = np.conj(wl[:, k]) @ sol.y[:, -1]
    rate = np.log(abs(z1) / abs(z0)) / t_end
    assert rate == pytest.approx(vals[k].real, rel=0.01)
