"""Pseudo-arclength continuation of a curve ``g(u) = 0`` in the unit square.

``g`` returns its value, its gradient and a tracking token (here the critical eigenvalue,
so that the same pair is followed from point to point).  Each step predicts along the unit
tangent ``t`` (perpendicular to the gradient), then corrects by Newton on the bordered
system ``[g(u) = 0, t . (u - u_pred) = 0]`` (Keller 1977; Allgower and Georg,
*Introduction to Numerical Continuation Methods*, 1990, ch. 2), which passes turning points
in either coordinate.  Steps adapt to Newton's iteration count; a branch ends where it
leaves the square (the exit point is converged on the boundary), where it closes on
itself, or after ``max_points``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["CurveFunction", "TokenJump", "Branch", "ContinuationError", "trace_branch",
           "newton_point", "refine_on_segment"]

F = NDArray[np.float64]
#: g(u, token) -> (value, gradient (2,), new token, scale); converged when |value| < tol*scale
CurveFunction = Callable[[F, Any], tuple[float, F, Any, float]]
#: token distance: how far the tracked quantity moved (rejects a jump to another curve)
TokenJump = Callable[[Any, Any], float]


class ContinuationError(ArithmeticError):
    """Newton failed to converge on the curve."""


@dataclass
class Branch:
    points: list[F] = field(default_factory=list)
    tokens: list[Any] = field(default_factory=list)
    gradients: list[F] = field(default_factory=list)
    ends: list[str] = field(default_factory=list)   # how each direction ended
    closed: bool = False


def _inside(u: F, tol: float = 1e-12) -> bool:
    return bool(np.all(u >= -tol) and np.all(u <= 1.0 + tol))


def newton_point(g: CurveFunction, u_pred: F, tangent: F | None, token: Any, tol: float,
                 max_iter: int = 12) -> tuple[F, Any, F, int]:
    """Converge on the curve from ``u_pred``.

    With a tangent: the bordered (pseudo-arclength) system; without one: the minimum-norm
    Newton step along the gradient.  Returns the point, token, gradient and iterations.
    """
    u = np.array(u_pred, dtype=float)
    for it in range(1, max_iter + 1):
        val, grad, tok, scale = g(u, token)
        if not np.all(np.isfinite(grad)) or not np.isfinite(val):
            raise ContinuationError(f"non-finite test function at eps = {u}")
        if tangent is None:
            du = -val * grad / float(grad @ grad)
        else:
            a = np.array([grad, tangent])
            rhs = -np.array([val, float(tangent @ (u - u_pred))])
            du = np.linalg.solve(a, rhs)
        if np.linalg.norm(du) > 0.2 or np.any(u + du < -0.05) or np.any(u + du > 1.05):
            raise ContinuationError(f"Newton step left the neighbourhood at eps = "
                                    f"{np.round(u, 6)}")
        u = u + du
        token = tok
        if abs(val) < tol * scale and np.linalg.norm(du) < 1e-10:
            val, grad, tok, scale = g(u, token)
            if abs(val) < tol * scale:
                return u, tok, grad, it
    raise ContinuationError(f"Newton did not converge near eps = {np.round(u, 6)} "
                            f"(|g| = {abs(val):.2e}, scale {scale:.2e})")


def refine_on_segment(g: CurveFunction, a: F, b: F, token: Any, tol: float,
                      max_iter: int = 60) -> tuple[F, Any, F]:
    """A curve point on the straight segment a-b (g changes sign on it): secant-bisection."""
    ga, _, _, _ = g(a, token)
    gb, _, _, _ = g(b, token)
    if np.sign(ga) == np.sign(gb):
        raise ContinuationError(f"no sign change between {a} and {b}")
    lo, hi, glo = 0.0, 1.0, ga
    s = 0.5
    for _ in range(max_iter):
        u = a + s * (b - a)
        val, grad, tok, scale = g(u, token)
        token = tok
        if abs(val) < tol * scale:
            return u, tok, grad
        if np.sign(val) == np.sign(glo):
            lo, glo = s, val
        else:
            hi = s
        d = float(grad @ (b - a))
        s_new = s - val / d if d != 0 else 0.5 * (lo + hi)
        s = s_new if lo < s_new < hi else 0.5 * (lo + hi)
    raise ContinuationError(f"no convergence on the segment {a} - {b}")


def _exit_point(g: CurveFunction, inside: F, outside: F, token: Any, tol: float
                ) -> tuple[F, Any, F]:
    """Converge the curve's crossing of the square's boundary between two points."""
    d = outside - inside
    ts = []
    for k in range(2):
        for edge in (0.0, 1.0):
            if d[k] != 0:
                t = (edge - inside[k]) / d[k]
                if 0 <= t <= 1:
                    ts.append((t, k, edge))
    if not ts:        # the last point is itself on the boundary (a seed on an edge)
        u = np.clip(inside, 0.0, 1.0)
        _, grad, tok, _ = g(u, token)
        return u, tok, grad
    t, k, edge = min(ts)
    u = inside + t * d
    u[k] = edge
    other = 1 - k
    # Newton on g restricted to the edge u[k] = edge
    for _ in range(30):
        val, grad, tok, scale = g(u, token)
        token = tok
        if abs(val) < tol * scale:
            return u, tok, grad
        if grad[other] == 0:
            break
        u[other] = float(np.clip(u[other] - val / grad[other], 0.0, 1.0))
    raise ContinuationError(f"could not converge the exit point near {u}")


def trace_branch(g: CurveFunction, seed: F, token: Any, tol: float, step: float,
                 max_step: float, min_step: float, max_points: int,
                 token_jump: TokenJump | None = None, max_jump: float = 0.05) -> Branch:
    """Trace the curve through ``seed`` in both directions until it leaves or closes.

    A corrected point farther than twice the step from the last one, or whose token moved
    by more than ``max_jump`` (``token_jump``), is taken as a jump to a neighbouring curve:
    the step is halved and retried.
    """
    u0, tok0, grad0, _ = newton_point(g, seed, None, token, tol)
    br = Branch()
    halves: list[tuple[list[F], list[Any], list[F], str]] = []
    for sign in (1.0, -1.0):
        pts, toks, grads = [u0], [tok0], [grad0]
        t = sign * np.array([-grad0[1], grad0[0]]) / np.linalg.norm(grad0)
        h = step
        u, tok = u0, tok0
        end = "max_points"
        while len(pts) < max_points:
            u_pred = u + h * t
            try:
                un, tokn, gradn, its = newton_point(g, u_pred, t, tok, tol)
                if np.linalg.norm(un - u) > 2.0 * h or (
                        token_jump is not None and token_jump(tok, tokn) > max_jump):
                    raise ContinuationError("jumped to another curve")
            except (ContinuationError, np.linalg.LinAlgError):
                h *= 0.5
                if h < min_step:
                    end = f"step below {min_step:g} at eps = {np.round(u, 6).tolist()}"
                    break
                continue
            if not _inside(un):
                ue, toke, grade = _exit_point(g, u, un, tok, tol)
                pts.append(ue)
                toks.append(toke)
                grads.append(grade)
                end = f"leaves the square at eps = ({ue[0]:.6f}, {ue[1]:.6f})"
                break
            tn = np.array([-gradn[1], gradn[0]]) / np.linalg.norm(gradn)
            if tn @ t < 0:
                tn = -tn
            pts.append(un)
            toks.append(tokn)
            grads.append(gradn)
            if len(pts) > 3 and np.linalg.norm(un - u0) < 0.75 * h and (un - u0) @ t < 0:
                br.closed = True
                end = "closes on itself"
                break
            u, tok, t = un, tokn, tn
            h = min(h * 1.5, max_step) if its <= 3 else (h * 0.6 if its >= 6 else h)
        halves.append((pts, toks, grads, end))
        if br.closed:
            break
    fwd = halves[0]
    if br.closed or len(halves) == 1:
        br.points, br.tokens, br.gradients = fwd[0], fwd[1], fwd[2]
        br.ends = [fwd[3]]
        return br
    back = halves[1]
    br.points = back[0][::-1] + fwd[0][1:]
    br.tokens = back[1][::-1] + fwd[1][1:]
    br.gradients = back[2][::-1] + fwd[2][1:]
    br.ends = [back[3], fwd[3]]
    return br
