"""Beam finite elements against analytic and independent (transfer-matrix) solutions.

Tolerances against a reference (u = machine epsilon):

- test_uniform_free_free_first_three_modes_to_1e6, test_rigid_modes_are_excluded: Blevins'
  closed form; 1e-6, the Hermite elements' h^4 discretization error at these meshes
  (measured 2.9e-8, 2.0e-7, 7.9e-7 at 60 elements: a property of the mesh, 10^5 above
  rounding).  Rigid modes: sqrt of rounding-size eigenvalues (measured 1.1e-3 rad/s),
  100 x below the 1e-3 omega_1 limit.
- test_hermite_convergence_rate_is_h4: the rate of errors 2e-8..1.5e-4, all far above
  rounding (1e-12), so a property of the discretization (measured rates 3.87..3.98).
- test_fine_mesh_keeps_full_accuracy: the closed form (brentq, 1e-15 relative); 1e-9, our
  claim for the curvature Ritz step at 2,000 elements (measured 7.5e-12).
- test_non_uniform_beam_against_transfer_matrix, test_timoshenko_with_rotary_inertia_against_
  transfer_matrix: the transfer-matrix roots (scipy expm, brentq to 1e-13); 1e-5, our mesh's
  discretization error (measured 5e-10 and 3.3e-6), the reference's own error ~1e-12.
- test_orthogonality_and_generalized_mass: v' M v and v' K v evaluated exactly here
  (Dekker's TwoProduct and math.fsum: a BLAS dot of v' K v loses up to n u |v|'|K||v| /
  v'Kv = 3e-5 to cancellation, measured 7e-10..2.4e-9 depending on the kernel); our
  generalized mass to 1e-12 (its own rounding bound n u |v|'|M||v| / v'Mv is 9e-14) and
  omega^2 to 1e-8 (the Ritz step's 1e-9 on omega, x 2, x 5; measured 3.4e-10);
  M-orthogonality 1e-9 of the diagonal (measured 4e-16).
- test_mode_slopes_match_finite_differences_of_shapes: central differences, h = 1e-5:
  truncation h^2 |d3Z/dx3| and rounding u / h, both below 1e-10; 1e-7.
- test_rigid_link_point_mass_equals_stiff_massless_extension: 2e-4, the 1000x stiffer
  extension's own flexibility (measured 3.3e-5).
- test_small_model_with_massless_segment_and_positive_shift: the same solver about its
  default shift; 1e-9, the Ritz step's accuracy on omega (both runs end with it).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq

from launcher_cli.physics.beam import (
    UNIFORM_BETA_L,
    PointMasses,
    Segments,
    assemble,
    beam_modes,
    hermite_field,
    make_mesh,
)


def uniform(length=10.0, m=100.0, ei=2e7, ga=None, ri=None):
    a = np.array
    return Segments(a([0.0]), a([length]), a([m]), a([m]), a([ei]), a([ei]),
                    None if ga is None else a([ga]), None if ga is None else a([ga]),
                    None if ri is None else a([ri]), None if ri is None else a([ri]))


def analytic_uniform(n, length=10.0, m=100.0, ei=2e7):
    """Blevins (1979) table 8-1: omega_n = (beta_n L)^2 sqrt(EI / (m L^4))."""
    return np.array(UNIFORM_BETA_L[:n]) ** 2 * np.sqrt(ei / (m * length**4))


def test_uniform_free_free_first_three_modes_to_1e6():
    seg = uniform()
    sol = beam_modes(seg, PointMasses(), 3, element_length=10.0 / 60)
    err = sol.modes.omega / analytic_uniform(3) - 1
    assert np.all(np.abs(err) < 1e-6), err


def test_hermite_convergence_rate_is_h4():
    seg = uniform()
    errs = []
    for ne in (16, 32, 64):
        sol = beam_modes(seg, PointMasses(), 3, element_length=10.0 / ne)
        errs.append(sol.modes.omega / analytic_uniform(3) - 1)
    errs = np.array(errs)
    assert np.all(errs > 0), "consistent-mass Hermite elements bound frequencies from above"
    rate = np.log2(errs[:-1] / errs[1:])
    np.testing.assert_allclose(rate, 4.0, atol=0.15)


def test_fine_mesh_keeps_full_accuracy():
    """2,000 elements: K is badly conditioned; the Ritz step on curvatures keeps 1e-9."""
    sol = beam_modes(uniform(), PointMasses(), 6, element_length=10.0 / 2000)
    f = lambda b: np.cos(b) * np.cosh(b) - 1.0  # noqa: E731
    roots = [brentq(f, (n + 0.5) * np.pi - 0.3, (n + 0.5) * np.pi + 0.3) for n in range(1, 7)]
    ana = np.array(roots) ** 2 * np.sqrt(2e7 / (100.0 * 10.0**4))
    np.testing.assert_allclose(sol.modes.omega, ana, rtol=1e-9)


# --- independent reference: exact transfer matrices over uniform segments -------------------

def tmm_frequencies(lengths, m, ei, points, n, ga=None, ri=None, w_max=None):
    """Roots of the free-free condition with state (w, psi, M, Q).

    w' = psi + Q/kGA, psi' = M/EI, M' = -Q - rhoI w^2 psi, Q' = -m w^2 w; a point mass
    (x, m_p, I_p) makes jumps [Q] = -m_p w^2 w, [M] = -I_p w^2 psi.  Each uniform segment is
    exact (matrix exponential); free ends need M = Q = 0 at both ends.
    """
    edges = np.concatenate([[0.0], np.cumsum(lengths)])

    def jumps(t, x, om):
        for px, pm, pi in points:
            if abs(px - x) < 1e-12:
                j = np.broadcast_to(np.eye(4), (*np.shape(om), 4, 4)).copy()
                j[..., 3, 0] = -pm * om**2
                j[..., 2, 1] = -pi * om**2
                t = j @ t
        return t

    def det(om):
        """The free-free determinant at every frequency of ``om`` (the segments' matrix
        exponentials of all frequencies taken by one batched call)."""
        om = np.asarray(om, dtype=float)
        t = np.broadcast_to(np.eye(4), (*om.shape, 4, 4))
        x = 0.0
        cuts = sorted(set(edges) | {p[0] for p in points})
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            t = jumps(t, a, om)
            k = int(np.searchsorted(edges, 0.5 * (a + b)) - 1)
            c = 0.0 if ga is None else 1.0 / ga[k]
            r = 0.0 if ri is None else ri[k]
            A = np.zeros((*om.shape, 4, 4))
            A[..., 0, 1], A[..., 0, 3], A[..., 1, 2] = 1.0, c, 1.0 / ei[k]
            A[..., 2, 1], A[..., 2, 3], A[..., 3, 0] = -r * om**2, -1.0, -m[k] * om**2
            t = sla.expm(A * (b - a)) @ t
            x = b
        return np.linalg.det(jumps(t, x, om)[..., 2:4, 0:2])

    grid = np.linspace(0.5, w_max, 4000)
    vals = det(grid)
    roots = []
    for i in range(len(grid) - 1):
        if np.sign(vals[i]) != np.sign(vals[i + 1]):
            roots.append(brentq(lambda w: float(det(w)), grid[i], grid[i + 1], xtol=1e-13,
                                rtol=1e-15))
        if len(roots) == n:
            break
    return np.array(roots)


STEPPED = dict(lengths=[3.0, 4.0, 3.0], m=[100.0, 60.0, 150.0], ei=[2e7, 5e6, 3e7],
               points=[(2.0, 50.0, 3.0), (7.5, 80.0, 0.0), (10.0, 40.0, 1.0)])


def stepped_segments(ga=None, ri=None):
    edges = np.concatenate([[0.0], np.cumsum(STEPPED["lengths"])])
    m = np.array(STEPPED["m"])
    e = np.array(STEPPED["ei"])
    g = None if ga is None else np.array(ga)
    r = None if ri is None else np.array(ri)
    return Segments(edges[:-1], edges[1:], m, m, e, e, g, g, r, r)


def stepped_points():
    p = np.array(STEPPED["points"])
    return PointMasses(p[:, 0], p[:, 1], p[:, 2])


def test_non_uniform_beam_against_transfer_matrix():
    ref = tmm_frequencies(**STEPPED, n=4, w_max=1500.0)
    sol = beam_modes(stepped_segments(), stepped_points(), 4, element_length=0.02)
    assert len(ref) == 4
    np.testing.assert_allclose(sol.modes.omega, ref, rtol=1e-5)


def test_timoshenko_with_rotary_inertia_against_transfer_matrix():
    """The interdependent-interpolation element converges as h^2 here (measured), so a
    finer mesh is needed than for Euler-Bernoulli; the rate itself is checked too."""
    ga, ri = [3e6, 1e6, 4e6], [2.0, 1.0, 3.0]
    ref = tmm_frequencies(**STEPPED, n=3, ga=ga, ri=ri, w_max=600.0)
    errs = []
    for el in (0.02, 0.01):
        sol = beam_modes(stepped_segments(ga, ri), stepped_points(), 3, element_length=el,
                         timoshenko=True)
        errs.append(sol.modes.omega / ref - 1)
    np.testing.assert_allclose(sol.modes.omega, ref, rtol=1e-5)
    assert np.all(np.log2(errs[0] / errs[1]) > 1.9)
    eb = beam_modes(stepped_segments(), stepped_points(), 3, element_length=0.02)
    assert np.all(sol.modes.omega < eb.modes.omega), "shear flexibility lowers frequencies"


def _two_product(a, b):
    """a * b = p + e exactly (Dekker's split)."""
    p = a * b
    ca, cb = 134217729.0 * a, 134217729.0 * b
    ah, bh = ca - (ca - a), cb - (cb - b)
    al, bl = a - ah, b - bh
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def _quad_form(v, a):
    """v' A v correctly rounded (A sparse): every product exact, summed by math.fsum."""
    c = a.tocoo()
    p1, e1 = _two_product(c.data, v[c.col])
    terms = [x for part in (p1, e1) for x in _two_product(v[c.row], part)]
    return math.fsum(np.concatenate(terms))


def test_orthogonality_and_generalized_mass():
    seg, pts = stepped_segments(), stepped_points()
    mesh = make_mesh(seg, 0.05, pts.x)
    k, m = assemble(seg, mesh, pts)
    sol = beam_modes(seg, pts, 5, 0.05)
    v = sol.modes.vectors
    gm = v.T @ (m @ v)
    exact_m = np.array([_quad_form(v[:, j], m) for j in range(v.shape[1])])
    exact_k = np.array([_quad_form(v[:, j], k) for j in range(v.shape[1])])
    np.testing.assert_allclose(exact_m, sol.modes.generalized_mass, rtol=1e-12)
    off = gm - np.diag(np.diag(gm))
    assert np.max(np.abs(off)) < 1e-9 * np.max(np.diag(gm))
    np.testing.assert_allclose(exact_k, sol.modes.generalized_mass * sol.modes.omega**2,
                               rtol=1e-8)
    # normalised to max |Z| = 1 with a positive nose displacement
    np.testing.assert_allclose(np.max(np.abs(v[0::2]), axis=0), 1.0, rtol=1e-14)
    assert np.all(v[0, :] > 0)


def test_mode_slopes_match_finite_differences_of_shapes():
    seg, pts = stepped_segments(), stepped_points()
    sol = beam_modes(seg, pts, 3, 0.05)
    x = np.linspace(0.3, 9.7, 37)
    h = 1e-5
    d_plus, _ = hermite_field(sol.mesh.nodes, sol.modes.vectors, x + h)
    d_minus, _ = hermite_field(sol.mesh.nodes, sol.modes.vectors, x - h)
    _, slope = hermite_field(sol.mesh.nodes, sol.modes.vectors, x)
    np.testing.assert_allclose(slope, (d_plus - d_minus) / (2 * h), atol=1e-7)


def test_rigid_link_point_mass_equals_stiff_massless_extension():
    """A mass 1.5 m beyond the nose: rigid link versus a 1000x stiffer, massless segment."""
    base = uniform()
    pts = PointMasses(np.array([-1.5]), np.array([120.0]), np.array([4.0]))
    linked = beam_modes(base, pts, 3, 0.05)
    a = np.array
    ext = Segments(a([-1.5, 0.0]), a([0.0, 10.0]), a([0.0, 100.0]), a([0.0, 100.0]),
                   a([2e10, 2e7]), a([2e10, 2e7]))
    stiff = beam_modes(ext, pts, 3, 0.05)
    np.testing.assert_allclose(linked.modes.omega, stiff.modes.omega, rtol=2e-4)


def test_outside_stations_are_nan():
    sol = beam_modes(uniform(), PointMasses(), 2, 0.5)
    d, s = hermite_field(sol.mesh.nodes, sol.modes.vectors, np.array([-1.0, 5.0, 11.0]))
    assert np.isnan(d[0]).all() and np.isnan(d[2]).all() and np.isfinite(d[1]).all()


def test_rigid_modes_are_excluded():
    """The two zero-frequency modes are found (round-off size) and not reported."""
    sol = beam_modes(uniform(), PointMasses(), 2, 0.1)
    np.testing.assert_allclose(sol.modes.omega, analytic_uniform(2), rtol=1e-6)
    assert len(sol.modes.rigid_omega) == 2
    assert np.all(sol.modes.rigid_omega < 1e-3 * sol.modes.omega[0])


def test_small_model_with_massless_segment_and_positive_shift():
    """A small model (dense start) with a massless segment (M singular) and a shift above the
    first eigenvalue (K - shift M indefinite): the modes of the default (negative) shift.
    Reference: the same solver about its default shift; 1e-9, both converge to the Ritz
    step's accuracy (1e-9 on omega, test_fine_mesh_keeps_full_accuracy)."""
    from launcher_cli.physics.beam import assemble, free_free_modes, make_mesh

    a = np.array
    seg = Segments(a([0.0, 4.0]), a([4.0, 10.0]), a([100.0, 0.0]), a([100.0, 0.0]),
                   a([2e7, 2e7]), a([2e7, 2e7]))
    mesh = make_mesh(seg, 2.0, a([]))
    k, m = assemble(seg, mesh)
    assert np.linalg.matrix_rank(m.toarray()) < m.shape[0]          # M is singular
    ref = free_free_modes(k, m, mesh.nodes, 2)
    shifted = free_free_modes(k, m, mesh.nodes, 2, shift=2.0 * ref.omega[0] ** 2)
    np.testing.assert_allclose(shifted.omega, ref.omega, rtol=1e-9)
