"""Compiled (numba) DOP853 on the compiled flight right-hand side, with dense output and
event location: the whole integration loop in compiled code, so a flight costs its
right-hand-side evaluations and nothing per step in Python.

The algorithm is scipy's ``solve_ivp(method="DOP853")`` step for step (REFERENCES.md,
N-DOP853: Hairer, Norsett and Wanner, Solving ODEs I, II.5 and II.6; the coefficients are
scipy's ``dop853_coefficients``):

- the initial step of ``scipy.integrate._ivp.common.select_initial_step`` (Hairer II.4);
- the 8(5,3) error estimate, RMS norm over the states of ``err / (atol + max(|y|,
  |y_new|) rtol)`` with a per-state ``atol``; step factor ``0.9 err^(-1/8)`` within [0.2,
  10], no growth right after a rejection; ``max_step``; the last step ends on ``t1``;
- the 7th-order dense output of the three extra stages (computed only where needed: when
  the dense output is kept, or in a step where an event changes sign);
- events: a sign change of ``g`` over a step in the event's direction (-1: from >= 0 to
  <= 0, as ``find_active_events``), its root by Brent's method on the dense interpolant
  (the port of scipy's ``brentq`` with ``xtol = rtol = 4 eps``), terminal: the flight stops
  at the earliest root.

Events known to the compiled loop (``EVENT_*``): the ground (geodetic altitude + margin,
always on), apogee (``r . v``), circular orbit (``|v_go| - cut-off``).  The two rounding
differences from scipy are the order of the stage sums (dot products here are written as
loops) and the same for the dense polynomial; an adaptive step sequence amplifies them to
the integrator's own error level only (tests/unit/test_trajectory.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.integrate._ivp import dop853_coefficients as _dc

from launcher_cli.physics.flight.compiled import CompiledFlight, rhs_kernel
from launcher_cli.physics.flight.geodetic import eci_altitude
from launcher_cli.physics.flight.guidance import v_go_kernel

__all__ = ["EVENT_NONE", "EVENT_APOGEE", "EVENT_CIRCULAR", "DenseSolution", "Flown",
           "dop853", "STATUS_FINISHED", "STATUS_EVENT", "STATUS_GROUND", "STATUS_TOO_SMALL"]

F = NDArray[np.float64]

N_STAGES = _dc.N_STAGES                  # 12
N_EXT = _dc.N_STAGES_EXTENDED            # 16
N_POLY = _dc.INTERPOLATOR_POWER          # 7
_A = np.ascontiguousarray(_dc.A, dtype=float)
_B = np.ascontiguousarray(_dc.B, dtype=float)
_C = np.ascontiguousarray(_dc.C, dtype=float)
_E3 = np.ascontiguousarray(_dc.E3, dtype=float)
_E5 = np.ascontiguousarray(_dc.E5, dtype=float)
_D = np.ascontiguousarray(_dc.D, dtype=float)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0       # scipy rk.py
ERROR_EXPONENT = -1.0 / 8.0                          # -1 / (error estimator order + 1)
EPS = float(np.finfo(float).eps)
BRENT_TOL = 4 * EPS                                  # scipy ivp.solve_event_equation
BRENT_MAXITER = 100

EVENT_NONE, EVENT_APOGEE, EVENT_CIRCULAR = 0, 1, 2
STATUS_FINISHED, STATUS_EVENT, STATUS_GROUND, STATUS_TOO_SMALL = 0, 1, 2, -1
N_EVENT_PARAMS = 5      # ground margin [m], target-plane normal (3), v_go cut-off [m/s]


# ----------------------------------------------------------------------------- kernels

@njit(cache=True)
def _f(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, aero, wind):
    # pragma: no cover - compiled
    return rhs_kernel(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, aero, wind)


@njit(cache=True)
def _rms(x):  # pragma: no cover - compiled
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i] * x[i]
    return math.sqrt(s / x.shape[0])


@njit(cache=True)
def _put(a, r, v):  # pragma: no cover - compiled
    """a[r] = v for a 2-D a, as a loop (numba compiles a shape check for every
    array-to-slice assignment, most of this module's cold compile time otherwise)."""
    for i in range(v.shape[0]):
        a[r, i] = v[i]


@njit(cache=True)
def _put2(a, r, v):  # pragma: no cover - compiled
    """a[r] = v for a 3-D a."""
    for i in range(v.shape[0]):
        for j in range(v.shape[1]):
            a[r, i, j] = v[i, j]


@njit(cache=True)
def _stage_point(k, s, y, h, out):  # pragma: no cover - compiled
    """out = y + h sum_j<s A[s, j] k[j] (scipy's rk_step: ``y + (K[:s].T @ a[:s]) h``)."""
    for i in range(y.shape[0]):
        dy = 0.0
        for j in range(s):
            dy += k[j, i] * _A[s, j]
        out[i] = y[i] + dy * h


@njit(cache=True)
def _event(which, kind, t, y, ev):  # pragma: no cover - compiled
    """which 0: the ground (altitude + margin); 1: the phase's event of ``kind``."""
    if which == 0:
        return eci_altitude(t, y) + ev[0]
    if kind == EVENT_APOGEE:
        return y[0] * y[3] + y[1] * y[4] + y[2] * y[5]
    if kind == EVENT_CIRCULAR:
        vg = v_go_kernel(y[0:3], y[3:6], ev[1:4])
        return math.sqrt(vg[0] * vg[0] + vg[1] * vg[1] + vg[2] * vg[2]) - ev[4]
    return 1.0


@njit(cache=True)
def _dense_eval(t, t_old, h, y_old, fq):  # pragma: no cover - compiled
    """scipy Dop853DenseOutput at one time."""
    x = (t - t_old) / h
    n = y_old.shape[0]
    y = np.zeros(n)
    for i in range(N_POLY):
        row = fq[N_POLY - 1 - i]
        c = x if i % 2 == 0 else 1.0 - x
        for j in range(n):
            y[j] = (y[j] + row[j]) * c
    for j in range(n):
        y[j] += y_old[j]
    return y


@njit(cache=True)
def _brentq(which, kind, ev, xa, xb, t_old, h, y_old, fq):  # pragma: no cover - compiled
    """scipy.optimize.brentq (its C code) on g(t, dense(t)) over [xa, xb]."""
    xpre, xcur = xa, xb
    xblk, fblk, spre, scur = 0.0, 0.0, 0.0, 0.0
    fpre = _event(which, kind, xpre, _dense_eval(xpre, t_old, h, y_old, fq), ev)
    fcur = _event(which, kind, xcur, _dense_eval(xcur, t_old, h, y_old, fq), ev)
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    for _ in range(BRENT_MAXITER):
        if fpre != 0.0 and fcur != 0.0 and ((fpre < 0.0) != (fcur < 0.0)):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = 0.5 * (BRENT_TOL + BRENT_TOL * abs(xcur))
        sbis = 0.5 * (xblk - xcur)
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):
                spre, scur = scur, stry
            else:
                spre, scur = sbis, sbis
        else:
            spre, scur = sbis, sbis
        xpre, fpre = xcur, fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        fcur = _event(which, kind, xcur, _dense_eval(xcur, t_old, h, y_old, fq), ev)
    return xcur


