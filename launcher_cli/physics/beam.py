"""Free-free lateral bending of a beam by finite elements.

Model
-----
Properties vary linearly inside each *segment* ``[x0, x1]`` (mass per length ``m`` [kg/m],
bending stiffness ``EI`` [N m^2], optionally shear stiffness ``kGA`` [N] and cross-section
rotary inertia per length ``rho_I`` [kg m]).  Point masses [kg] with rotary inertia
[kg m^2] sit at stations; one that lies beyond the beam's ends is attached to the nearest end
by a rigid link (displacement ``w + d theta``).

Elements
--------
- Euler-Bernoulli: cubic Hermite elements with dofs ``(w, theta = dw/dx)`` per node, consistent
  mass; element integrals by 4-point Gauss quadrature, exact for linearly varying ``m`` and
  ``EI`` (Przemieniecki, *Theory of Matrix Structural Analysis*, 1968, ch. 5).
- Timoshenko: the interdependent-interpolation element of Friedman and Kosmatka (Computers &
  Structures 47, 1993) with ``Phi = 12 EI / (kGA h^2)`` taken at the element midpoint; it is
  exact for uniform static beams and reduces to the Hermite element when ``Phi -> 0``.

Eigen-solution
--------------
``K phi = lambda M phi`` with ``lambda = omega^2`` by block subspace iteration in
shift-invert mode about a negative shift: ``K - sigma M`` is then positive definite although
``K`` is singular (two rigid modes), and its banded Cholesky factorisation and solves cost
O(n) (compiled, :mod:`launcher_cli.physics.beam_band`; node-ordered dofs give a
half-bandwidth of 3).  The rigid modes (translation ``w = 1``, rotation ``w = x - x_ref``)
are known exactly: the iteration runs in their mass-orthogonal complement.  It starts from
the uniform free-free beam's modes (the right end conditions for any free beam), makes a
Rayleigh-Ritz step each iteration (the projected ``K - sigma M`` from ``Y' M X``, without a
product by the badly conditioned K), and ends with one more inverse iteration and a
Rayleigh-Ritz step on the reduced stiffness from element strains
(:func:`strain_energy_matrix`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

__all__ = ["Segments", "PointMasses", "Mesh", "ModeSet", "BeamSolution", "make_mesh",
           "mesh_on_nodes", "assemble", "free_free_modes", "strain_energy_matrix",
           "beam_modes", "hermite_field", "rigid_body_vectors", "UNIFORM_BETA_L"]

F = NDArray[np.float64]

#: Roots of cos(bL) cosh(bL) = 1, free-free uniform beam (Blevins, *Formulas for Natural
#: Frequency and Mode Shape*, 1979, table 8-1).
UNIFORM_BETA_L = (4.73004074, 7.85320462, 10.9956078, 14.1371655, 17.2787597)

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)
_GAUSS_X = 0.5 * (_GAUSS_X + 1.0)
_GAUSS_W = 0.5 * _GAUSS_W


@dataclass(frozen=True)
class Segments:
    """Piecewise-linear beam properties; arrays of shape (n_seg,), stations increasing."""

    x0: F
    x1: F
    m0: F
    m1: F
    ei0: F
    ei1: F
    ga0: F | None = None
    ga1: F | None = None
    ri0: F | None = None
    ri1: F | None = None

    @property
    def start(self) -> float:
        return float(self.x0[0])

    @property
    def end(self) -> float:
        return float(self.x1[-1])

    def mass(self) -> float:
        return float(np.sum(0.5 * (self.m0 + self.m1) * (self.x1 - self.x0)))


@dataclass(frozen=True)
class PointMasses:
    x: F = field(default_factory=lambda: np.zeros(0))
    m: F = field(default_factory=lambda: np.zeros(0))
    inertia: F = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class Mesh:
    nodes: F                 # node stations [m], increasing
    seg_of_elem: NDArray[np.int64]


@dataclass(frozen=True)
class ModeSet:
    """Elastic modes of a free-free beam (rigid modes excluded)."""

    omega: F                 # [rad/s], (n,)
    vectors: F               # (n_dof, n), dofs (w, theta) per node, max |w| = 1
    generalized_mass: F      # [kg], (n,)
    rigid_omega: F           # [rad/s] of the two rigid modes (round-off size)
    iterations: int = 0      # subspace iterations of the solver


def make_mesh(seg: Segments, element_length: float, extra_points: F | None = None) -> Mesh:
    """Nodes at every segment boundary and extra point inside the beam, elements <= length."""
    breaks = np.concatenate([seg.x0, seg.x1[-1:]])
    if extra_points is not None and len(extra_points):
        inside = extra_points[(extra_points > seg.start) & (extra_points < seg.end)]
        breaks = np.concatenate([breaks, inside])
    breaks = np.unique(np.round(breaks, 12))
    nodes = [breaks[:1]]
    for a, b in zip(breaks[:-1], breaks[1:], strict=True):
        n = max(1, int(np.ceil((b - a) / element_length - 1e-9)))
        nodes.append(np.linspace(a, b, n + 1)[1:])
    return mesh_on_nodes(seg, np.concatenate(nodes))


def mesh_on_nodes(seg: Segments, nodes: F) -> Mesh:
    """A mesh on given nodes (which must include every segment boundary)."""
    x = np.asarray(nodes, dtype=float)
    mid = 0.5 * (x[:-1] + x[1:])
    seg_idx = np.searchsorted(seg.x1, mid)
    return Mesh(x, np.clip(seg_idx, 0, len(seg.x0) - 1).astype(np.int64))


def _interp(seg: Segments, a0: F | None, a1: F | None, idx: NDArray[np.int64], x: F) -> F:
    if a0 is None or a1 is None:
        return np.zeros_like(x)
    s = (x - seg.x0[idx, None]) / (seg.x1[idx, None] - seg.x0[idx, None])
    return a0[idx, None] * (1 - s) + a1[idx, None] * s


def _shape(xi: F, h: F, phi: F) -> tuple[F, F, F, F]:
    """IIE shape functions at local coordinate xi (n_g,) for elements h, phi (n_e,).

    Returns N_w, dN_w/dx, N_theta, dN_theta/dx with shape (n_e, n_g, 4).
    """
    x = xi[None, :]
    hh = h[:, None]
    p = phi[:, None]
    c = 1.0 / (1.0 + p)
    one = np.ones_like(x)
    nw = np.stack([c * (2 * x**3 - 3 * x**2 - p * x + 1 + p),
                   c * hh * (x**3 - (2 + p / 2) * x**2 + (1 + p / 2) * x),
                   c * (-2 * x**3 + 3 * x**2 + p * x),
                   c * hh * (x**3 - (1 - p / 2) * x**2 - (p / 2) * x)], axis=-1)
    dnw = np.stack([c * (6 * x**2 - 6 * x - p * one) / hh,
                    c * (3 * x**2 - (4 + p) * x + (1 + p / 2) * one),
                    c * (-6 * x**2 + 6 * x + p * one) / hh,
                    c * (3 * x**2 - (2 - p) * x - (p / 2) * one)], axis=-1)
    nt = np.stack([c * 6 * (x**2 - x) / hh,
                   c * (3 * x**2 - (4 + p) * x + 1 + p),
                   c * 6 * (-x**2 + x) / hh,
                   c * (3 * x**2 - (2 - p) * x)], axis=-1)
    dnt = np.stack([c * 6 * (2 * x - one) / hh**2,
                    c * (6 * x - (4 + p) * one) / hh,
                    c * 6 * (-2 * x + one) / hh**2,
                    c * (6 * x - (2 - p) * one) / hh], axis=-1)
    return nw, dnw, nt, dnt


def _element_matrices(seg: Segments, mesh: Mesh, timoshenko: bool) -> tuple[F, F]:
    x = mesh.nodes
    h = np.diff(x)
    idx = mesh.seg_of_elem
    xg = x[:-1, None] + h[:, None] * _GAUSS_X[None, :]
    w = (h[:, None] * _GAUSS_W[None, :])                       # (n_e, n_g)
    m = _interp(seg, seg.m0, seg.m1, idx, xg)
    ei = _interp(seg, seg.ei0, seg.ei1, idx, xg)
    ri = _interp(seg, seg.ri0, seg.ri1, idx, xg)
    if timoshenko:
        if seg.ga0 is None or seg.ga1 is None:
            raise ValueError("Timoshenko theory needs the shear stiffness kGA")
        ga = _interp(seg, seg.ga0, seg.ga1, idx, xg)
        xm = (x[:-1] + 0.5 * h)[:, None]
        phi = 12.0 * _interp(seg, seg.ei0, seg.ei1, idx, xm)[:, 0] / (
            _interp(seg, seg.ga0, seg.ga1, idx, xm)[:, 0] * h**2)
    else:
        phi = np.zeros_like(h)
    nw, dnw, nt, dnt = _shape(_GAUSS_X, h, phi)
    ke = np.einsum("eg,egi,egj->eij", w * ei, dnt, dnt)
    if timoshenko:
        gam = dnw - nt
        ke += np.einsum("eg,egi,egj->eij", w * ga, gam, gam)
    me = np.einsum("eg,egi,egj->eij", w * m, nw, nw)
    me += np.einsum("eg,egi,egj->eij", w * ri, nt, nt)
    return ke, me


def rigid_body_vectors(nodes: F, x_ref: float = 0.0) -> F:
    """(n_dof, 2): translation (w = 1, theta = 0) and rotation (w = x - x_ref, theta = 1)."""
    n = len(nodes)
    r = np.zeros((2 * n, 2))
    r[0::2, 0] = 1.0
    r[0::2, 1] = nodes - x_ref
    r[1::2, 1] = 1.0
    return r


def assemble(seg: Segments, mesh: Mesh, points: PointMasses | None = None,
             timoshenko: bool = False) -> tuple[sp.csc_matrix, sp.csc_matrix]:
    """Global stiffness [N/m, N, N m] and mass [kg, kg m, kg m^2] matrices, sparse (CSC)."""
    ke, me = _element_matrices(seg, mesh, timoshenko)
    ne = len(mesh.nodes) - 1
    ndof = 2 * (ne + 1)
    dofs = 2 * np.arange(ne)[:, None] + np.arange(4)[None, :]
    rows = np.repeat(dofs, 4, axis=1).ravel()
    cols = np.tile(dofs, (1, 4)).ravel()
    k = sp.coo_matrix((ke.ravel(), (rows, cols)), shape=(ndof, ndof))
    mm = sp.coo_matrix((me.ravel(), (rows, cols)), shape=(ndof, ndof))
    if points is not None and len(points.x):
        pr, pc, pv = [], [], []
        for xp, mp, ip in zip(points.x, points.m, points.inertia, strict=True):
            d = 0.0
            if xp <= mesh.nodes[0]:
                node, d = 0, xp - mesh.nodes[0]
            elif xp >= mesh.nodes[-1]:
                node, d = ne, xp - mesh.nodes[-1]
            else:
                node = int(np.argmin(np.abs(mesh.nodes - xp)))
                if abs(mesh.nodes[node] - xp) > 1e-9:
                    raise ValueError(f"point mass at x = {xp} m is not on a node")
            blk = np.array([[mp, mp * d], [mp * d, mp * d * d + ip]])
            for i in range(2):
                for j in range(2):
                    pr.append(2 * node + i)
                    pc.append(2 * node + j)
                    pv.append(blk[i, j])
        mm = mm + sp.coo_matrix((pv, (pr, pc)), shape=(ndof, ndof))
    return k.tocsc(), mm.tocsc()


def strain_energy_matrix(seg: Segments, mesh: Mesh, vectors: F, timoshenko: bool = False) -> F:
    """``V' K V`` computed from element strains at Gauss points, not from ``K``.

    Forming ``K v`` for a smooth ``v`` cancels terms of size ``EI/h^3`` down to ``EI/L^3``,
    losing ``(L/h)^4`` in relative precision (about 1e-3 on a 2,000-element beam).  The
    curvature ``sum N_a'' v_a`` cancels only ``(L/h)^2``, so the reduced stiffness of a
    Rayleigh-Ritz step is accurate to about 1e-9 whatever the mesh.
    """
    x = mesh.nodes
    h = np.diff(x)
    idx = mesh.seg_of_elem
    xg = x[:-1, None] + h[:, None] * _GAUSS_X[None, :]
    w = h[:, None] * _GAUSS_W[None, :]
    ei = _interp(seg, seg.ei0, seg.ei1, idx, xg)
    if timoshenko:
        assert seg.ga0 is not None and seg.ga1 is not None
        ga = _interp(seg, seg.ga0, seg.ga1, idx, xg)
        xm = (x[:-1] + 0.5 * h)[:, None]
        phi = 12.0 * _interp(seg, seg.ei0, seg.ei1, idx, xm)[:, 0] / (
            _interp(seg, seg.ga0, seg.ga1, idx, xm)[:, 0] * h**2)
        nw, dnw, nt, dnt = _shape(_GAUSS_X, h, phi)
        return _weighted_gram(w * ei, dnt, vectors) + _weighted_gram(w * ga, dnw - nt,
                                                                       vectors)
    # Hermite second derivatives, written so that each term is O(1/h^2)
    xi = _GAUSS_X[None, :]
    hh = h[:, None]
    d2 = np.stack([(12 * xi - 6) / hh**2, (6 * xi - 4) / hh,
                   (6 - 12 * xi) / hh**2, (6 * xi - 2) / hh], axis=-1)
    return _weighted_gram(w * ei, d2, vectors)


def _weighted_gram(wg: F, shape: F, vectors: F) -> F:
    """``sum_eg wg[e, g] f[e, g, k] f[e, g, l]`` with ``f = sum_i shape[e, g, i]
    vectors[2 e + i, k]`` the field of the nodal vectors (n_dof, k) at the elements' Gauss
    points (``wg >= 0``: quadrature weights times a stiffness).  The field, scaled by
    sqrt(wg), comes from a compiled loop (einsum over gathered element dofs cost several
    times the arithmetic), the sum from one symmetric matrix product."""
    from launcher_cli.physics.beam_band import gauss_field

    shape = np.ascontiguousarray(shape, dtype=float)
    vectors = np.ascontiguousarray(vectors, dtype=float)
    if np.all(wg >= 0.0):
        f = gauss_field(shape, vectors, np.sqrt(wg))
        return np.asarray(f.T @ f)
    f = gauss_field(shape, vectors, np.ones_like(wg))
    return np.asarray((f * wg.reshape(-1, 1)).T @ f)


def free_free_modes(k: sp.spmatrix, m: sp.spmatrix, nodes: F, n_modes: int,
                    shift: float | None = None,
                    energy: Callable[[F], F] | None = None) -> ModeSet:
    """The first ``n_modes`` elastic modes of a free-free beam, rigid modes excluded.

    Block shift-invert subspace iteration about a negative ``shift`` [rad^2/s^2] (default:
    a twentieth of a Rayleigh-quotient estimate of the first bending eigenvalue), in the
    mass-orthogonal complement of the exact rigid vectors, with a Rayleigh-Ritz step each
    iteration, until the wanted Ritz values change by less than :data:`_RITZ_TOL`
    (relative); then a Rayleigh-Ritz step with the reduced stiffness from ``energy(V) = V' K
    V`` (pass :func:`strain_energy_matrix` for full accuracy on fine meshes) gives the
    eigenpairs.  The block holds ``n_modes + _GUARD`` vectors; small models start from the
    dense solution (its modes then go straight to the last two steps).
    """
    from launcher_cli.physics import beam_band as bb

    ndof = k.shape[0]
    kc, mc = sp.csc_matrix(k), sp.csc_matrix(m)
    u = max(int(bb.csc_half_bandwidth(kc.indptr, kc.indices, ndof)),
            int(bb.csc_half_bandwidth(mc.indptr, mc.indices, ndof)))
    kb = bb.csc_upper_band(kc.indptr, kc.indices, kc.data.astype(float), ndof, u)
    mb = bb.csc_upper_band(mc.indptr, mc.indices, mc.data.astype(float), ndof, u)
    r = rigid_body_vectors(nodes, float(nodes[0]))
    mr = bb.band_symv(mb, r)
    g = r.T @ mr
    # free-free: the rigid vectors carry no strain (K r = 0 to round-off)
    k_r = bb.band_symv(kb, r)
    if np.max(np.abs(k_r)) > 1e-8 * (2 * u + 1) * np.max(np.abs(kb)) * np.max(np.abs(r)):
        raise ArithmeticError("the rigid-body vectors strain the beam: not a free-free model")
    if shift is None:
        shift = -0.05 * _first_eigen_estimate(kb, mb, nodes, r, mr, g)
    solve = _shifted_solver(kb, mb, float(shift), kc, mc)

    def deflate(a: F, copy: bool = False) -> F:
        return np.asarray(bb.project_out(np.ascontiguousarray(a, dtype=float), r, mr, g,
                                         copy))

    n_free = ndof - 2
    p = min(n_modes + _GUARD, n_free)
    small = 2 * (p + 2) >= len(nodes)
    if not small:
        # start: the uniform free-free beam's modes over the beam's length
        length = float(nodes[-1] - nodes[0])
        x = bb.beam_function_block((nodes - nodes[0]) / length, length, p)
    else:
        # a small model: the dense solution's modes, refined below as the iterates are; as
        # mu = 1 / (lambda - shift) of (M, K - shift M), which a singular M (a massless
        # segment) does not break: the rigid pair first, then the lowest modes
        try:
            mu, vd = sla.eigh(m.toarray(), (k - shift * m).toarray())
        except np.linalg.LinAlgError:
            # K - shift M indefinite (a shift above the first eigenvalue): solve about a
            # negative shift s, where K - s M is definite (every rigid motion carries mass),
            # then order by the distance to ``shift``: lambda = s + 1 / mu (a massless
            # direction, mu = 0, is at infinity)
            s = -abs(float(shift))
            mu_s, vd = sla.eigh(m.toarray(), (k - s * m).toarray())
            with np.errstate(divide="ignore"):
                lam = s + 1.0 / mu_s
                mu = 1.0 / (lam - shift)
            rigid = np.argsort(-mu_s)[:2]                       # lambda = 0: mu_s largest
            mu[rigid] = np.inf
        x = vd[:, np.argsort(-np.abs(mu))[2:p + 2]]
    x = deflate(x, copy=True)
    mx = bb.band_symv(mb, x)
    iterations = 0
    lam_old, change_old = None, np.inf
    while not small:
        iterations += 1
        if iterations > _MAX_ITER:
            raise ArithmeticError(f"the subspace iteration did not converge in {_MAX_ITER} "
                                  "iterations")
        y = deflate(solve(mx))
        my = bb.band_symv(mb, y)
        ka, ma = y.T @ mx, y.T @ my          # y'(K - shift M) y = y' M x: no K product
        theta, z = _ritz(ka, ma)
        order = np.argsort(np.abs(theta))
        theta, z = theta[order], z[:, order]
        if len(theta) < n_modes:
            raise ArithmeticError(f"the subspace of {p} vectors lost its independence: "
                                  f"{len(theta)} left for {n_modes} modes")
        mx = my @ z
        lam = theta[:n_modes] + shift
        if lam_old is not None:
            change = float(np.max(np.abs(lam - lam_old) / np.abs(lam)))
            # converged; or at the round-off floor (a small change that no longer shrinks:
            # converging, it shrinks by the square of the factor of _GUARD's comment)
            if change <= _RITZ_TOL or (change < _RITZ_FLOOR and change > 0.5 * change_old):
                break
            change_old = change
        lam_old = lam
    # one more block inverse iteration from the Ritz vectors, then the accurate Ritz step
    v = deflate(solve(mx))
    kr = energy(v) if energy is not None else v.T @ (k @ v)
    mrr = v.T @ bb.band_symv(mb, v)
    ev, yv = _ritz(kr, mrr)
    ev, yv = ev[:n_modes], yv[:, :n_modes]
    vec = v @ yv
    wdisp = vec[0::2, :]
    idx = np.argmax(np.abs(wdisp), axis=0)
    scale = 1.0 / np.abs(wdisp[idx, np.arange(vec.shape[1])])
    sign = np.sign(vec[0, :])
    sign[sign == 0] = 1.0
    scale = scale * sign
    vec = vec * scale
    # generalized masses from the projected mass matrix (yv' mrr yv = I)
    gm = scale**2 * np.einsum("ij,ij->j", yv, mrr @ yv)
    # the rigid pair's Ritz values (round-off size)
    krig = r.T @ k_r
    rigid = sla.eigvalsh(0.5 * (krig + krig.T), g)
    rigid_omega = np.sqrt(np.abs(np.sort(rigid)))
    return ModeSet(np.sqrt(np.clip(ev, 0.0, None)), vec, gm, rigid_omega, iterations)


#: Block size beyond the wanted modes: the wanted Ritz vectors converge by about
#: ((lambda_n - shift) / (lambda_{n + guard + 1} - shift)) per iteration.
_GUARD = 10
#: Relative change of the wanted Ritz values that ends the iteration (their error is then
#: far smaller: it falls by the square of the factor above per iteration).
_RITZ_TOL = 1e-10
#: Below this, a change of the Ritz values that no longer shrinks is their round-off (which
#: an ill-conditioned mesh, e.g. a tiny element beside a long one, raises above _RITZ_TOL).
_RITZ_FLOOR = 1e-8
_MAX_ITER = 200


def _ritz(a: F, b: F) -> tuple[F, F]:
    """Eigenpairs of the projected pencil (a, b), b positive semi-definite, with the basis
    columns first scaled to unit b-norm: the iterates' norms spread as the eigenvalues do
    (1 / (lambda - shift) per iteration), which would otherwise square into b's
    conditioning.  A basis dependent to round-off (b singular: a block far wider than the
    modes its mesh resolves) loses those directions: fewer columns come back."""
    d = 1.0 / np.sqrt(np.diag(b))
    a = d[:, None] * a * d[None, :]
    b = d[:, None] * b * d[None, :]
    a, b = 0.5 * (a + a.T), 0.5 * (b + b.T)
    try:
        w, z = sla.eigh(a, b)
    except np.linalg.LinAlgError:
        lb, u = np.linalg.eigh(b)
        keep = lb > 1e-12 * lb[-1]
        q = u[:, keep] / np.sqrt(lb[keep])
        w, zq = np.linalg.eigh(q.T @ a @ q)
        z = q @ zq
    return w, d[:, None] * z


def _shifted_solver(kb: F, mb: F, shift: float, k: sp.spmatrix, m: sp.spmatrix
                    ) -> Callable[[F], F]:
    """Solve with ``K - shift M``: banded Cholesky (compiled, O(n) per vector; node-ordered
    beam dofs give a half-bandwidth of 3), or a sparse LU when that is not positive
    definite (a shift above the first eigenvalue)."""
    from launcher_cli.physics import beam_band as bb

    c, ok = bb.band_cholesky(kb - shift * mb)
    if ok:
        return lambda b: bb.band_solve(c, np.ascontiguousarray(b, dtype=float))
    lu = spla.splu(sp.csc_matrix(k - shift * m))
    return lambda b: lu.solve(np.asarray(b))


def _first_eigen_estimate(kb: F, mb: F, nodes: F, r: F, mr: F, g: F) -> float:
    """Rayleigh quotient of the static shape of a uniform free-free first mode (K, M as
    bands of :mod:`launcher_cli.physics.beam_band`; r the rigid vectors, ``mr = M r``, ``g =
    r' M r``), its rigid part removed."""
    from launcher_cli.physics.beam_band import band_symv

    length = float(nodes[-1] - nodes[0])
    s = (nodes - nodes[0]) / length
    b = UNIFORM_BETA_L[0]
    bx = b * s
    c = (np.cosh(b) - np.cos(b)) / (np.sinh(b) - np.sin(b))
    w = np.cosh(bx) + np.cos(bx) - c * (np.sinh(bx) + np.sin(bx))
    th = (b / length) * (np.sinh(bx) - np.sin(bx) - c * (np.cosh(bx) + np.cos(bx)))
    v = np.empty((2 * len(nodes), 1))
    v[0::2, 0], v[1::2, 0] = w, th
    v = v - r @ np.linalg.solve(g, mr.T @ v)
    return float((v.T @ band_symv(kb, v))[0, 0] / (v.T @ band_symv(mb, v))[0, 0])


def hermite_field(nodes: F, vectors: F, x: F) -> tuple[F, F]:
    """Displacement and slope of nodal vectors (n_dof, n) at stations x (n_x,).

    Uses the cubic Hermite interpolation of the element; outside the beam returns NaN.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    e = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, len(nodes) - 2)
    h = nodes[e + 1] - nodes[e]
    xi = (x - nodes[e]) / h
    n = np.stack([1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3),
                  3 * xi**2 - 2 * xi**3, h * (-xi**2 + xi**3)], axis=-1)
    dn = np.stack([(-6 * xi + 6 * xi**2) / h, 1 - 4 * xi + 3 * xi**2,
                   (6 * xi - 6 * xi**2) / h, -2 * xi + 3 * xi**2], axis=-1)
    dofs = 2 * e[:, None] + np.arange(4)[None, :]
    vals = vectors[dofs, :]                               # (n_x, 4, n)
    disp = np.einsum("xk,xkn->xn", n, vals)
    slope = np.einsum("xk,xkn->xn", dn, vals)
    out = (x < nodes[0] - 1e-9) | (x > nodes[-1] + 1e-9)
    disp[out] = np.nan
    slope[out] = np.nan
    return disp, slope


@dataclass(frozen=True)
class BeamSolution:
    mesh: Mesh
    modes: ModeSet


def beam_modes(seg: Segments, points: PointMasses, n_modes: int, element_length: float,
               extra_points: F | None = None, timoshenko: bool = False,
               nodes: F | None = None) -> BeamSolution:
    """Mesh, assemble and solve: the first ``n_modes`` free-free bending modes.

    ``nodes`` reuses given nodes inside the beam (plus its own breaks and points), so that
    several time slices of a shortening vehicle share one mesh.
    """
    pts = points.x if extra_points is None else np.concatenate([points.x, extra_points])
    if nodes is None:
        mesh = make_mesh(seg, element_length, pts)
    else:
        inside = nodes[(nodes >= seg.start - 1e-12) & (nodes <= seg.end + 1e-12)]
        extra = np.concatenate([seg.x0, seg.x1, pts[(pts > seg.start) & (pts < seg.end)]])
        mesh = mesh_on_nodes(seg, np.unique(np.round(np.concatenate([inside, extra]), 12)))
    k, m = assemble(seg, mesh, points, timoshenko)
    modes = free_free_modes(k, m, mesh.nodes, n_modes,
                            energy=lambda v: strain_energy_matrix(seg, mesh, v, timoshenko))
    return BeamSolution(mesh, modes)
