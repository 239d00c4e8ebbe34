"""Stability margins of a SISO loop: every crossing, classified, with a checked stability verdict.

Loop and conventions
--------------------
``L(s) = (C (sI - A)^-1 B + D) e^(-s delay)``, SISO, negative feedback (closed loop
``1 / (1 + L)``).  Frequencies in rad/s, gains in dB, phases in degrees, delays in s.

* A **gain crossing** is a frequency where ``|L| = 1``; its ``margin`` is the phase margin
  ``PM = 180 + arg L`` wrapped to (-180, 180] [deg] and its delay margin is
  ``PM_rad / omega`` (``PM < 0``: ``(PM_rad + 2 pi) / omega``, as MATLAB's ``allmargin``).
* A **phase crossing** is a frequency where ``L`` is real and negative (``arg L = -180 mod
  360``), including ``omega = 0`` when ``L(0) < 0``; its ``margin`` is ``-20 log10 |L|`` [dB]:
  positive, the gain may rise by that much; negative, it may fall by ``|margin|`` dB.
* ``phase_deg`` is ``arg L`` in (-360, 0].

Method
------
*Evaluation.*  :func:`frequency_response` reduces ``A`` to upper Hessenberg form
``H = Q^T A Q`` (orthogonal, so no conditioning is lost) and solves ``(sI - H) x = Q^T B``
at every frequency at once by Gaussian elimination with adjacent-row pivoting, O(n^2) per
frequency: accurate for lightly damped and for defective (Jordan) systems, unlike
transfer-function polynomials.  The root refinement's few-point calls use the modal sum
``D + sum_k r_k / (s - lambda_k)`` instead where the eigenvector matrix is well conditioned
(cond < 1e5, relative error ~ cond eps), the Hessenberg solve otherwise.
:func:`batch_margins` uses the eigen-decomposition ``A = V diag(lambda) V^-1``
throughout (``L = D + sum_k r_k / (s - lambda_k)``, residues
``r_k = (C V)_k (V^-1 B)_k``), with the analytic derivative, in a compiled kernel.

*Crossings.*  The grid is log-spaced over ``[min |lambda| / 10, 10 max |lambda|]`` (nonzero
open-loop poles; ``omega_range`` overrides) plus, around every complex pole (and, in
:func:`loop_margins`, zero) ``lambda = -sigma + j omega_d``, points ``omega_d + t sigma``
for ``|t|`` up to 150, so a mode of damping ratio 0.005 is sampled across its half-power
width.  Sign changes of ``log |L|`` (gain) and of ``Im L / |L|`` with ``Re L < 0`` (phase)
bracket the crossings, which are refined to machine precision (Illinois regula falsi in
:func:`loop_margins`, safeguarded Newton in :func:`batch_margins`; the batch kernel also
subdivides an interval whose end slopes point to a hidden pair of roots).  The two paths
share nothing but the grid rule and find the same crossings (``tests/test_loop_margins.py``).

*Stability.*  Closed-loop poles: eigenvalues of ``A - B (1 + D)^-1 C``, the delay in series
as a Pade approximant whose order rises (from ``ceil(w delay / 2) + 1``, w the highest
frequency where ``|L| > 0.01``) until the count of unstable poles is the same for three
consecutive orders (``MarginReport.pade_order`` is the last).  Nyquist: the
change of ``arg(1 + L)`` along ``s = eps + j omega``, ``omega`` from 0 to far above the last
pole, doubled by conjugate symmetry, gives ``N`` counter-clockwise encirclements of -1 and
``Z = P - N`` (``P``: open-loop poles with ``Re > eps``).  The grid is refined wherever the
phase of ``1 + L`` moves by more than pi/4 between neighbours.  ``eps = 0`` unless an
open-loop pole lies on the imaginary axis (``|Re| <= 1e-9 max(1, |lambda|_max)``); then
``eps`` is ten times that tolerance, and poles in between count on the stable side in both
counts.  Hidden (uncontrollable or unobservable) modes enter both ``P`` and the closed-loop
eigenvalues alike.  Disagreement raises :class:`MarginsError` with both counts.  A pole
with ``|Re| <= tol`` is marginal: not counted unstable, noted in ``reasons["stable"]``; the
Nyquist count may include or exclude it (it lies on the contour to that tolerance), so the
two agree when ``Z`` lies between the unstable count and that count plus the marginal ones.
Discrete loops use ``z = r e^(j omega dt)`` on the unit circle (``r = 1``, or slightly more
with poles on the circle) and eigenvalues outside the unit circle.

*Disk margin* (Seiler, Packard and Gahinet, "An introduction to disk margins", IEEE Control
Systems Magazine 40(5), 2020; skew sigma = 0, the balanced case): ``alpha = 1 / max_w
|S - T| / 2 = 1 / max_w |(1 - L) / (2 (1 + L))|`` (python-control's ``disk_margins`` with
``skew = 0``), disk gain margin ``20 log10((1 + alpha/2) / (1 - alpha/2))`` dB (infinite for
``alpha >= 2``) and disk phase margin ``2 atan(alpha / 2)`` deg; 0 when the closed loop is
unstable.  The maximum is found on the Nyquist grid and refined by bounded scalar search.

Classification
--------------
``modes`` maps flexible and slosh mode names to natural frequencies [rad/s].  A crossing
within a factor ``1 + band`` of a mode's frequency (nearest mode in log-frequency) gets that
mode's name as ``source``; the others are rigid-band (``"rigid"``).  The **rigid-body
crossover** is the rigid-band gain crossing nearest (in log-frequency) to
``rigid_crossover`` if given, else the highest-frequency rigid-band gain crossing.
Rigid-band *gain* crossings below 0.3 x the crossover are ``"drift"`` (the lateral-drift
mode; their delay margins still count in ``delay_margin``).

* ``aero_gain_margin`` [dB, gain reduction]: min of ``20 log10 |L|`` over rigid-band phase
  crossings below the crossover with ``|L| > 1`` (``omega = 0`` included).
* ``rigid_gain_margin`` [dB, gain increase]: min of ``-20 log10 |L|`` over rigid-band phase
  crossings above the crossover with ``|L| < 1``.
* Without a rigid-band gain crossing these two take every rigid-band phase crossing with
  ``|L| > 1``, respectively ``|L| < 1``, and ``phase_margin`` is NaN.
* ``phase_margin``: PM at the crossover; ``delay_margin``: min over every gain crossing
  (as MATLAB's ``allmargin`` reports it); ``rigid_delay_margin``: min over the rigid-band
  and drift gain crossings only (the rigid-body delay margin of the field's conventions, a
  phase-stabilised mode being judged by its own phase margin; REFERENCES.md, D-CASES).
* ``mode_peak_gain_db[name]``: max ``20 log10 |L|`` over ``[w / (1 + band), w (1 + band)]``
  (dense grid, then bounded scalar refinement); ``mode_phase_margin_deg[name]``: min ``|PM|``
  over the gain crossings in that band (a crossing nearer to a neighbouring mode whose band
  overlaps counts for both), NaN (gain-stabilised) if there are none.

A margin that does not exist is NaN with the reason in ``reasons[<field name>]`` (per mode:
``reasons["mode_phase_margin_deg:<name>"]``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
from numba import njit
from scipy.optimize import minimize_scalar

__all__ = ["Crossing", "MarginReport", "MarginsError", "batch_margins", "batch_unstable",
           "discrete_loop_margins", "frequency_response", "loop_margins"]

_T = np.array([0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0,
               32.0, 48.0, 64.0, 100.0, 150.0])
_T_ADAPT = np.concatenate([-_T[:0:-1], _T])           # offsets in units of sigma
_T_BATCH = np.array([-24.0, -8.0, -4.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 24.0])
_N_BASE_BATCH = 96                                     # log-spaced base points per loop
_LOW_SPAN = 10.0                                       # range starts at min |pole| / 10
_DRIFT = 0.3                                           # drift: below 0.3 x the crossover
_MODAL_COND = 1e5                                      # cond(V) below which modal sums serve
_MODAL_POINTS = 256                                    # ... calls of at most this many points
_RIGID, _DRIFT_CODE = -1, -2                           # source codes of the arrays


class MarginsError(ArithmeticError):
    """The closed-loop pole count and the Nyquist count disagree (or cannot be settled)."""


@dataclass(frozen=True)
class Crossing:
    """One gain (``|L| = 1``) or phase (``L`` real negative) crossing; see the module doc."""

    kind: str
    omega: float
    gain_db: float
    phase_deg: float
    margin: float
    delay_margin: float
    source: str


@dataclass(frozen=True)
class MarginReport:
    """Every crossing and the classified margins of one loop; see the module docstring.

    Units: gain margins dB (aero: reduction, rigid: increase), phases deg, delays s,
    frequencies rad/s.  ``pade_order`` is the Pade order whose closed-loop count was used
    (0 without delay).
    """

    crossings: list[Crossing]
    aero_gain_margin: float
    rigid_gain_margin: float
    phase_margin: float
    delay_margin: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    crossover_omega: float
    stable: bool
    n_unstable_closed_loop: int
    n_unstable_open_loop: int
    nyquist_encirclements: int
    mode_peak_gain_db: dict[str, float]
    mode_phase_margin_deg: dict[str, float]
    reasons: dict[str, str]
    pade_order: int = 0
    closed_loop_poles: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    rigid_delay_margin: float = math.nan


# --------------------------------------------------------------------------------------
# evaluation
# --------------------------------------------------------------------------------------

def _abcd(loop: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """(A, B, C, D, dt) as float arrays from a StateSpace, TransferFunction or tuple."""
    if isinstance(loop, tuple | list):
        a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=float)) for x in loop)
        dt = 0.0
    else:
        import control

        sys = control.ss(loop) if isinstance(loop, control.TransferFunction) else loop
        a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=float))
                      for x in (sys.A, sys.B, sys.C, sys.D))
        dt = 0.0 if sys.dt is None or sys.dt is False else float(sys.dt)
    n = a.shape[0]
    if a.size == 0:
        a, b, c = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
        n = 0
    if a.shape != (n, n) or b.shape != (n, 1) or c.shape != (1, n) or d.shape != (1, 1):
        raise ValueError(f"loop must be SISO: A {a.shape}, B {b.shape}, C {c.shape}, "
                         f"D {d.shape}")
    if not all(np.isfinite(x).all() for x in (a, b, c, d)):
        raise ValueError("loop matrices must be finite")
    return a, b, c, d, dt


class _Hess:
    """``C (sI - A)^-1 B + D`` at many complex ``s`` through the Hessenberg form of ``A``."""

    def __init__(self, a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> None:
        self.n = a.shape[0]
        self.modal: tuple[np.ndarray, np.ndarray] | None = None
        if self.n:
            h, q = sla.hessenberg(a, calc_q=True)
            self.h = np.triu(h, -1)
            self.b = (q.T @ b[:, 0]).astype(complex)
            self.c = (c[0] @ q).astype(complex)
            # where the eigenvectors are well conditioned (relative error ~ cond(V) eps), the
            # few-point calls of the root refinement use the modal sum, O(n) per frequency
            lam, vec = np.linalg.eig(a)
            if np.all(np.isfinite(vec)) and np.linalg.cond(vec) < _MODAL_COND:
                self.modal = (lam, (c[0] @ vec) * np.linalg.solve(vec, b[:, 0]))
        self.d = float(d[0, 0])

    def __call__(self, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=complex)
        flat = s.ravel()
        out = np.empty(flat.shape, complex)
        if self.n == 0:
            out[:] = self.d
            return out.reshape(s.shape)
        if self.modal is not None and flat.size <= _MODAL_POINTS:
            lam, res = self.modal
            with np.errstate(divide="ignore", invalid="ignore"):
                return (np.sum(res[None, :] / (flat[:, None] - lam[None, :]), axis=1)
                        + self.d).reshape(s.shape)
        return self._solve(flat).reshape(s.shape)

    def _solve(self, s: np.ndarray) -> np.ndarray:
        return _hess_solve(self.h, self.b, self.c, self.d, np.ascontiguousarray(s))


@njit(cache=True, nogil=True, error_model="numpy")
def _hess_solve(h, b, c, d, s):  # pragma: no cover - compiled
    """``c (s I - h)^-1 b + d`` for upper Hessenberg ``h`` at each ``s``: Gaussian elimination
    of the one subdiagonal with partial pivoting between neighbouring rows, then back
    substitution, O(n^2) per frequency."""
    n, m = h.shape[0], s.shape[0]
    out = np.empty(m, np.complex128)
    mat = np.empty((n, n), np.complex128)
    rhs = np.empty(n, np.complex128)
    x = np.empty(n, np.complex128)
    for i in range(m):
        for r in range(n):
            rhs[r] = b[r]
            for q in range(n):
                mat[r, q] = -h[r, q]
            mat[r, r] += s[i]
        for k in range(n - 1):
            if abs(mat[k + 1, k]) > abs(mat[k, k]):
                for q in range(k, n):
                    t = mat[k, q]
                    mat[k, q] = mat[k + 1, q]
                    mat[k + 1, q] = t
                t = rhs[k]
                rhs[k] = rhs[k + 1]
                rhs[k + 1] = t
            if mat[k, k] == 0:      # then mat[k + 1, k] is 0 too: nothing to eliminate
                continue
            l = mat[k + 1, k] / mat[k, k]
            for q in range(k + 1, n):
                mat[k + 1, q] -= l * mat[k, q]
            rhs[k + 1] -= l * rhs[k]
        acc_out = d + 0j
        for k in range(n - 1, -1, -1):
            if mat[k, k] == 0:          # s is a pole: numba raises on a complex 0 division
                acc_out = complex(math.inf, math.nan)
                break
            acc = rhs[k]
            for q in range(k + 1, n):
                acc -= mat[k, q] * x[q]
            x[k] = acc / mat[k, k]
            acc_out += x[k] * c[k]
        out[i] = acc_out
    return out


def frequency_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                       omega: np.ndarray, delay: float = 0.0) -> np.ndarray:
    """Frequency response ``L(j omega) = (C (j omega I - A)^-1 B + D) e^(-j omega delay)``.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        SISO state-space matrices, (n, n), (n, 1), (1, n), (1, 1) (D may be a scalar).
    omega : numpy.ndarray
        Frequencies [rad/s], any shape.
    delay : float
        Pure delay [s].

    Returns
    -------
    numpy.ndarray
        Complex response, shape of ``omega``.  Computed by a Hessenberg reduction of ``A``
        and one O(n^2) elimination per frequency (exact for lightly damped modes).
    """
    a, b, c, d, _ = _abcd((A, B, C, D))
    w = np.asarray(omega, dtype=float)
    return _Hess(a, b, c, d)(1j * w) * np.exp(-1j * w * delay)


# --------------------------------------------------------------------------------------
# grids and root refinement (single loop)
# --------------------------------------------------------------------------------------

def _continuous_features(lam: np.ndarray) -> np.ndarray:
    """Nonzero pole magnitudes [rad/s] that set the default frequency range."""
    mag = np.abs(lam)
    big = mag.max() if mag.size else 1.0
    return mag[mag > 1e-9 * max(1.0, big)]


def _default_range(lam_c: np.ndarray) -> tuple[float, float]:
    f = _continuous_features(lam_c)
    if f.size == 0:
        return 1e-3, 1e3
    return float(f.min()) / _LOW_SPAN, float(f.max()) * 10.0


def _adapted(points_c: np.ndarray, lo: float, hi: float, t: np.ndarray) -> np.ndarray:
    """Points ``omega_d + t sigma`` around the lightly damped complex roots ``points_c``."""
    out = []
    for p in points_c:
        wd, sig = abs(p.imag), abs(p.real)
        if wd <= 0 or sig > 0.5 * wd:
            continue
        sig = max(sig, 1e-12 * wd)
        out.append(wd + t * sig)
    if not out:
        return np.zeros(0)
    x = np.concatenate(out)
    return x[(x > lo) & (x < hi)]


def _grid(lo: float, hi: float, roots_c: np.ndarray, per_decade: int = 100) -> np.ndarray:
    nb = max(32, int(math.ceil(per_decade * math.log10(hi / lo))) + 1)
    base = np.geomspace(lo, hi, nb)
    return np.unique(np.concatenate([base, _adapted(roots_c, lo, hi, _T_ADAPT)]))


def _illinois(f: Callable[[np.ndarray], np.ndarray], a: np.ndarray, b: np.ndarray,
              fa: np.ndarray, fb: np.ndarray, iters: int = 200) -> np.ndarray:
    """Vectorised Illinois regula falsi on brackets ``[a, b]`` with ``fa fb <= 0``."""
    a, b, fa, fb = (np.array(x, dtype=float) for x in (a, b, fa, fb))
    side = np.zeros(a.shape, int)
    done = (fa == 0) | (fb == 0)
    x = np.where(fa == 0, a, b)
    for _ in range(iters):
        act = ~done & (np.abs(b - a) > 4e-16 * np.maximum(np.abs(a), np.abs(b)))
        if not act.any():
            break
        xi = np.where(act, (a * fb - b * fa) / np.where(act, fb - fa, 1.0), x)
        bad = act & ~((xi > np.minimum(a, b)) & (xi < np.maximum(a, b)))
        xi = np.where(bad, 0.5 * (a + b), xi)
        fx = np.zeros_like(xi)
        fx[act] = f(xi[act])
        x = np.where(act, xi, x)
        zero = act & (fx == 0)
        done |= zero
        left = act & ~zero & (np.sign(fx) == np.sign(fa))
        right = act & ~zero & ~left
        # left: the root lies in [x, b]
        a = np.where(left, xi, a)
        fa = np.where(left, fx, fa)
        fb = np.where(left & (side == 1), 0.5 * fb, fb)
        b = np.where(right, xi, b)
        fb = np.where(right, fx, fb)
        fa = np.where(right & (side == -1), 0.5 * fa, fa)
        side = np.where(left, 1, np.where(right, -1, side))
    return np.where(done, x, 0.5 * (a + b))


def _pm_deg(phase_deg: np.ndarray) -> np.ndarray:
    """Phase margin 180 + arg L wrapped to (-180, 180] [deg]."""
    return 180.0 - np.mod(-np.asarray(phase_deg, dtype=float), 360.0)


def _phase_360(lv: np.ndarray) -> np.ndarray:
    """arg L in (-360, 0] [deg]."""
    ph = np.degrees(np.angle(lv))
    return np.where(ph > 0, ph - 360.0, ph)


def _delay_margin(pm_deg: np.ndarray, w: np.ndarray) -> np.ndarray:
    pm = np.radians(pm_deg)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(pm < 0, pm + 2 * np.pi, pm) / w


def _hidden_pairs(f: Callable[[np.ndarray], np.ndarray], grid: np.ndarray, fv: np.ndarray,
                  near: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Brackets of root pairs hidden between grid points.

    At every interior local minimum of ``|f|`` with no sign change around it (and ``near``
    true), a vectorised golden-section search for the minimum of ``sign(f) f`` over the two
    neighbouring intervals; where it dips through zero, the two brackets either side.
    """
    empty = np.zeros(0)
    if grid.size < 3:
        return empty, empty, empty, empty
    fm, f0, fp_ = fv[:-2], fv[1:-1], fv[2:]
    sg = np.sign(f0)
    with np.errstate(invalid="ignore"):
        cand = ((np.sign(fm) == sg) & (np.sign(fp_) == sg) & (sg != 0)
                & (sg * f0 <= sg * fm) & (sg * f0 <= sg * fp_) & near[1:-1]
                & np.isfinite(fm) & np.isfinite(fp_))
    k = np.nonzero(cand)[0] + 1
    if k.size == 0:
        return empty, empty, empty, empty
    sk = np.sign(fv[k])
    lo, hi = grid[k - 1].copy(), grid[k + 1].copy()
    r = 0.5 * (math.sqrt(5.0) - 1.0)
    x1, x2 = hi - r * (hi - lo), lo + r * (hi - lo)
    g1, g2 = sk * f(x1), sk * f(x2)
    for _ in range(60):
        left = g1 < g2                      # minimum in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        xn = np.where(left, hi - r * (hi - lo), lo + r * (hi - lo))
        gn = sk * f(xn)
        x1, x2, g1, g2 = (np.where(left, xn, x2), np.where(left, x1, xn),
                          np.where(left, gn, g2), np.where(left, g1, gn))
        if np.all((np.minimum(g1, g2) < 0) | (hi - lo < 1e-13 * hi)):
            break
    xm = np.where(g1 < g2, x1, x2)
    gm = np.minimum(g1, g2)
    dip = gm < 0
    xm, k, sk = xm[dip], k[dip], sk[dip]
    fx = sk * gm[dip]
    return (np.concatenate([grid[k - 1], xm]), np.concatenate([xm, grid[k + 1]]),
            np.concatenate([fv[k - 1], fx]), np.concatenate([fx, fv[k + 1]]))


