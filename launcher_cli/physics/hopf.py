"""Hopf points of the slosh-vehicle closed loop over the tanks' fill fractions.

The test function of a Hopf point is the real part of the critical complex eigenvalue
``lambda(eps)`` of the Jacobian at the equilibrium; its gradient comes from the first-order
eigenvalue perturbation ``d lambda = w^H (dJ) v / (w^H v)`` (left and right eigenvectors
w, v), with ``dJ/d eps_k`` by central differences of the complex-step Jacobian.  The
critical pair is tracked by continuity of its eigenvector: at each point the eigenvalue
whose right eigenvector overlaps most with the previous one (two slosh pairs can have almost
the same frequency, so the nearest eigenvalue would jump between them).  This is the
minimally augmented formulation (one scalar condition added to the equilibrium, as
MatCont's Hopf test functions), here in the two-parameter plane.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from launcher_cli.physics.continuation import (
    Branch,
    ContinuationError,
    refine_on_segment,
    trace_branch,
)
from launcher_cli.physics.slosh import SloshVehicle, equilibrium, jacobian

__all__ = ["HopfCounter", "eigen_at", "max_real", "hopf_test_function", "HopfLocus",
           "find_locus", "path_crossings"]

F = NDArray[np.float64]
_FD_STEP = 1e-6


@dataclass
class HopfCounter:
    """Counts model evaluations: Jacobians at a parameter point (each with its eigen-
    decomposition on the grid; a test-function call costs five: one plus four for the
    finite-difference gradient)."""

    evaluations: int = 0


def _jac(sv: SloshVehicle, eps: F) -> F:
    p = sv.params(np.asarray(eps, dtype=float))
    try:
        return jacobian(equilibrium(p), p)
    except ArithmeticError as exc:
        raise ArithmeticError(f"at eps = ({eps[0]:.6g}, {eps[1]:.6g}): {exc}") from None


def eigen_at(sv: SloshVehicle, eps: F, counter: HopfCounter | None = None
             ) -> NDArray[np.complex128]:
    if counter is not None:
        counter.evaluations += 1
    return np.linalg.eigvals(_jac(sv, eps)).astype(complex)


def max_real(sv: SloshVehicle, eps: F, counter: HopfCounter | None = None) -> float:
    return float(np.max(eigen_at(sv, eps, counter).real))


def hopf_test_function(sv: SloshVehicle, counter: HopfCounter | None = None):
    """``g(eps, token) -> (Re lambda, grad, token, |lambda|)`` for the continuation.

    The token is ``(lambda, v)``, the tracked eigenvalue and its unit right eigenvector; a
    bare complex number as token selects the eigenvalue nearest to it.
    """

    def g(eps: F, token):
        eps = np.asarray(eps, dtype=float)
        jac = _jac(sv, eps)
        if counter is not None:
            counter.evaluations += 5
        vals, wl, vr = sla.eig(jac, left=True, right=True)
        cand = np.where(vals.imag > 1e-9 * np.abs(vals))[0]
        if len(cand) == 0:
            raise ContinuationError(f"no complex pair at eps = {eps}: not a Hopf point")
        if token is None:
            k = cand[np.argmin(np.abs(vals[cand].real))]
        elif isinstance(token, tuple):
            lam_ref, v_ref = token
            overlap = np.abs(np.conj(v_ref) @ vr[:, cand]) / np.linalg.norm(vr[:, cand], axis=0)
            k = cand[np.argmax(overlap - 1e-3 * np.abs(vals[cand] - lam_ref) / abs(lam_ref))]
        else:
            k = cand[np.argmin(np.abs(vals[cand] - token))]
        lam = vals[k]
        w, v = wl[:, k], vr[:, k]
        grad = np.zeros(2)
        for j in range(2):
            e1 = eps.copy()
            e2 = eps.copy()
            e1[j] += _FD_STEP
            e2[j] -= _FD_STEP
            dj = (_jac(sv, e1) - _jac(sv, e2)) / (2 * _FD_STEP)
            grad[j] = float((np.conj(w) @ dj @ v / (np.conj(w) @ v)).real)
        vn = v / np.linalg.norm(v)
        return float(lam.real), grad, (complex(lam), vn), float(abs(lam))

    return g


@dataclass
class HopfLocus:
    branches: list[Branch] = field(default_factory=list)
    seeds: list[F] = field(default_factory=list)
    non_hopf: list[F] = field(default_factory=list)   # sign changes of a real eigenvalue


def _eig_jump(a: tuple[complex, F], b: tuple[complex, F]) -> float:
    """Relative change of the tracked eigenvalue, or lost eigenvector overlap."""
    return max(abs(a[0] - b[0]) / abs(a[0]), 1.0 - float(abs(np.conj(a[1]) @ b[1])))


def _on_branches(u: F, branches: list[Branch], tol: float) -> bool:
    for br in branches:
        pts = np.array(br.points)
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            d = b - a
            s = float(np.clip((u - a) @ d / max(d @ d, 1e-300), 0.0, 1.0))
            if np.linalg.norm(a + s * d - u) < tol:
                return True
    return False


def find_locus(sv: SloshVehicle, seed_grid: int, tol: float, step: float, max_step: float,
               min_step: float, max_points: int, counter: HopfCounter | None = None
               ) -> HopfLocus:
    """Every Hopf branch in the square reachable from the sign changes of max Re(lambda)
    along the lines of a coarse grid (its boundary and interior lines)."""
    g = hopf_test_function(sv, counter)
    grid = np.linspace(0.0, 1.0, seed_grid)
    vals = np.array([[max_real(sv, np.array([a, b]), counter) for b in grid] for a in grid])
    locus = HopfLocus()
    brackets = []
    for i in range(seed_grid):
        for j in range(seed_grid - 1):
            if np.sign(vals[i, j]) != np.sign(vals[i, j + 1]):
                brackets.append((np.array([grid[i], grid[j]]), np.array([grid[i], grid[j + 1]])))
            if np.sign(vals[j, i]) != np.sign(vals[j + 1, i]):
                brackets.append((np.array([grid[j], grid[i]]), np.array([grid[j + 1], grid[i]])))
    for a, b in brackets:
        # the critical eigenvalue at the unstable end is the one that crosses
        ev_a = eigen_at(sv, a, counter)
        ev_b = eigen_at(sv, b, counter)
        ev = ev_a if ev_a.real.max() > ev_b.real.max() else ev_b
        lam = ev[np.argmax(ev.real)]
        if abs(lam.imag) < 1e-9 * abs(lam) + 1e-12:
            locus.non_hopf.append(0.5 * (a + b))
            continue
        try:
            u, tok, _ = refine_on_segment(g, a, b, complex(lam.real, abs(lam.imag)), tol)
        except ContinuationError:
            locus.non_hopf.append(0.5 * (a + b))
            continue
        if _on_branches(u, locus.branches, 2e-3):
            continue
        locus.seeds.append(u)
        locus.branches.append(trace_branch(g, u, tok, tol, step, max_step, min_step,
                                           max_points, _eig_jump))
    return locus


def path_crossings(sv: SloshVehicle, eps: F, times: F, tol: float = 1e-12,
                   counter: HopfCounter | None = None) -> tuple[F, F, F]:
    """Where max Re(lambda) changes sign along sampled path points (bisection in time).

    ``eps`` (n, 2) and ``times`` (n,) sample a piecewise-linear path; returns the crossing
    points (k, 2), times (k,) and the sign of the change (+1: becomes unstable).
    """
    vals = np.array([max_real(sv, e, counter) for e in eps])
    pts, ts, dirs = [], [], []
    for k in range(len(eps) - 1):
        if np.sign(vals[k]) == np.sign(vals[k + 1]) or vals[k] == 0:
            continue
        lo, hi, flo = 0.0, 1.0, vals[k]
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            e = eps[k] + mid * (eps[k + 1] - eps[k])
            fm = max_real(sv, e, counter)
            if np.sign(fm) == np.sign(flo):
                lo, flo = mid, fm
            else:
                hi = mid
            if (hi - lo) * np.linalg.norm(eps[k + 1] - eps[k]) < tol:
                break
        s = 0.5 * (lo + hi)
        pts.append(eps[k] + s * (eps[k + 1] - eps[k]))
        ts.append(times[k] + s * (times[k + 1] - times[k]))
        dirs.append(1.0 if vals[k + 1] > 0 else -1.0)
    return np.array(pts).reshape(-1, 2), np.array(ts), np.array(dirs)