@njit(cache=True, error_model="numpy")
def _dop853(t0, t1, y0, rtol, atol, max_step, kind, ev, dense,
            p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, aero, wind):
    # pragma: no cover - compiled
    """Integrate from t0 to t1 (t1 > t0).  Returns (status, n, ts[:n], ys[:n], fqs[:n-1],
    nfev, t_event, h_last): status STATUS_*; fqs the dense coefficients of each step (zeros
    when ``dense`` is false, except for the steps where an event was located); h_last the
    last step (after a terminal event its interpolant spans [ts[n-2], ts[n-2] + h_last])."""
    n = y0.shape[0]
    cap = 256
    ts = np.empty(cap)
    ys = np.empty((cap, n))
    fqs = np.zeros((cap, N_POLY, n))
    args = (p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, aero, wind)
    # array arithmetic is written as loops throughout: numba compiles a kernel for every
    # array expression, and those dominated the cold compile time
    y = np.empty(n)
    for i in range(n):
        y[i] = y0[i]
    t = t0
    f = _f(t, y, *args)
    nfev = 1
    # initial step (select_initial_step, order 7)
    interval = abs(t1 - t0)
    scale = np.empty(n)
    w1 = np.empty(n)
    w2 = np.empty(n)
    for i in range(n):
        scale[i] = atol[i] + abs(y[i]) * rtol
        w1[i] = y[i] / scale[i]
        w2[i] = f[i] / scale[i]
    d0 = _rms(w1)
    d1 = _rms(w2)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, interval)
    for i in range(n):
        w1[i] = y[i] + h0 * f[i]
    f1 = _f(t + h0, w1, *args)
    nfev += 1
    for i in range(n):
        w2[i] = (f1[i] - f[i]) / scale[i]
    d2 = _rms(w2) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    h_abs = min(100 * h0, h1, interval, max_step)
    g_ground = _event(0, kind, t, y, ev)
    g_phase = _event(1, kind, t, y, ev)
    ts[0] = t
    _put(ys, 0, y)
    count = 1
    status = STATUS_FINISHED
    t_event = np.nan
    k = np.empty((N_EXT, n))
    fq = np.empty((N_POLY, n))
    while True:
        if t >= t1:
            break
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        if h_abs > max_step:
            h_abs = max_step
        elif h_abs < min_step:
            h_abs = min_step
        accepted = False
        rejected = False
        h = 0.0
        t_new = t
        y_new = y
        f_new = f
        while not accepted:
            if h_abs < min_step:
                status = STATUS_TOO_SMALL
                break
            t_new = t + h_abs
            if t_new - t1 > 0:
                t_new = t1
            h = t_new - t
            h_abs = abs(h)
            _put(k, 0, f)
            for s in range(1, N_STAGES):
                _stage_point(k, s, y, h, w1)
                _put(k, s, _f(t + _C[s] * h, w1, *args))
            nfev += N_STAGES - 1
            y_new = np.empty(n)
            for i in range(n):
                acc = 0.0
                for j in range(N_STAGES):
                    acc += k[j, i] * _B[j]
                y_new[i] = y[i] + h * acc
            f_new = _f(t + h, y_new, *args)
            nfev += 1
            _put(k, N_STAGES, f_new)
            e5 = 0.0
            e3 = 0.0
            for i in range(n):
                sc = atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol
                s5 = 0.0
                s3 = 0.0
                for j in range(N_STAGES + 1):
                    s5 += k[j, i] * _E5[j]
                    s3 += k[j, i] * _E3[j]
                e5 += (s5 / sc) ** 2
                e3 += (s3 / sc) ** 2
            if e5 == 0.0 and e3 == 0.0:
                err = 0.0
            else:
                err = abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)
            if err < 1:
                factor = MAX_FACTOR if err == 0 else min(MAX_FACTOR,
                                                         SAFETY * err ** ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(MIN_FACTOR, SAFETY * err ** ERROR_EXPONENT)
                rejected = True
        if status == STATUS_TOO_SMALL:
            break
        t_old, y_old, f_old = t, y, f
        t, y, f = t_new, y_new, f_new
        gn_ground = _event(0, kind, t, y, ev)
        gn_phase = _event(1, kind, t, y, ev)
        hit_ground = g_ground >= 0 and gn_ground <= 0
        hit_phase = kind != EVENT_NONE and g_phase >= 0 and gn_phase <= 0
        have_fq = False
        if dense or hit_ground or hit_phase:
            for s in range(N_STAGES + 1, N_EXT):
                _stage_point(k, s, y_old, h, w1)
                _put(k, s, _f(t_old + _C[s] * h, w1, *args))
            nfev += N_EXT - N_STAGES - 1
            for i in range(n):
                dlt = y[i] - y_old[i]
                fq[0, i] = dlt
                fq[1, i] = h * f_old[i] - dlt
                fq[2, i] = 2 * dlt - h * (f[i] + f_old[i])
            for r in range(N_POLY - 3):
                for i in range(n):
                    sd = 0.0
                    for j in range(N_EXT):
                        sd += _D[r, j] * k[j, i]
                    fq[3 + r, i] = h * sd
            have_fq = True
        if count == cap:
            cap *= 2
            ts2 = np.empty(cap)
            ys2 = np.empty((cap, n))
            fq2 = np.zeros((cap, N_POLY, n))
            for r in range(count):
                ts2[r] = ts[r]
                _put(ys2, r, ys[r])
                _put2(fq2, r, fqs[r])
            ts, ys, fqs = ts2, ys2, fq2
        if have_fq:
            _put2(fqs, count - 1, fq)
        t_root = np.inf
        if hit_ground:
            t_root = _brentq(0, kind, ev, t_old, t, t_old, h, y_old, fq)
            status = STATUS_GROUND
        if hit_phase:
            tr = _brentq(1, kind, ev, t_old, t, t_old, h, y_old, fq)
            if tr < t_root:
                t_root = tr
                status = STATUS_EVENT
        if hit_ground or hit_phase:
            t_event = t_root
            ts[count] = t_root
            _put(ys, count, _dense_eval(t_root, t_old, h, y_old, fq))
            count += 1
            break
        ts[count] = t
        _put(ys, count, y)
        count += 1
        g_ground, g_phase = gn_ground, gn_phase
    return (status, count, ts[:count], ys[:count], fqs[:max(count - 1, 0)], nfev, t_event,
            h)


@njit(cache=True)
def _dense_many(tq, ts, hs, ys, fqs):  # pragma: no cover - compiled
    """The dense solution at the times tq (OdeSolution's choice of interpolant: the step
    whose [t_old, t] holds t, the first one on a step boundary but the last step at its
    end)."""
    out = np.empty((tq.shape[0], ys.shape[1]))
    m = ts.shape[0] - 1
    for k in range(tq.shape[0]):
        i = np.searchsorted(ts, tq[k], side="left") - 1
        i = min(max(i, 0), m - 1)
        _put(out, k, _dense_eval(tq[k], ts[i], hs[i], ys[i], fqs[i]))
    return out


# ----------------------------------------------------------------------------- Python side

class DenseSolution:
    """The continuous solution of one compiled run (``scipy``'s ``OdeSolution`` interface:
    ``sol(t)`` is (n,) for a scalar t, (n, len(t)) for an array)."""

    def __init__(self, ts: F, ys: F, fqs: F, h_last: float) -> None:
        # one interpolant per step; after a terminal event the last step's spans the whole
        # step (h_last), beyond the event time ts[-1]
        self.ts = np.ascontiguousarray(ts)
        self.ys = np.ascontiguousarray(ys[:-1] if len(ys) > 1 else ys)
        self.fqs = np.ascontiguousarray(fqs)
        self.hs = np.diff(self.ts)
        if len(self.hs):
            self.hs[-1] = h_last

    def __call__(self, t: float | F) -> F:
        tq = np.atleast_1d(np.asarray(t, dtype=float))
        if len(self.ts) < 2:
            out = np.repeat(self.ys[:1], len(tq), axis=0)
        else:
            out = _dense_many(tq, self.ts, self.hs, self.ys, self.fqs)
        return out[0] if np.ndim(t) == 0 else out.T


class Flown:
    """The result of :func:`dop853` in ``solve_ivp``'s terms: ``t`` (steps), ``y`` (n,
    steps), ``sol`` (dense, None unless kept), ``status`` (STATUS_*), ``t_events`` (ground,
    phase event), ``nfev``, ``message``."""

    def __init__(self, status: int, ts: F, ys: F, fqs: F, nfev: int, t_event: float,
                 dense: bool, h_last: float) -> None:
        self.status = status
        self.t = ts
        self.y = ys.T
        self.nfev = nfev
        self.sol = DenseSolution(ts, ys, fqs, h_last) if dense else None
        self.t_events = [np.array([t_event]) if status == STATUS_GROUND else np.empty(0),
                         np.array([t_event]) if status == STATUS_EVENT else np.empty(0)]
        self.message = {STATUS_FINISHED: "finished", STATUS_EVENT: "event",
                        STATUS_GROUND: "ground", STATUS_TOO_SMALL:
                        "required step size is less than spacing between numbers"}[status]


def dop853(fm: CompiledFlight, t0: float, t1: float, y0: F, rtol: float, atol: F,
           max_step: float = np.inf, event: int = EVENT_NONE, ground_margin: float = 50.0,
           normal: F | None = None, cutoff: float = 0.0, dense: bool = True) -> Flown:
    """Fly ``fm`` from t0 to t1 (module docstring).  ``atol``: per state (n,); ``event``:
    EVENT_APOGEE or EVENT_CIRCULAR (``normal`` and ``cutoff`` [m/s] of the latter), always
    terminal, direction -1; the ground event (altitude + ``ground_margin`` [m] falling
    through 0) is always on."""
    ev = np.zeros(N_EVENT_PARAMS)
    ev[0] = ground_margin
    if normal is not None:
        ev[1:4] = normal
    ev[4] = cutoff
    y0 = np.ascontiguousarray(y0, dtype=float)
    at = np.ascontiguousarray(np.broadcast_to(np.asarray(atol, dtype=float), y0.shape))
    status, _, ts, ys, fqs, nfev, t_ev, h_last = _dop853(
        float(t0), float(t1), y0, float(rtol), at, float(max_step), int(event), ev,
        bool(dense), fm.params, fm.mass_ab, fm.mass_t, fm.mass_rows, fm.mass_n,
        fm.thrust_seg, fm.thrust_t, fm.thrust_f, fm.thrust_n, fm.aero, fm.wind)
    return Flown(int(status), ts, ys, fqs, int(nfev), float(t_ev), dense, float(h_last))