def _find_crossings(ev: Callable[[np.ndarray], np.ndarray], grid: np.ndarray,
                    l0: complex | None, l_end: tuple[float, complex] | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Gain and phase crossings of ``ev`` (L at real frequencies) on ``grid``, refined.

    Returns (w_gain, L_gain, w_phase, L_phase); ``l0`` is L(0) (phase crossing at 0 if real
    negative), ``l_end`` an end point (omega, L) included likewise (the discrete Nyquist
    frequency).
    """
    lv = ev(grid)
    with np.errstate(divide="ignore", invalid="ignore"):
        fg = np.log(np.abs(lv))
        fp = lv.imag / np.abs(lv)

    def f_gain(w: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore"):
            return np.log(np.abs(ev(w)))

    def f_phase(w: np.ndarray) -> np.ndarray:
        v = ev(w)
        return v.imag / np.abs(v)

    ok = np.isfinite(fg[:-1]) & np.isfinite(fg[1:])
    i = np.nonzero(ok & (np.sign(fg[:-1]) * np.sign(fg[1:]) <= 0) & (fg[:-1] != fg[1:]))[0]
    i = i[fg[i] != 0] if i.size else i
    # exact grid zeros of fg counted once (kept by the bracket to their right)
    ga, gb, gfa, gfb = _hidden_pairs(f_gain, grid, fg, np.abs(fg) < 3.0)
    ga, gb = np.concatenate([grid[i], ga]), np.concatenate([grid[i + 1], gb])
    gfa, gfb = np.concatenate([fg[i], gfa]), np.concatenate([fg[i + 1], gfb])
    wg = _illinois(f_gain, ga, gb, gfa, gfb) if ga.size else np.zeros(0)
    okp = ok & np.isfinite(fp[:-1]) & np.isfinite(fp[1:])
    j = np.nonzero(okp & (np.sign(fp[:-1]) * np.sign(fp[1:]) <= 0) & (fp[:-1] != fp[1:])
                   & (lv.real[:-1] + lv.real[1:] < 0))[0]
    j = j[fp[j] != 0] if j.size else j
    pa, pb, pfa, pfb = _hidden_pairs(f_phase, grid, fp, lv.real < 0)
    pa, pb = np.concatenate([grid[j], pa]), np.concatenate([grid[j + 1], pb])
    pfa, pfb = np.concatenate([fp[j], pfa]), np.concatenate([fp[j + 1], pfb])
    wp = _illinois(f_phase, pa, pb, pfa, pfb) if pa.size else np.zeros(0)
    lg = ev(wg) if wg.size else np.zeros(0, complex)
    lp = ev(wp) if wp.size else np.zeros(0, complex)
    keep = (lp.real < 0) & (np.abs(lp.imag) <= 1e-7 * np.abs(lp)) & np.isfinite(lp)
    wp, lp = wp[keep], lp[keep]
    keep_g = np.isfinite(lg) & (np.abs(np.abs(lg) - 1.0) < 1e-7)
    wg, lg = wg[keep_g], lg[keep_g]
    if l0 is not None and np.isfinite(l0) and l0.real < 0:
        wp, lp = np.concatenate([[0.0], wp]), np.concatenate([[l0], lp])
    if l_end is not None and np.isfinite(l_end[1]) and l_end[1].real < 0:
        wp, lp = np.concatenate([wp, [l_end[0]]]), np.concatenate([lp, [l_end[1]]])
    return wg, lg, wp, lp


# --------------------------------------------------------------------------------------
# classification (vectorised over loops, shared by every entry point)
# --------------------------------------------------------------------------------------

def _classify(wg: np.ndarray, pmg: np.ndarray, dmg: np.ndarray, wp: np.ndarray,
              gdbp: np.ndarray, mode_w: np.ndarray, rigid_crossover: float | None,
              band: float) -> dict[str, np.ndarray]:
    """Sources and classified margins from NaN-padded crossing arrays (n_loops, k)."""

    def source(w: np.ndarray) -> np.ndarray:
        src = np.full(w.shape, _RIGID, dtype=np.int64)
        if mode_w.size:
            with np.errstate(divide="ignore", invalid="ignore"):
                dist = np.abs(np.log(w[..., None] / mode_w))
            dist = np.where(np.isfinite(dist), dist, np.inf)
            k = np.argmin(dist, axis=-1)
            inb = np.take_along_axis(dist, k[..., None], -1)[..., 0] <= math.log1p(band)
            src = np.where(inb, k, src)
        return src

    src_g, src_p = source(wg), source(wp)
    valid_g, valid_p = np.isfinite(wg), np.isfinite(wp)
    rig = valid_g & (src_g == _RIGID)
    nl = wg.shape[0]
    any_rig = rig.any(axis=1)
    if rigid_crossover is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            key = np.where(rig, np.abs(np.log(wg / rigid_crossover)), np.inf)
        ic = np.argmin(key, axis=1) if wg.shape[1] else np.zeros(nl, int)
    else:
        ic = np.argmax(np.where(rig, wg, -np.inf), axis=1) if wg.shape[1] else np.zeros(nl, int)
    rows = np.arange(nl)
    wc = np.where(any_rig, wg[rows, ic] if wg.shape[1] else np.nan, np.nan)
    pm = np.where(any_rig, pmg[rows, ic] if wg.shape[1] else np.nan, np.nan)
    with np.errstate(invalid="ignore"):
        src_g = np.where(rig & (wg < _DRIFT * wc[:, None]), _DRIFT_CODE, src_g)
    dm = np.where(valid_g, dmg, np.inf).min(axis=1) if wg.shape[1] else np.full(nl, np.inf)
    dm = np.where(np.isfinite(dm), dm, np.nan)
    body = valid_g & ((src_g == _RIGID) | (src_g == _DRIFT_CODE))
    dmr = np.where(body, dmg, np.inf).min(axis=1) if wg.shape[1] else np.full(nl, np.inf)
    dmr = np.where(np.isfinite(dmr), dmr, np.nan)
    rigp = valid_p & (src_p == _RIGID)
    has_c = np.isfinite(wc)[:, None]
    with np.errstate(invalid="ignore"):
        below = np.where(has_c, wp < wc[:, None], True)
        above = np.where(has_c, wp > wc[:, None], True)
        aero_sel = rigp & below & (gdbp > 0)
        rig_sel = rigp & above & (gdbp < 0)
    aero = np.where(aero_sel, gdbp, np.inf).min(axis=1) if wp.shape[1] else np.full(nl, np.inf)
    rgm = np.where(rig_sel, -gdbp, np.inf).min(axis=1) if wp.shape[1] else np.full(nl, np.inf)
    return {"gain_source": np.where(valid_g, src_g, _RIGID),
            "phase_source": np.where(valid_p, src_p, _RIGID),
            "crossover_omega": wc, "phase_margin": pm, "delay_margin": dm,
            "rigid_delay_margin": dmr,
            "aero_gain_margin": np.where(np.isfinite(aero), aero, np.nan),
            "rigid_gain_margin": np.where(np.isfinite(rgm), rgm, np.nan)}


# --------------------------------------------------------------------------------------
# stability: closed-loop poles (Pade) and the Nyquist count
# --------------------------------------------------------------------------------------

def _pade_ss(delay: float, order: int) -> tuple[np.ndarray, ...]:
    """State space of the [order/order] Pade approximant of e^(-s delay)."""
    k = np.arange(order + 1)
    fact = np.array([math.factorial(int(i)) for i in range(2 * order + 1)], dtype=float)
    coef = fact[2 * order - k] * fact[order] / (fact[2 * order] * fact[k] * fact[order - k])
    den = coef * delay**k                          # ascending powers of s
    num = coef * (-delay) ** k
    den_d, num_d = den[::-1] / den[-1], num[::-1] / den[-1]  # descending, monic
    n = order
    a = np.zeros((n, n))
    a[0, :] = -den_d[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    dd = num_d[0]
    c = (num_d[1:] - dd * den_d[1:])[None, :]
    return a, b, c, np.array([[dd]])


def _series(g: tuple[np.ndarray, ...], p: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """u -> g -> p."""
    a1, b1, c1, d1 = g
    a2, b2, c2, d2 = p
    n1, n2 = a1.shape[0], a2.shape[0]
    a = np.block([[a1, np.zeros((n1, n2))], [b2 @ c1, a2]])
    return a, np.vstack([b1, b2 @ d1]), np.hstack([d2 @ c1, c2]), d2 @ d1


def _closed_loop(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    den = 1.0 + d[0, 0]
    if den == 0:
        raise MarginsError("1 + D = 0: the closed loop is not proper")
    return np.linalg.eigvals(a - b @ c / den) if a.size else np.zeros(0, complex)


def _nyquist_count(f_contour: Callable[[np.ndarray], np.ndarray], grid: np.ndarray,
                   f_end: complex) -> int:
    """CCW winding of 1 + L about 0 over the whole contour, from its upper half ``grid``.

    ``f_contour(grid)`` is 1 + L on the contour; ``grid[0]`` is the real-axis point
    (omega = 0) and ``f_end`` the value beyond ``grid[-1]`` (omega -> infinity or the
    Nyquist frequency), also real.
    """
    w = np.asarray(grid, dtype=float)
    fv = f_contour(w)
    for _ in range(60):
        dphi = np.abs(np.angle(fv[1:] / fv[:-1]))
        bad = np.nonzero(~(dphi <= np.pi / 4))[0]
        bad = bad[(w[bad + 1] - w[bad]) > 1e-13 * np.maximum(w[bad + 1], 1e-300)]
        if bad.size == 0:
            break
        lo, hi = w[bad], w[bad + 1]
        mid = np.where(lo > 0, np.sqrt(lo * hi), 0.5 * (lo + hi))
        fm = f_contour(mid)
        w = np.insert(w, bad + 1, mid)
        fv = np.insert(fv, bad + 1, fm)
    else:
        raise MarginsError("Nyquist count unresolved: 1 + L passes through 0 on the contour")
    if not np.all(np.isfinite(fv)) or np.any(fv == 0):
        raise MarginsError("Nyquist count unresolved: 1 + L is 0 or infinite on the contour")
    total = float(np.sum(np.angle(fv[1:] / fv[:-1]))) + float(np.angle(f_end / fv[-1]))
    n = total / np.pi
    if abs(n - round(n)) > 0.05:
        raise MarginsError(f"Nyquist count unresolved: winding {n / 2:.3f} turns")
    return int(round(n))


# --------------------------------------------------------------------------------------
# the single-loop analysis (continuous and discrete)
# --------------------------------------------------------------------------------------

@dataclass
class _Setup:
    ev: Callable[[np.ndarray], np.ndarray]         # L at real omega on the axis/circle
    ev_c: Callable[[np.ndarray], np.ndarray]       # 1 + L on the Nyquist contour
    f_end_c: complex                               # 1 + L at the contour's far end
    grid: np.ndarray                               # crossing search grid
    nyq_grid: np.ndarray                           # Nyquist grid (starts at 0)
    l0: complex | None
    l_end: tuple[float, complex] | None
    roots_c: np.ndarray                            # poles/zeros, continuous-equivalent
    p_contour: int                                 # open-loop poles outside the contour
    z_contour: int                                 # closed-loop poles outside the contour
    n_ol: int
    n_cl: int
    marginal: int
    pade_order: int
    cl_poles: np.ndarray


def _zeros(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    n = a.shape[0]
    if n == 0:
        return np.zeros(0, complex)
    big = np.block([[a, b], [c, d]])
    e = np.zeros((n + 1, n + 1))
    e[:n, :n] = np.eye(n)
    with np.errstate(all="ignore"):
        z = sla.eigvals(big, e)
    return z[np.isfinite(z) & (np.abs(z) < 1e12)]


def _mode_peaks(ev: Callable[[np.ndarray], np.ndarray], modes: dict[str, float], band: float,
                roots_c: np.ndarray, w_max: float) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, wm in modes.items():
        lo, hi = wm / (1 + band), min(wm * (1 + band), w_max)
        if not hi > lo:
            out[name] = math.nan
            continue
        g = np.unique(np.concatenate([np.geomspace(lo, hi, 401),
                                      _adapted(roots_c, lo, hi, _T_ADAPT)]))
        with np.errstate(divide="ignore"):
            mag = np.log(np.abs(ev(g)))
        k = int(np.argmax(mag))
        best = float(mag[k])
        a, b = g[max(k - 1, 0)], g[min(k + 1, g.size - 1)]
        if b > a:
            res = minimize_scalar(lambda x: -float(np.log(np.abs(ev(np.array([x]))[0]))),
                                  bounds=(a, b), method="bounded",
                                  options={"xatol": 1e-12 * b, "maxiter": 200})
            best = max(best, -float(res.fun))
        out[name] = 20.0 / math.log(10.0) * best
    return out


def _disk(ev: Callable[[np.ndarray], np.ndarray], grid: np.ndarray, l_inf: complex,
          ) -> tuple[float, float]:
    """max over the grid (refined) of |(1 - L) / (2 (1 + L))| and its frequency."""

    def g(w: np.ndarray) -> np.ndarray:
        v = ev(w)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.abs((1 - v) / (2 * (1 + v)))
        return np.where(np.isfinite(r), r, np.where(np.isinf(v), 0.5, np.inf))

    vals = g(grid)
    k = int(np.argmax(vals))
    best, w_best = float(vals[k]), float(grid[k])
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    if b > a and np.isfinite(best):
        res = minimize_scalar(lambda x: -float(g(np.array([x]))[0]), bounds=(a, b),
                              method="bounded", options={"xatol": 1e-12 * b, "maxiter": 200})
        if -res.fun > best:
            best, w_best = -float(res.fun), float(res.x)
    tail = abs((1 - l_inf) / (2 * (1 + l_inf)))
    if tail > best:
        best, w_best = tail, math.inf
    return best, w_best


def _subdivide(grid: np.ndarray, k: int) -> np.ndarray:
    """``grid`` with ``k - 1`` points inserted in every interval (geometric where > 0)."""
    w = np.asarray(grid, dtype=float)
    t = np.linspace(0.0, 1.0, k + 1)[1:-1]
    lo, hi = w[:-1, None], w[1:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        geo = lo * (hi / lo) ** t
    mid = np.where(lo > 0, geo, lo + (hi - lo) * t)
    return np.unique(np.concatenate([w, mid.ravel()]))


def _report(s: _Setup, modes: dict[str, float] | None, rigid_crossover: float | None,
            band: float, delay_s: float) -> MarginReport:
    reasons: dict[str, str] = {}
    wg, lg, wp, lp = _find_crossings(s.ev, s.grid, s.l0, s.l_end)
    nyq = _nyquist_count(s.ev_c, s.nyq_grid, s.f_end_c)

    def agree(n: int) -> bool:
        # a marginal closed-loop pole (|Re| <= tol) lies on either side of the contour:
        # the Nyquist count may include it or not
        return s.z_contour <= s.p_contour - n <= s.z_contour + s.marginal

    if not agree(nyq):
        # a whole small loop of 1 + L between two grid points leaves both ends with the
        # same phase: count again with every interval cut in eight before calling it a
        # disagreement
        nyq = _nyquist_count(s.ev_c, _subdivide(s.nyq_grid, 8), s.f_end_c)
        reasons["nyquist"] = "counted on a grid eight times as fine (the first grid missed "\
            "an encirclement)"
    if not agree(nyq):
        raise MarginsError(
            f"closed-loop poles give {s.z_contour} unstable, the Nyquist count gives "
            f"Z = P - N = {s.p_contour} - {nyq} = {s.p_contour - nyq}")
    modes = dict(modes or {})
    mode_w = np.array(list(modes.values()), dtype=float)
    ph_g, ph_p = _phase_360(lg), _phase_360(lp)
    pm_g = _pm_deg(ph_g)
    dm_g = _delay_margin(pm_g, wg)
    with np.errstate(divide="ignore"):
        gdb_g, gdb_p = 20 * np.log10(np.abs(lg)), 20 * np.log10(np.abs(lp))
    cls = _classify(wg[None], pm_g[None], dm_g[None], wp[None], gdb_p[None], mode_w,
                    rigid_crossover, band)
    names = list(modes)

    def name(code: int) -> str:
        return "rigid" if code == _RIGID else "drift" if code == _DRIFT_CODE else names[code]

    crossings = [Crossing("gain", float(w), float(g), float(p), float(m), float(d),
                          name(int(c)))
                 for w, g, p, m, d, c in zip(wg, gdb_g, ph_g, pm_g, dm_g,
                                             cls["gain_source"][0], strict=True)]
    crossings += [Crossing("phase", float(w), float(g), float(p), float(-g), math.nan,
                           name(int(c)))
                  for w, g, p, c in zip(wp, gdb_p, ph_p, cls["phase_source"][0], strict=True)]
    crossings.sort(key=lambda x: (x.omega, x.kind))
    wc = float(cls["crossover_omega"][0])
    if not np.isfinite(wc):
        reasons["phase_margin"] = "no rigid-band gain crossing (|L| = 1 outside every mode band)"
        reasons["crossover_omega"] = reasons["phase_margin"]
    aero, rgm = float(cls["aero_gain_margin"][0]), float(cls["rigid_gain_margin"][0])
    if not np.isfinite(aero):
        reasons["aero_gain_margin"] = ("no rigid-band phase crossing with |L| > 1 below the "
                                       "rigid crossover (aerodynamically stable or no crossing)")
    if not np.isfinite(rgm):
        reasons["rigid_gain_margin"] = ("no rigid-band phase crossing with |L| < 1 above the "
                                        "rigid crossover")
    dm = float(cls["delay_margin"][0])
    if not np.isfinite(dm):
        reasons["delay_margin"] = "no gain crossing: |L| never equals 1 in the frequency range"
    dmr = float(cls["rigid_delay_margin"][0])
    if not np.isfinite(dmr):
        reasons["rigid_delay_margin"] = "no rigid-band or drift gain crossing"
    peaks = _mode_peaks(s.ev, modes, band, s.roots_c, float(s.grid[-1]) * 1.5)
    mpm: dict[str, float] = {}
    for k, nm in enumerate(names):
        # every gain crossing in the mode's band (the band its peak is taken over), also one
        # that lies nearer to a neighbouring mode (two tanks' slosh share one resonance band)
        sel = [abs(c.margin) for c in crossings if c.kind == "gain"
               and abs(math.log(c.omega / modes[nm])) <= math.log1p(band)]
        mpm[nm] = min(sel) if sel else math.nan
        if not sel:
            reasons[f"mode_phase_margin_deg:{nm}"] = "no gain crossing in band: gain-stabilised"
        del k
    stable = s.n_cl == 0
    if s.marginal:
        reasons["stable"] = f"{s.marginal} closed-loop pole(s) on the stability boundary"
    if stable:
        dgrid = s.nyq_grid[1:] if s.nyq_grid[0] == 0 and s.l0 is None else s.nyq_grid
        l_inf = s.f_end_c - 1.0
        peak, _ = _disk(s.ev, dgrid, l_inf if delay_s == 0 else 0.0)
        alpha = 1.0 / peak if peak > 0 else math.inf
        dgm = 20 * math.log10((1 + alpha / 2) / (1 - alpha / 2)) if alpha < 2 else math.inf
        dpm = math.degrees(2 * math.atan(alpha / 2))
    else:
        alpha = dgm = dpm = 0.0
        reasons["disk_margin"] = "closed loop unstable"
    return MarginReport(
        crossings=crossings, aero_gain_margin=aero, rigid_gain_margin=rgm,
        phase_margin=float(cls["phase_margin"][0]), delay_margin=dm, disk_margin=alpha,
        disk_gain_margin_db=dgm, disk_phase_margin_deg=dpm, crossover_omega=wc,
        stable=stable, n_unstable_closed_loop=s.n_cl, n_unstable_open_loop=s.n_ol,
        nyquist_encirclements=nyq, mode_peak_gain_db=peaks, mode_phase_margin_deg=mpm,
        reasons=reasons, pade_order=s.pade_order, closed_loop_poles=s.cl_poles,
        rigid_delay_margin=dmr)


def _tol(lam: np.ndarray) -> float:
    return 1e-9 * max(1.0, float(np.abs(lam).max()) if lam.size else 1.0)


def loop_margins(loop: Any, delay: float = 0.0, *, modes: dict[str, float] | None = None,
                 rigid_crossover: float | None = None, band: float = 0.25,
                 omega_range: tuple[float, float] | None = None) -> MarginReport:
    """Every crossing, the classified margins and the checked stability of a continuous loop.

    Parameters
    ----------
    loop : control.StateSpace, control.TransferFunction or tuple
        SISO loop ``C (sI - A)^-1 B + D`` (or ``(A, B, C, D)``), negative feedback.
    delay : float
        Pure delay in series [s].
    modes : dict[str, float], optional
        Flexible/slosh mode names and natural frequencies [rad/s] for the classification.
    rigid_crossover : float, optional
        Expected rigid-body crossover [rad/s]; default the highest rigid-band gain crossing.
    band : float
        Relative half-width of a mode band (factor ``1 + band``).
    omega_range : tuple[float, float], optional
        Search range [rad/s]; default ``[min |pole| / 10, 10 max |pole|]``.

    Returns
    -------
    MarginReport
        See the module docstring for every field.

    Raises
    ------
    MarginsError
        When the closed-loop pole count and the Nyquist count disagree.
    """
    a, b, c, d, dt = _abcd(loop)
    if dt:
        raise ValueError("loop_margins takes a continuous loop; use discrete_loop_margins")
    if delay < 0 or not math.isfinite(delay):
        raise ValueError(f"delay must be finite and >= 0, got {delay}")
    hs = _Hess(a, b, c, d)
    lam = np.linalg.eigvals(a) if a.size else np.zeros(0, complex)
    zer = _zeros(a, b, c, d)
    roots = np.concatenate([lam, zer])
    tol = _tol(lam)
    lo, hi = omega_range if omega_range is not None else _default_range(lam)
    on_axis = np.abs(lam.real) <= tol
    eps = 10 * tol if on_axis.any() else 0.0

    def ev(w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, dtype=float)
        return hs(1j * w) * np.exp(-1j * w * delay)

    def ev_c(w: np.ndarray) -> np.ndarray:
        s = eps + 1j * np.asarray(w, dtype=float)
        return 1.0 + hs(s) * np.exp(-s * delay)

    l0: complex | None = None
    if not on_axis.any() or not (np.abs(lam) <= tol).any():
        with np.errstate(all="ignore"):
            v = complex(hs(np.zeros(1))[0])
        l0 = complex(v.real, 0.0) if np.isfinite(v) else None
    n_int = int((np.abs(lam) <= tol).sum())
    if omega_range is None and n_int:
        # integrators: extend down to where |L| > 1 (|L| ~ w^-n_int below every pole)
        m = abs(ev(np.array([lo]))[0])
        if m < 1:
            lo = lo * m ** (1.0 / n_int) / 10.0
    grid = _grid(lo, hi, roots)
    # closed-loop poles (Pade for the delay) and the Nyquist grid
    if delay > 0:
        # start where the Pade phase is good over the band with loop gain: the (n, n)
        # approximant's phase error is small while omega delay < n, so from the highest
        # frequency with |L| > 0.01 (-40 dB) up
        with np.errstate(all="ignore"):
            mag = np.abs(ev(grid))
        live = grid[np.isfinite(mag) & (mag > 0.01)]
        w_live = float(live.max()) if live.size else 0.0
        first = int(min(20, max(1, math.ceil(0.5 * w_live * delay) + 1)))
        counts: list[int] = []
        order, cl = 0, np.zeros(0, complex)
        for order in range(first, 31):
            g = _series((a, b, c, d), _pade_ss(delay, order))
            cl = _closed_loop(*g)
            counts.append(int((cl.real > eps if eps else cl.real > tol).sum()))
            if len(counts) >= 3 and counts[-1] == counts[-2] == counts[-3]:
                break
        else:
            raise MarginsError(f"Pade closed-loop count did not settle by order 30: {counts}")
    else:
        order, cl = 0, _closed_loop(a, b, c, d)
    n_cl = int((cl.real > tol).sum())
    marginal = int((np.abs(cl.real) <= tol).sum())
    z_c = int((cl.real > eps).sum()) if eps else n_cl
    p_c = int((lam.real > eps).sum()) if eps else int((lam.real > tol).sum())
    shifted = roots - eps
    top = max(hi, float(np.abs(roots).max()) if roots.size else hi) * 1e3
    if delay > 0:
        top = max(top, 1e3 / delay)
    bottom = min(lo, eps if eps else lo) / 1e3
    nyq_grid = np.concatenate([[0.0], _grid(bottom, top, shifted, per_decade=20)])
    setup = _Setup(ev=ev, ev_c=ev_c, f_end_c=complex(1.0 + hs.d if delay == 0 else 1.0),
                   grid=grid, nyq_grid=nyq_grid, l0=l0, l_end=None, roots_c=roots,
                   p_contour=p_c, z_contour=z_c, n_ol=int((lam.real > tol).sum()), n_cl=n_cl,
                   marginal=marginal, pade_order=order, cl_poles=cl)
    return _report(setup, modes, rigid_crossover, band, delay)


def discrete_loop_margins(loop_d: Any, dt: float, *, modes: dict[str, float] | None = None,
                          rigid_crossover: float | None = None,
                          band: float = 0.25) -> MarginReport:
    """Margins of a sampled loop ``L(z) = C (zI - A)^-1 B + D``, ``z = e^(j omega dt)``.

    Parameters
    ----------
    loop_d : control.StateSpace or tuple
        Discrete SISO loop (``dt > 0``) or ``(A, B, C, D)``, negative feedback.
    dt : float
        Sample period [s]; frequencies run over (0, pi / dt) [rad/s].
    modes, rigid_crossover, band
        As for :func:`loop_margins`.

    Returns
    -------
    MarginReport
        As :func:`loop_margins`; delay margins in seconds (``PM_rad / omega``, not in
        samples), phase crossings at 0 and at the Nyquist frequency ``pi / dt`` included when
        ``L`` is real negative there.  Stability from the closed-loop eigenvalues (outside the
        unit circle: unstable), cross-checked by the Nyquist count on the unit circle.
    """
    a, b, c, d, dt_sys = _abcd(loop_d)
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    if dt_sys and dt_sys is not True and abs(dt_sys - dt) > 1e-12 * dt:
        raise ValueError(f"loop sample time {dt_sys} differs from dt = {dt}")
    hs = _Hess(a, b, c, d)
    p = np.linalg.eigvals(a) if a.size else np.zeros(0, complex)
    zer = _zeros(a, b, c, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        roots = np.concatenate([np.log(p.astype(complex)), np.log(zer.astype(complex))]) / dt
    roots = roots[np.isfinite(roots)]
    tol = 1e-9 * max(1.0, float(np.abs(p).max()) if p.size else 1.0)
    on_circle = np.abs(np.abs(p) - 1.0) <= tol
    r = 1.0 + 10 * tol if on_circle.any() else 1.0
    w_ny = math.pi / dt
    feats = _continuous_features(np.log(p[p != 0].astype(complex)) / dt) if p.size else p
    lo = float(feats.min()) / 10 if feats.size else w_ny / 1e4
    lo = min(lo, w_ny / 1e4)

    def ev(w: np.ndarray) -> np.ndarray:
        return hs(np.exp(1j * np.asarray(w, dtype=float) * dt))

    def ev_c(w: np.ndarray) -> np.ndarray:
        return 1.0 + hs(r * np.exp(1j * np.asarray(w, dtype=float) * dt))

    grid = _grid(lo, w_ny, roots)
    grid = grid[grid < w_ny]
    with np.errstate(all="ignore"):
        v0 = complex(hs(np.ones(1))[0]) if not (np.abs(p - 1) <= tol).any() else None
        ve = complex(hs(-np.ones(1))[0]) if not (np.abs(p + 1) <= tol).any() else None
    l0 = complex(v0.real, 0) if v0 is not None and np.isfinite(v0) else None
    l_end = (w_ny, complex(ve.real, 0)) if ve is not None and np.isfinite(ve) else None
    cl = _closed_loop(a, b, c, d)
    mag = np.abs(cl)
    n_cl = int((mag > 1 + tol).sum())
    nyq_grid = np.concatenate([[0.0], grid, [w_ny]])
    f_end = complex(ev_c(np.array([w_ny]))[0].real)
    setup = _Setup(ev=ev, ev_c=lambda w: ev_c(w), f_end_c=f_end, grid=grid,
                   nyq_grid=nyq_grid, l0=l0, l_end=l_end, roots_c=roots,
                   p_contour=int((np.abs(p) > r).sum()), z_contour=int((mag > r).sum()),
                   n_ol=int((np.abs(p) > 1 + tol).sum()), n_cl=n_cl,
                   marginal=int((np.abs(mag - 1) <= tol).sum()), pade_order=0, cl_poles=cl)
    return _report(setup, modes, rigid_crossover, band, 0.0)


# --------------------------------------------------------------------------------------
# batch: eigen-decomposition and a compiled crossing kernel
# --------------------------------------------------------------------------------------

@njit(cache=True, nogil=True)
def _eval1(lam, res, d, tau, w):  # pragma: no cover - compiled
    """L(jw) and d log L / dw from the poles with Im >= 0 (conjugate pairs in real form)."""
    g_re, g_im = d, 0.0
    p_re, p_im = 0.0, 0.0                      # dG/ds
    w2 = w * w
    for k in range(lam.shape[0]):
        al, be = lam[k].real, lam[k].imag
        x, y = res[k].real, res[k].imag
        if be > 0.0:
            # (2x s - 2 Re(r conj(lam))) / (s^2 - 2 al s + |lam|^2) at s = jw
            n_re, n_im = -2.0 * (x * al + y * be), 2.0 * x * w
            q_re, q_im = al * al + be * be - w2, -2.0 * al * w
        elif be == 0.0:
            # x / (s - al) = x (-al - jw) / (al^2 + w^2)
            n_re, n_im = x, 0.0
            q_re, q_im = -al, w
        else:
            continue
        iq = 1.0 / (q_re * q_re + q_im * q_im)
        iq_re, iq_im = q_re * iq, -q_im * iq
        t_re = n_re * iq_re - n_im * iq_im
        t_im = n_re * iq_im + n_im * iq_re
        g_re += t_re
        g_im += t_im
        if be > 0.0:
            # d/ds: (2x - term (2s - 2 al)) / Q
            u_re = 2.0 * x - (t_re * (-2.0 * al) - t_im * (2.0 * w))
            u_im = -(t_re * (2.0 * w) + t_im * (-2.0 * al))
        else:
            # -term / (s - al)
            u_re, u_im = -t_re, -t_im
        p_re += u_re * iq_re - u_im * iq_im
        p_im += u_re * iq_im + u_im * iq_re
    g = complex(g_re, g_im)
    gp = complex(p_re, p_im)
    lv = g if tau == 0.0 else g * complex(math.cos(w * tau), -math.sin(w * tau))
    dlog = 1j * gp / g - 1j * tau
    return lv, dlog


@njit(cache=True, nogil=True)
def _fvals(lv, dlog, which):  # pragma: no cover - compiled
    """f and df/dw: which 0 -> log|L|, 1 -> Im L / |L| (sin arg L)."""
    m = abs(lv)
    if which == 0:
        return math.log(m) if m > 0 else -1e300, dlog.real
    return lv.imag / m, (lv.real / m) * dlog.imag


@njit(cache=True, nogil=True)
def _refine(lam, res, d, tau, a, b, fa, fb, which):  # pragma: no cover - compiled
    """Safeguarded Newton on a bracket [a, b] with fa fb < 0."""
    x = a - fa * (b - a) / (fb - fa)
    if not (x > a and x < b):
        x = 0.5 * (a + b)
    for _ in range(100):
        lv, dl = _eval1(lam, res, d, tau, x)
        f, fd = _fvals(lv, dl, which)
        if f == 0.0:
            return x
        if (f > 0) == (fa > 0):
            a, fa = x, f
        else:
            b, fb = x, f
        xn = x - f / fd if fd != 0.0 else 0.5 * (a + b)
        if not (xn > a and xn < b):
            xn = 0.5 * (a + b)
        if abs(xn - x) <= 1e-15 * abs(x) or b - a <= 4e-16 * b:
            return xn
        x = xn
    return x


@njit(cache=True, nogil=True)
def _batch_kernel(lam, res, d, tau, lo, hi, tb, nbase, maxc):  # pragma: no cover - compiled
    nl, n = lam.shape
    wg = np.full((nl, maxc), np.nan)
    lg = np.full((nl, maxc), np.nan + 0j)
    wp = np.full((nl, maxc), np.nan)
    lp = np.full((nl, maxc), np.nan + 0j)
    ng = np.zeros(nl, np.int64)
    npc = np.zeros(nl, np.int64)
    overflow = np.zeros(nl, np.bool_)
    stack_a = np.empty(64)
    stack_b = np.empty(64)
    for il in range(nl):
        lm, rs, dd, tt = lam[il], res[il], d[il], tau[il]
        # grid: log-spaced base plus points around lightly damped poles
        lg0, lg1 = math.log(lo[il]), math.log(hi[il])
        cnt = nbase
        for k in range(n):
            if lm[k].imag > 0 and -lm[k].real <= 0.5 * lm[k].imag:
                cnt += tb.shape[0]
        grid = np.empty(cnt)
        for i in range(nbase):
            grid[i] = math.exp(lg0 + (lg1 - lg0) * i / (nbase - 1))
        j = nbase
        for k in range(n):
            if lm[k].imag > 0 and -lm[k].real <= 0.5 * lm[k].imag:
                sig = max(abs(lm[k].real), 1e-12 * lm[k].imag)
                for t in tb:
                    x = lm[k].imag + t * sig
                    grid[j] = min(max(x, lo[il]), hi[il])
                    j += 1
        grid = np.unique(grid)
        m = grid.shape[0]
        lv = np.empty(m, np.complex128)
        dl = np.empty(m, np.complex128)
        for i in range(m):
            lv[i], dl[i] = _eval1(lm, rs, dd, tt, grid[i])
        # DC phase crossing
        l0 = dd + 0j
        sing = False
        for k in range(n):
            if abs(lm[k]) <= 1e-9 * max(1.0, abs(lm[k])):
                sing = True
            else:
                l0 += rs[k] / (-lm[k])
        if not sing and l0.real < 0:
            wp[il, 0] = 0.0
            lp[il, 0] = l0.real + 0j
            npc[il] = 1
        for which in range(2):
            for i in range(m - 1):
                stack_a[0], stack_b[0] = grid[i], grid[i + 1]
                top = 1
                fa_i, da_i = _fvals(lv[i], dl[i], which)
                fb_i, db_i = _fvals(lv[i + 1], dl[i + 1], which)
                first = True
                while top > 0:
                    top -= 1
                    a, b = stack_a[top], stack_b[top]
                    if first:
                        fa, da, fb, db = fa_i, da_i, fb_i, db_i
                        first = False
                    else:
                        la, dla = _eval1(lm, rs, dd, tt, a)
                        lb, dlb = _eval1(lm, rs, dd, tt, b)
                        fa, da = _fvals(la, dla, which)
                        fb, db = _fvals(lb, dlb, which)
                    if fb == 0.0:
                        continue                  # counted by the next interval as fa == 0
                    if (fa > 0) != (fb > 0) or fa == 0.0:
                        if fa == 0.0:
                            x = a
                        else:
                            x = _refine(lm, rs, dd, tt, a, b, fa, fb, which)
                        lx, _ = _eval1(lm, rs, dd, tt, x)
                        if which == 0:
                            if abs(abs(lx) - 1.0) < 1e-7:
                                if ng[il] < maxc:
                                    wg[il, ng[il]] = x
                                    lg[il, ng[il]] = lx
                                    ng[il] += 1
                                else:
                                    overflow[il] = True
                        else:
                            if lx.real < 0 and abs(lx.imag) <= 1e-7 * abs(lx):
                                if npc[il] < maxc:
                                    wp[il, npc[il]] = x
                                    lp[il, npc[il]] = lx
                                    npc[il] += 1
                                else:
                                    overflow[il] = True
                        continue
                    # same sign: do the end slopes point to a hidden pair of roots?
                    sgn = 1.0 if fa > 0 else -1.0
                    if sgn * da < 0 and sgn * db > 0 and top < 62 and b - a > 1e-10 * b:
                        xs = (fb - fa + da * a - db * b) / (da - db)
                        ys = fa + da * (xs - a)
                        if sgn * ys < 0:
                            mid = 0.5 * (a + b)
                            stack_a[top], stack_b[top] = mid, b
                            stack_a[top + 1], stack_b[top + 1] = a, mid
                            top += 2
    return wg, lg, ng, wp, lp, npc, overflow


def batch_margins(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                  delay: float | np.ndarray = 0.0,
                  omega: tuple[float, float] | np.ndarray | None = None,
                  *, modes: dict[str, float] | None = None,
                  rigid_crossover: float | None = None, band: float = 0.25,
                  max_crossings: int = 64, mode_omega: np.ndarray | None = None,
                  mode_peaks: bool = False, workers: int | None = None
                  ) -> dict[str, np.ndarray]:
    """Crossings and classified margins of many same-size SISO loops at once.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        Stacks (n_loops, n, n), (n_loops, n, 1), (n_loops, 1, n), (n_loops, 1, 1).
    delay : float or numpy.ndarray
        Pure delay [s], scalar or per loop (n_loops,).
    omega : tuple[float, float] or numpy.ndarray, optional
        Search range [rad/s] for every loop, or one per loop (n_loops, 2); default per loop
        ``[min |pole| / 10, 10 max |pole|]`` as :func:`loop_margins`.
    modes, rigid_crossover, band
        Classification as for :func:`loop_margins`.
    max_crossings : int
        Padding width of the crossing arrays.
    workers : int, optional
        Threads sharing the loops (default: the machine's cores; 1: serial).  The
        eigen-decompositions and the compiled kernel release the GIL; the result does not
        depend on the number of threads.
    mode_omega : numpy.ndarray, optional
        Per-loop mode frequencies (n_loops, len(modes)) [rad/s] replacing the values of
        ``modes`` (dispersed loops whose modes sit at different frequencies).
    mode_peaks : bool
        Also return ``mode_peak_gain_db`` (n_loops, n_modes): max ``20 log10 |L|`` over each
        mode's band ``[w / (1 + band), w (1 + band)]`` (capped at 1.5 x the range's top, as
        :func:`loop_margins`) on 48 log-spaced points plus ``omega_d + t sigma`` around every
        lightly damped pole in the band (the resonance peak itself at ``t = 0``), then three
        zooms (41 points over +-1 %, each next 20 times narrower) around the best point; NaN
        where the band is empty.

    Returns
    -------
    dict[str, numpy.ndarray]
        ``n_gain``, ``n_phase`` (n_loops,) counts; NaN-padded (n_loops, max_crossings):
        ``wc`` [rad/s], ``pm`` [deg], ``dm`` [s], ``gain_phase_deg`` of the gain crossings,
        ``w180`` [rad/s], ``gm`` [dB] (= -20 log10 |L|), ``phase_gain_db`` of the phase
        crossings, ``gain_source`` / ``phase_source`` (-1 rigid, -2 drift, k >= 0 the k-th
        entry of ``modes``); per loop the classified ``aero_gain_margin``,
        ``rigid_gain_margin`` [dB], ``phase_margin`` [deg], ``delay_margin`` [s] (every
        gain crossing), ``rigid_delay_margin`` [s] (rigid-band and drift crossings),
        ``crossover_omega`` [rad/s].  Crossings are sorted by frequency.

    Notes
    -----
    One batched eigen-decomposition, residues ``(C V)_k (V^-1 B)_k``, and a compiled kernel
    that scans a log grid with points added around every lightly damped pole, subdivides
    intervals whose end slopes hint at a hidden pair of roots and refines every crossing by
    safeguarded Newton with the analytic derivative.  No stability verdict (use
    :func:`loop_margins` per loop).
    """
    a = np.asarray(A, dtype=float)
    b = np.asarray(B, dtype=float)
    c = np.asarray(C, dtype=float)
    d = np.asarray(D, dtype=float).reshape(a.shape[0])
    nl = a.shape[0]
    tau = np.broadcast_to(np.asarray(delay, dtype=float), (nl,)).copy()
    om = None if omega is None else np.broadcast_to(
        np.asarray(omega, dtype=float), (nl, 2))

    def core(k: slice) -> tuple[np.ndarray, ...]:
        """Eigen-decomposition and compiled scan of the loops ``k`` (both release the GIL)."""
        lam, vec = np.linalg.eig(a[k])
        lam = lam.astype(complex)
        vec = vec.astype(complex)
        wb = np.linalg.solve(vec, b[k].astype(complex))[..., 0]
        cv = (c[k].astype(complex) @ vec)[:, 0, :]
        res = cv * wb
        if om is not None:
            lo, hi = om[k, 0].copy(), om[k, 1].copy()
        else:
            mag = np.abs(lam)
            big = np.maximum(mag.max(axis=1, initial=0.0), 1.0)
            nz = mag > 1e-9 * big[:, None]
            lo = np.where(nz, mag, np.inf).min(axis=1) / _LOW_SPAN
            hi = np.where(nz, mag, 0.0).max(axis=1) * 10
            none = ~nz.any(axis=1)
            lo[none], hi[none] = 1e-3, 1e3
        return (*_batch_kernel(lam, res, d[k], tau[k], lo, hi, _T_BATCH, _N_BASE_BATCH,
                               max_crossings), lam, res, hi)

    n_workers = max(1, min(int(workers or os.cpu_count() or 1), nl // 64 or 1))
    if n_workers == 1:
        parts = [core(slice(0, nl))]
    else:
        edges = np.linspace(0, nl, n_workers + 1).astype(int)
        with ThreadPoolExecutor(n_workers) as pool:
            parts = list(pool.map(core, [slice(int(i), int(j)) for i, j in
                                         zip(edges[:-1], edges[1:], strict=True)]))
    wg, lg, ng, wp, lp, npc, over, lam, res, hi = (np.concatenate([p[i] for p in parts])
                                                   for i in range(10))
    if over.any():
        raise MarginsError(f"more than {max_crossings} crossings in loop(s) "
                           f"{np.nonzero(over)[0][:5].tolist()}: raise max_crossings")
    width = max(int(ng.max(initial=0)), int(npc.max(initial=0)), 1)
    wg, lg, wp, lp = wg[:, :width], lg[:, :width], wp[:, :width], lp[:, :width]
    og = np.argsort(np.where(np.isfinite(wg), wg, np.inf), axis=1)
    op = np.argsort(np.where(np.isfinite(wp), wp, np.inf), axis=1)
    wg, lg = np.take_along_axis(wg, og, 1), np.take_along_axis(lg, og, 1)
    wp, lp = np.take_along_axis(wp, op, 1), np.take_along_axis(lp, op, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ph_g = _phase_360(lg)
        pm = _pm_deg(ph_g)
        dm = _delay_margin(pm, wg)
        gdb_p = 20 * np.log10(np.abs(lp))
        gdb_g = 20 * np.log10(np.abs(lg))
        if mode_omega is not None:
            mode_w = np.asarray(mode_omega, dtype=float).reshape(nl, 1, -1)
        else:
            mode_w = np.array(list((modes or {}).values()), dtype=float)
        cls = _classify(wg, pm, dm, wp, gdb_p, mode_w, rigid_crossover, band)
    out = {"n_gain": ng, "n_phase": npc, "wc": wg, "pm": pm, "dm": dm,
           "gain_phase_deg": ph_g, "gain_gain_db": gdb_g, "w180": wp, "gm": -gdb_p,
           "phase_gain_db": gdb_p, "phase_phase_deg": _phase_360(lp), **cls}
    if mode_peaks:
        mw = np.broadcast_to(mode_w.reshape(nl if mode_w.ndim == 3 else 1, -1),
                             (nl, mode_w.shape[-1] if mode_w.size else 0))
        out["mode_peak_gain_db"] = _batch_mode_peaks(lam, res, d, mw, band, 1.5 * hi)
    return out


def _batch_mode_peaks(lam: np.ndarray, res: np.ndarray, d: np.ndarray, mode_w: np.ndarray,
                      band: float, top: np.ndarray) -> np.ndarray:
    """Peak ``20 log10 |L|`` in every mode's band from the modal sum (n_loops, n_modes)."""
    nl, nm = mode_w.shape
    out = np.full((nl, nm), np.nan)
    if nm == 0:
        return out
    frac = np.geomspace(1.0 / (1.0 + band), 1.0 + band, 48)
    base = (mode_w[:, :, None] * frac).reshape(nl, -1)              # (nl, nm * 64)
    wd, sig = np.abs(lam.imag), np.abs(lam.real)
    light = (wd > 0) & (sig <= 0.5 * wd)
    adapt = np.where(light[..., None], wd[..., None] + _T_BATCH * np.maximum(
        sig, 1e-12 * wd)[..., None], np.nan).reshape(nl, -1)        # (nl, n * 13)
    w = np.concatenate([base, adapt], axis=1)

    def mag_db(x: np.ndarray) -> np.ndarray:
        val = d[:, None] + (res[:, None, :] / (1j * np.nan_to_num(x)[..., None]
                                                - lam[:, None, :])).sum(axis=2)
        return np.asarray(20 * np.log10(np.abs(val)))

    rows = np.arange(nl)
    zoom = np.linspace(-1.0, 1.0, 41)
    with np.errstate(invalid="ignore", divide="ignore"):
        mag = mag_db(w)
        for j in range(nm):
            lo, hi = mode_w[:, j] / (1 + band), np.minimum(mode_w[:, j] * (1 + band), top)
            inb = np.isfinite(w) & (w >= lo[:, None]) & (w <= hi[:, None])
            sel = np.where(inb, mag, -np.inf)
            k = np.argmax(sel, axis=1)
            pk, wk = sel[rows, k], w[rows, k]
            # zoom in three times around the best point (1 %, then 1/20 of the step)
            half = 0.01 * wk
            for _ in range(3):
                x = wk[:, None] + half[:, None] * zoom
                x = np.where((x >= lo[:, None]) & (x <= hi[:, None]), x, np.nan)
                m = np.where(np.isfinite(x), mag_db(x), -np.inf)
                kk = np.argmax(m, axis=1)
                better = m[rows, kk] > pk
                pk = np.where(better, m[rows, kk], pk)
                wk = np.where(better, x[rows, kk], wk)
                half = half / 20.0
            out[:, j] = np.where((hi > lo) & np.isfinite(pk), pk, np.nan)
    return out


def batch_unstable(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                   delay: float | np.ndarray, order: int) -> np.ndarray:
    """Unstable closed-loop poles (``Re > 1e-9 max(1, |lambda|)``) of many same-size loops,
    the delay by its [order/order] Pade approximant in series (as :func:`loop_margins`,
    but at one given order: the caller chooses it for its band; see ``pade_order``)."""
    a = np.asarray(A, dtype=float)
    nl, n = a.shape[0], a.shape[1]
    tau = np.broadcast_to(np.asarray(delay, dtype=float), (nl,))
    b, c = np.asarray(B, dtype=float), np.asarray(C, dtype=float)
    d0 = np.asarray(D, dtype=float).reshape(nl)
    m = max(int(order), 0)
    # the Pade blocks of each distinct delay (a unit gain with stable dummy states if 0)
    ap_, bp_, cp_, dp_ = (np.zeros((nl, m, m)), np.zeros((nl, m, 1)), np.zeros((nl, 1, m)),
                          np.ones(nl))
    for t in np.unique(tau):
        sel = tau == t
        if m and t > 0:
            pa, pb, pc, pd = _pade_ss(float(t), m)
            ap_[sel], bp_[sel], cp_[sel], dp_[sel] = pa, pb, pc, pd[0, 0]
        else:
            ap_[sel] = -np.eye(m)
    # u -> loop -> Pade: A = [[A, 0], [Bp C, Ap]], B = [B; Bp D], C = [Dp C, Cp], D = Dp D
    big = np.zeros((nl, n + m, n + m))
    big[:, :n, :n] = a
    big[:, n:, :n] = bp_ @ c
    big[:, n:, n:] = ap_
    bb = np.concatenate([b, bp_ * d0[:, None, None]], axis=1)
    cc = np.concatenate([dp_[:, None, None] * c, cp_], axis=2)
    dd = dp_ * d0
    if np.any(1.0 + dd == 0):
        raise MarginsError("1 + D = 0: the closed loop is not proper")
    acl = big - bb @ cc / (1.0 + dd)[:, None, None]
    lam = np.linalg.eigvals(acl)
    tol = 1e-9 * np.maximum(1.0, np.abs(lam).max(axis=1))
    return (lam.real > tol[:, None]).sum(axis=1)
