"""Compiled (numba) 6-DOF right-hand side: the same physics as
:func:`launcher_cli.physics.flight.rhs` (the readable reference) without its per-call
Python overhead.

The reference takes its tables as Python callables of time; here they are pre-sampled
arrays, interpolated exactly as the reference interpolates them (``np.interp`` on the same
nodes), so the two right-hand sides agree to rounding and the trajectory flown with either
is the same (``tests/test_trajectory.py``: 1e-6 m and 1e-9 rad at the last solid burn-out):

- mass properties per phase (mass, CG, roll and transverse inertia at the phase's nodes; a
  phase holds [a, b); past the last phase its last row);
- thrust per stage (vacuum thrust at the nodes of ``t - t_ignition`` on [t_ignition,
  t_burn-out), nozzle exit area);
- aerodynamics versus Mach (C_A, C_N_alpha, x_cp); wind versus altitude (east, north);
- US76 in closed form (the formulas and layer constants of ``fluids.ATMOSPHERE_1976``,
  which :func:`launcher_cli.physics.atmosphere.us76` calls), zero above ``TOP``;
- the guidance laws of :mod:`launcher_cli.physics.guidance` by mode number and parameter
  vector (``packed()``);
- the fin gain schedule (``FlightModel.fin_gains``: time, attitude and rate gains) at the
  end of the parameter vector (``params[I_GAIN_N]`` nodes from ``N_PARAMS``), interpolated
  as the reference does; no nodes: the commanded-moment law for the fins too.

:class:`CompiledFlight` holds the arrays; ``rhs(t, y)``, ``altitude(t, y)`` and
``outputs(ts, ys)`` (the named derived quantities of :data:`OUTPUTS` per sample) evaluate
them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from fluids.atmosphere import H_std, P_std, T_grad, T_std, g0, r0
from numba import njit
from numpy.typing import NDArray

from launcher_cli.physics.atmosphere import TOP
from launcher_cli.physics.earth import J2, MU, OMEGA_E, R_EQ
from launcher_cli.physics.flight import WGS84_A, WGS84_F
from launcher_cli.physics.guidance import (
    MODE_CIRCULARISE,
    MODE_COAST,
    N_GUIDANCE_PARAMS,
    PITCH_MAX,
    PITCH_MIN,
    TO_GAIN_MIN,
    V_ORBIT,
    YAW_MAX,
)

__all__ = ["CompiledFlight", "OUTPUTS", "compile_flight"]

F = NDArray[np.float64]

_E2 = WGS84_F * (2 - WGS84_F)
_B = WGS84_A * (1 - WGS84_F)
_EP2 = (WGS84_A**2 - _B**2) / _B**2
# US76 (fluids.atmosphere, the same numbers us76 uses): layer bases (geopotential), lapse
# rates, base temperatures and pressures; R* = 8314.32 J/(kmol K), M0 = 28.9644 kg/kmol
_H_STD = np.array(H_std, dtype=float)
_T_GRAD = np.array(T_grad, dtype=float)
_T_STD = np.array(T_std, dtype=float)
_P_STD = np.array(P_std, dtype=float)
_R_STAR = 8314.32
_M0 = 28.9644
_RHO_K = 0.00348367635597379       # M0 / R*, as fluids writes it
_A2_K = 401.87430086589046         # gamma R* / M0, as fluids writes it
_G0_US76, _R0_US76 = float(g0), float(r0)
# the 86 km state us76 returns above TOP
_TOP_H = _R0_US76 * TOP / (_R0_US76 + TOP)


# indices of the parameter vector (``CompiledFlight.params``)
I_S_REF, I_WN, I_ZETA, I_WN_ROLL = 0, 1, 2, 3
I_FIN_K, I_FIN_STATION, I_FIN_MAX, I_FIN_RATE, I_FIN_TAU = 4, 5, 6, 7, 8
I_JET_FORCE, I_JET_STATION, I_JET_ROLL = 9, 10, 11
I_GRAVITY, I_ATMOSPHERE, I_J2ON, I_FINS_ACTIVE, I_HAS_AERO, I_HAS_WIND = 12, 13, 14, 15, 16, 17
I_MODE = 18
I_GUIDANCE = 19          # guidance.N_GUIDANCE_PARAMS values from here
I_GAIN_N = I_GUIDANCE + N_GUIDANCE_PARAMS   # nodes n of the fin gain schedule (0: none)
N_PARAMS = I_GAIN_N + 1  # then n times, n attitude gains [rad/rad], n rate gains [s]


#: columns of ``CompiledFlight.outputs``
OUTPUTS = ("alt", "lat", "lon", "speed", "qbar", "mach", "alpha", "beta", "thrust", "m",
           "xcg", "ix", "it", "v_rel_x", "v_rel_y", "v_rel_z", "x_body_x", "x_body_y",
           "x_body_z", "rho", "p")


# ----------------------------------------------------------------------------- kernels

@njit(cache=True)
def _norm3(a):  # pragma: no cover - compiled
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit(cache=True)
def _cross(a, b):  # pragma: no cover - compiled
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def _locate(x, xp):  # pragma: no cover - compiled
    """The interval of x in the nodes xp for :func:`_interp_at`: -1 below the first node,
    n - 1 at or above the last, else the last node at or below x."""
    n = xp.shape[0]
    if x < xp[0]:
        return -1
    if x >= xp[n - 1]:
        return n - 1
    lo, hi = 0, n - 1            # xp[lo] <= x < xp[hi]
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True)
def _interp_at(x, xp, fp, j):  # pragma: no cover - compiled
    """``np.interp(x, xp, fp)`` with x in interval j (:func:`_locate`), the same arithmetic
    as numpy's C code (``arr_interp``: ``slope (x - xp[j]) + fp[j]``, the ends held), so
    the reference's tables and these agree to the bit; one search serves every column of a
    table."""
    n = xp.shape[0]
    if j < 0:
        return fp[0]
    if j >= n - 1:
        return fp[n - 1]
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    res = slope * (x - xp[j]) + fp[j]
    if math.isnan(res):
        res = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(res) and fp[j] == fp[j + 1]:
            res = fp[j]
    return res


@njit(cache=True)
def _interp(x, xp, fp):  # pragma: no cover - compiled
    """``np.interp(x, xp, fp)`` for a scalar x (:func:`_interp_at`)."""
    return _interp_at(x, xp, fp, _locate(x, xp))


@njit(cache=True)
def _clip(x, lo, hi):  # pragma: no cover - compiled
    return lo if x < lo else (hi if x > hi else x)


# Small vector helpers written out element by element: the arithmetic of numpy's array
# expressions (same operation order, IEEE division as numpy's), without numba compiling a
# ufunc kernel for each expression (those kernels were much of the cold compile time).

@njit(cache=True, error_model="numpy")
def _div3(a, d):  # pragma: no cover - compiled
    return np.array([a[0] / d, a[1] / d, a[2] / d])


@njit(cache=True)
def _comb2(a, u, b, v):  # pragma: no cover - compiled
    """a u + b v."""
    return np.array([a * u[0] + b * v[0], a * u[1] + b * v[1], a * u[2] + b * v[2]])


@njit(cache=True)
def _frame(x, y_hint):  # pragma: no cover - compiled
    x = _div3(x, _norm3(x))
    d = y_hint[0] * x[0] + y_hint[1] * x[1] + y_hint[2] * x[2]
    y = np.array([y_hint[0] - d * x[0], y_hint[1] - d * x[1], y_hint[2] - d * x[2]])
    y = _div3(y, _norm3(y))
    z = _cross(x, y)
    c = np.empty((3, 3))
    for i in range(3):
        c[i, 0], c[i, 1], c[i, 2] = x[i], y[i], z[i]
    return c


@njit(cache=True)
def _v_go(r, v, normal):  # pragma: no cover - compiled
    up = _div3(r, _norm3(r))
    h = _cross(normal, up)
    h = _div3(h, _norm3(h))
    s = math.sqrt(MU / _norm3(r))
    return np.array([s * h[0] - v[0], s * h[1] - v[1], s * h[2] - v[2]])


@njit(cache=True)
def _command(t, r, v, mode, g):  # pragma: no cover - compiled
    """guidance.AscentLaw / CoastLaw / CircularisationLaw .command, by mode."""
    if mode == MODE_COAST:
        return _frame(v, _cross(v, r))
    if mode == MODE_CIRCULARISE:
        normal = g[10:13]
        vg = _v_go(r, v, normal)
        if _norm3(vg) > 1e-6:
            return _frame(vg, _cross(r, vg))
        return _frame(vg, normal)
    up = _div3(r, _norm3(r))
    if g[6] != 0.0 and t >= g[7]:
        th = _clip(g[8] + g[9] * (t - g[7]), PITCH_MIN, PITCH_MAX)
        normal = g[10:13]
        h = _cross(normal, up)
        h = _div3(h, _norm3(h))
        to_gain = max(V_ORBIT - _norm3(v), TO_GAIN_MIN)
        vn = v[0] * normal[0] + v[1] * normal[1] + v[2] * normal[2]
        yaw = _clip(-vn / to_gain, -YAW_MAX, YAW_MAX)
        x = _comb2(math.cos(th), h, math.sin(th), up)
        x = np.array([x[0] + yaw * normal[0], x[1] + yaw * normal[1], x[2] + yaw * normal[2]])
        return _frame(x, _cross(h, up))
    t_kick, t_kick_end, kick = g[0], g[1], g[2]
    y0 = g[3:6]
    if t < t_kick:
        return _frame(up, y0)
    h = _cross(up, y0)
    if t < t_kick_end:
        th = math.pi / 2 - kick * (t - t_kick) / (t_kick_end - t_kick)
        return _frame(_comb2(math.cos(th), h, math.sin(th), up), y0)
    th_hold = math.pi / 2 - kick
    vrel = np.array([v[0] + OMEGA_E * r[1], v[1] - OMEGA_E * r[0], v[2]])
    s = (vrel[0] * up[0] + vrel[1] * up[1] + vrel[2] * up[2]) / _norm3(vrel)
    fpa = math.asin(_clip(s, -1.0, 1.0))
    if fpa > th_hold:
        return _frame(_comb2(math.cos(th_hold), h, math.sin(th_hold), up), y0)
    return _frame(vrel, y0)


@njit(cache=True)
def _geodetic(x, y, z):  # pragma: no cover - compiled
    """flight.geodetic_fast (Heikkinen 1982)."""
    a, b, e2, ep2 = WGS84_A, _B, _E2, _EP2
    p = math.hypot(x, y)
    if p < 1e-3:
        return (math.pi / 2 if z >= 0 else -math.pi / 2), 0.0, abs(z) - b
    f_ = 54 * b * b * z * z
    g = p * p + (1 - e2) * z * z - e2 * (a * a - b * b)
    c = e2 * e2 * f_ * p * p / (g**3)
    s = np.cbrt(1 + c + math.sqrt(c * c + 2 * c))
    pp = f_ / (3 * (s + 1 / s + 1) ** 2 * g * g)
    qq = math.sqrt(1 + 2 * e2 * e2 * pp)
    rr = -(pp * e2 * p) / (1 + qq) + math.sqrt(0.5 * a * a * (1 + 1 / qq) - pp * (1 - e2) * z
                                               * z / (qq * (1 + qq)) - 0.5 * pp * p * p)
    u = math.sqrt((p - e2 * rr) ** 2 + z * z)
    vv = math.sqrt((p - e2 * rr) ** 2 + (1 - e2) * z * z)
    z0 = b * b * z / (a * vv)
    h = u * (1 - b * b / (a * vv))
    return math.atan((z + ep2 * z0) / p), math.atan2(y, x), h


@njit(cache=True)
def _us76(z):  # pragma: no cover - compiled
    """(pressure [Pa], density [kg/m3], speed of sound [m/s]) at geometric altitude z."""
    if z >= TOP:
        hh = _TOP_H
    else:
        zz = max(z, 0.0)
        hh = _R0_US76 * zz / (_R0_US76 + zz)
    i = 7
    if hh <= 0.0:
        i = 0
    else:
        for k in range(8):
            if _H_STD[k] >= hh:
                i = k - 1
                break
    t_layer, lapse = _T_STD[i], _T_GRAD[i]
    dh = hh - _H_STD[i]
    temp = t_layer + lapse * dh
    if lapse == 0.0:
        p = _P_STD[i] * math.exp(-_G0_US76 * _M0 * dh / (_R_STAR * t_layer))
    else:
        p = _P_STD[i] * (t_layer / temp) ** (_G0_US76 * _M0 / (_R_STAR * lapse))
    a = math.sqrt(_A2_K * temp)
    if z >= TOP:
        return 0.0, 0.0, a
    return p, p * _RHO_K / temp, a


@njit(cache=True)
def _mass_props(t, m_ab, m_t, m_rows, m_n):  # pragma: no cover - compiled
    k = 0
    for i in range(m_ab.shape[0]):
        if m_ab[i, 0] <= t:
            k = i
        if m_ab[i, 0] <= t < m_ab[i, 1]:
            break
    n = m_n[k]
    ts = m_t[k, :n]
    j = _locate(t, ts)
    return (_interp_at(t, ts, m_rows[k, :n, 0], j), _interp_at(t, ts, m_rows[k, :n, 1], j),
            _interp_at(t, ts, m_rows[k, :n, 2], j), _interp_at(t, ts, m_rows[k, :n, 3], j))


@njit(cache=True)
def _thrust(t, th_seg, th_t, th_f, th_n):  # pragma: no cover - compiled
    for i in range(th_seg.shape[0]):
        if th_seg[i, 0] <= t < th_seg[i, 1]:
            n = th_n[i]
            return _interp(t - th_seg[i, 0], th_t[i, :n], th_f[i, :n]), th_seg[i, 2]
    return 0.0, 0.0


@njit(cache=True)
def _derive(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind):
    # pragma: no cover - compiled
    """flight.derived: (c_bi, q, m, xcg, ix, it, lat, lon, alt, rho, p_a, mach, qbar,
    speed, vb, thrust, v_rel)."""
    qn = math.sqrt(y[6] * y[6] + y[7] * y[7] + y[8] * y[8] + y[9] * y[9])
    w_, x_, y_, z_ = y[6] / qn, y[7] / qn, y[8] / qn, y[9] / qn
    c = np.empty((3, 3))
    c[0, 0], c[0, 1], c[0, 2] = (1 - 2 * (y_ * y_ + z_ * z_), 2 * (x_ * y_ - w_ * z_),
                                 2 * (x_ * z_ + w_ * y_))
    c[1, 0], c[1, 1], c[1, 2] = (2 * (x_ * y_ + w_ * z_), 1 - 2 * (x_ * x_ + z_ * z_),
                                 2 * (y_ * z_ - w_ * x_))
    c[2, 0], c[2, 1], c[2, 2] = (2 * (x_ * z_ - w_ * y_), 2 * (y_ * z_ + w_ * x_),
                                 1 - 2 * (x_ * x_ + y_ * y_))
    q = np.array([w_, x_, y_, z_])
    m, xcg, ix, it = _mass_props(t, m_ab, m_t, m_rows, m_n)
    ang = OMEGA_E * t
    ca, sa = math.cos(ang), math.sin(ang)
    lat, lon, alt = _geodetic(ca * y[0] + sa * y[1], -sa * y[0] + ca * y[1], y[2])
    if p[I_ATMOSPHERE] != 0.0:
        p_a, rho, a_s = _us76(alt)
    else:
        p_a, rho, a_s = 0.0, 0.0, 340.0
    v_rel = np.array([y[3] + OMEGA_E * y[1], y[4] - OMEGA_E * y[0], y[5]])
    if p[I_HAS_WIND] != 0.0 and alt < TOP:
        j = _locate(alt, wind[0])
        we = _interp_at(alt, wind[0], wind[1], j)
        wno = _interp_at(alt, wind[0], wind[2], j)
        if we != 0.0 or wno != 0.0:
            sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
            w0 = we * -so + wno * (-sl * co)
            w1 = we * co + wno * (-sl * so)
            w2 = we * 0.0 + wno * cl
            v_rel[0] -= ca * w0 - sa * w1
            v_rel[1] -= sa * w0 + ca * w1
            v_rel[2] -= w2
    vb = np.empty(3)
    for j in range(3):
        vb[j] = c[0, j] * v_rel[0] + c[1, j] * v_rel[1] + c[2, j] * v_rel[2]
    speed = _norm3(v_rel)
    qbar = 0.5 * rho * speed * speed
    mach = speed / a_s
    tv, ae = _thrust(t, th_seg, th_t, th_f, th_n)
    thrust = max(tv - p_a * ae, 0.0) if tv > 0 else 0.0
    return (c, q, m, xcg, ix, it, lat, lon, alt, rho, p_a, mach, qbar, speed, vb, thrust,
            v_rel)


@njit(cache=True)
def _rhs(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, aero, wind):
    # pragma: no cover - compiled
    (c, q, m, xcg, ix, it, lat, lon, alt, rho, p_a, mach, qbar, speed, vb, thrust,
     v_rel) = _derive(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind)
    # forces and moments as scalars (fb*, mb*: body axes): no small arrays per evaluation
    fb0, fb1, fb2 = thrust, 0.0, 0.0
    mb0, mb1, mb2 = 0.0, 0.0, 0.0
    if p[I_HAS_AERO] != 0.0 and qbar > 0:
        j = _locate(mach, aero[0])
        c_a = _interp_at(mach, aero[0], aero[1], j)
        c_na = _interp_at(mach, aero[0], aero[2], j)
        xcp = _interp_at(mach, aero[0], aero[3], j)
        cross = math.hypot(vb[1], vb[2])
        at = math.atan2(cross, vb[0])
        s_ref = p[I_S_REF]
        fa0, fa1, fa2 = -qbar * s_ref * c_a, 0.0, 0.0
        if cross > 1e-9:
            cn = qbar * s_ref * c_na * math.sin(at)
            fa1 = -cn * vb[1] / cross
            fa2 = -cn * vb[2] / cross
        fb0 += fa0
        fb1 += fa1
        fb2 += fa2
        la = xcg - xcp
        mb1 += -la * fa2
        mb2 += la * fa1
    # attitude control
    r, v, w = y[0:3], y[3:6], y[10:13]
    cc = _command(t, r, v, int(p[I_MODE]), p[I_GUIDANCE:I_GAIN_N])
    # e = c^T cc: only its off-diagonal terms enter phi
    e21 = c[0, 2] * cc[0, 1] + c[1, 2] * cc[1, 1] + c[2, 2] * cc[2, 1]
    e12 = c[0, 1] * cc[0, 2] + c[1, 1] * cc[1, 2] + c[2, 1] * cc[2, 2]
    e02 = c[0, 0] * cc[0, 2] + c[1, 0] * cc[1, 2] + c[2, 0] * cc[2, 2]
    e20 = c[0, 2] * cc[0, 0] + c[1, 2] * cc[1, 0] + c[2, 2] * cc[2, 0]
    e10 = c[0, 1] * cc[0, 0] + c[1, 1] * cc[1, 0] + c[2, 1] * cc[2, 0]
    e01 = c[0, 0] * cc[0, 1] + c[1, 0] * cc[1, 1] + c[2, 0] * cc[2, 1]
    phi0, phi1, phi2 = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
    wr, wp, zeta2 = p[I_WN_ROLL], p[I_WN], 2 * p[I_ZETA]
    m_des0 = ix * (wr * wr * phi0 - zeta2 * wr * w[0])
    m_des1 = it * (wp * wp * phi1 - zeta2 * wp * w[1])
    m_des2 = it * (wp * wp * phi2 - zeta2 * wp * w[2])
    dp, dy = y[13], y[14]
    l_fin = xcg - p[I_FIN_STATION]
    fin_force = qbar * p[I_FIN_K]
    fins_active = p[I_FINS_ACTIVE] != 0.0
    dp_cmd = dy_cmd = 0.0
    if not fins_active:
        fin_force = 0.0
    fin_max = p[I_FIN_MAX]
    n_gain = int(p[I_GAIN_N])
    gain_law = n_gain > 0 and fins_active
    if gain_law:
        # the fin loop (flight.fin_command): delta_p = K_a phi_y - K_r w_y, yaw mirrored
        gt = p[N_PARAMS:N_PARAMS + n_gain]
        j = _locate(t, gt)
        ka = _interp_at(t, gt, p[N_PARAMS + n_gain:N_PARAMS + 2 * n_gain], j)
        kr = _interp_at(t, gt, p[N_PARAMS + 2 * n_gain:N_PARAMS + 3 * n_gain], j)
        dp_cmd = _clip(ka * phi1 - kr * w[1], -fin_max, fin_max)
        dy_cmd = _clip(-(ka * phi2 - kr * w[2]), -fin_max, fin_max)
    elif fin_force > 0 and abs(l_fin) > 1e-6:
        dp_cmd = _clip(-m_des1 / l_fin / fin_force, -fin_max, fin_max)
        dy_cmd = _clip(m_des2 / l_fin / fin_force, -fin_max, fin_max)
    ff1, ff2 = fin_force * dy, fin_force * dp
    fb1 += ff1
    fb2 += ff2
    m_fin1, m_fin2 = -l_fin * ff2, l_fin * ff1
    mb0 += 0.0
    mb1 += m_fin1
    mb2 += m_fin2
    jet_force, jet_roll = p[I_JET_FORCE], p[I_JET_ROLL]
    if jet_force > 0 or jet_roll > 0:
        l_jet = abs(xcg - p[I_JET_STATION])
        lim_pitch = jet_force * l_jet
        mb0 += _clip(m_des0 - 0.0, -jet_roll, jet_roll)
        if not gain_law:             # with the fin loop the jets carry roll only
            mb1 += _clip(m_des1 - m_fin1, -lim_pitch, lim_pitch)
            mb2 += _clip(m_des2 - m_fin2, -lim_pitch, lim_pitch)
    if fins_active:
        tau, rate = p[I_FIN_TAU], p[I_FIN_RATE]
        ddp = _clip((dp_cmd - dp) / tau, -rate, rate)
        ddy = _clip((dy_cmd - dy) / tau, -rate, rate)
    else:
        ddp = ddy = 0.0
    out = np.empty(15)
    for i in range(3):
        out[i] = v[i]
        out[3 + i] = (c[i, 0] * fb0 + c[i, 1] * fb1 + c[i, 2] * fb2) / m
    if p[I_GRAVITY] != 0.0:
        j2 = J2 if p[I_J2ON] != 0.0 else 0.0
        x, yy, z = r[0], r[1], r[2]
        rn2 = x * x + yy * yy + z * z
        rn = math.sqrt(rn2)
        k = 1.5 * j2 * (R_EQ * R_EQ / rn2)
        zr2 = z * z / rn2
        f = -MU / (rn2 * rn)
        out[3] += f * x * (1 + k * (1 - 5 * zr2))
        out[4] += f * yy * (1 + k * (1 - 5 * zr2))
        out[5] += f * z * (1 + k * (3 - 5 * zr2))
    iw0, iw1, iw2 = ix * w[0], it * w[1], it * w[2]
    out[10] = (mb0 - (w[1] * iw2 - w[2] * iw1)) / ix
    out[11] = (mb1 - (w[2] * iw0 - w[0] * iw2)) / it
    out[12] = (mb2 - (w[0] * iw1 - w[1] * iw0)) / it
    w1, x1, y1, z1 = q[0], q[1], q[2], q[3]
    x2, y2, z2 = w[0], w[1], w[2]
    out[6] = 0.5 * (-x1 * x2 - y1 * y2 - z1 * z2)
    out[7] = 0.5 * (w1 * x2 + y1 * z2 - z1 * y2)
    out[8] = 0.5 * (w1 * y2 - x1 * z2 + z1 * x2)
    out[9] = 0.5 * (w1 * z2 + x1 * y2 - y1 * x2)
    out[13] = ddp
    out[14] = ddy
    return out


@njit(cache=True)
def _altitude(t, y):  # pragma: no cover - compiled
    ang = OMEGA_E * t
    ca, sa = math.cos(ang), math.sin(ang)
    return _geodetic(ca * y[0] + sa * y[1], -sa * y[0] + ca * y[1], y[2])[2]


@njit(cache=True)
def _outputs(ts, ys, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind):
    # pragma: no cover - compiled
    out = np.empty((ts.shape[0], 21))
    for k in range(ts.shape[0]):
        (c, q, m, xcg, ix, it, lat, lon, alt, rho, p_a, mach, qbar, speed, vb, thrust,
         v_rel) = _derive(ts[k], ys[k], p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f,
                          th_n, wind)
        alpha = math.atan2(vb[2], vb[0]) if speed > 1e-6 else 0.0
        beta = math.asin(_clip(vb[1] / speed, -1.0, 1.0)) if speed > 1e-6 else 0.0
        row = out[k]
        row[0], row[1], row[2], row[3], row[4], row[5] = alt, lat, lon, speed, qbar, mach
        row[6], row[7], row[8], row[9], row[10], row[11], row[12] = (alpha, beta, thrust, m,
                                                                     xcg, ix, it)
        row[13], row[14], row[15] = v_rel[0], v_rel[1], v_rel[2]
        row[16], row[17], row[18] = c[0, 0], c[1, 0], c[2, 0]
        row[19], row[20] = rho, p_a
    return out


# ----------------------------------------------------------------------------- the model

def _pad(rows: list[tuple[F, F]]) -> tuple[F, F, NDArray[np.int64]]:
    """Stack (nodes, values) pairs of varying length into padded 2-D / 3-D arrays."""
    n = max(1, max((len(t) for t, _ in rows), default=1))
    k = len(rows)
    tail = rows[0][1].shape[1:] if rows else ()
    ts = np.zeros((max(k, 1), n))
    vs = np.zeros((max(k, 1), n, *tail))
    counts = np.ones(max(k, 1), dtype=np.int64)
    for i, (t, v) in enumerate(rows):
        ts[i, :len(t)], vs[i, :len(t)], counts[i] = t, v, len(t)
    return ts, vs, counts


@dataclass(frozen=True)
class CompiledFlight:
    """Pre-sampled tables and parameters of one flight phase (module docstring)."""

    params: F
    mass_ab: F                    # (phases, 2): [a, b) of each mass-property phase
    mass_t: F                     # (phases, nodes)
    mass_rows: F                  # (phases, nodes, 4): m, x_cg, I_x, I_t
    mass_n: NDArray[np.int64]
    thrust_seg: F                 # (stages, 3): t_ignition, t_burn-out, A_exit
    thrust_t: F                   # (stages, nodes): t - t_ignition
    thrust_f: F                   # (stages, nodes): vacuum thrust [N]
    thrust_n: NDArray[np.int64]
    aero: F                       # (4, n): Mach, C_A, C_N_alpha, x_cp
    wind: F                       # (3, n): altitude, east, north

    def rhs(self, t: float, y: F) -> F:
        return _rhs(t, y, self.params, self.mass_ab, self.mass_t, self.mass_rows,
                    self.mass_n, self.thrust_seg, self.thrust_t, self.thrust_f,
                    self.thrust_n, self.aero, self.wind)

    def altitude(self, t: float, y: F) -> float:
        return float(_altitude(t, y))

    def outputs(self, ts: F, ys: F) -> dict[str, F]:
        """The :data:`OUTPUTS` at each sample (rows of ``ys``), by name."""
        a = _outputs(np.ascontiguousarray(ts, dtype=float),
                     np.ascontiguousarray(ys, dtype=float), self.params, self.mass_ab,
                     self.mass_t, self.mass_rows, self.mass_n, self.thrust_seg,
                     self.thrust_t, self.thrust_f, self.thrust_n, self.wind)
        return {k: a[:, i] for i, k in enumerate(OUTPUTS)}

    def mass_props(self, t: float) -> tuple[float, float, float, float]:
        m = _mass_props(t, self.mass_ab, self.mass_t, self.mass_rows, self.mass_n)
        return float(m[0]), float(m[1]), float(m[2]), float(m[3])


def compile_flight(mass: list[tuple[float, float, F, F]],
                   thrust: list[tuple[float, float, float, F, F]],
                   aero: tuple[F, F, F, F] | None, wind: tuple[F, F, F] | None,
                   guidance: tuple[int, F], *, s_ref: float, wn: float, zeta: float,
                   wn_roll: float, fin_k: float = 0.0, fin_station: float = 0.0,
                   fin_max: float = 0.35, fin_rate: float = 1.0, fin_tau: float = 0.02,
                   jet_force: float = 0.0, jet_station: float = 0.0,
                   jet_roll_moment: float = 0.0, gravity: bool = True,
                   atmosphere: bool = True, j2: bool = True,
                   fins_active: bool = True,
                   fin_gains: tuple[F, F, F] | None = None) -> CompiledFlight:
    """``mass``: (a, b, nodes, rows (m, x_cg, I_x, I_t)) per phase; ``thrust``: (t_ignition,
    t_burn-out, A_exit, nodes of t - t_ignition, vacuum thrust) per stage; ``aero``: (Mach,
    C_A, C_N_alpha, x_cp); ``wind``: (altitude, east, north); ``guidance``: a law's
    ``packed()``; the rest as :class:`launcher_cli.physics.flight.FlightModel`."""
    n_gain = 0 if fin_gains is None else len(fin_gains[0])
    p = np.zeros(N_PARAMS + 3 * n_gain)
    p[I_S_REF], p[I_WN], p[I_ZETA], p[I_WN_ROLL] = s_ref, wn, zeta, wn_roll
    p[I_FIN_K], p[I_FIN_STATION], p[I_FIN_MAX] = fin_k, fin_station, fin_max
    p[I_FIN_RATE], p[I_FIN_TAU] = fin_rate, fin_tau
    p[I_JET_FORCE], p[I_JET_STATION], p[I_JET_ROLL] = jet_force, jet_station, jet_roll_moment
    p[I_GRAVITY], p[I_ATMOSPHERE], p[I_J2ON] = gravity, atmosphere, j2
    p[I_FINS_ACTIVE], p[I_HAS_AERO], p[I_HAS_WIND] = fins_active, aero is not None, \
        wind is not None
    mode, g = guidance
    p[I_MODE] = mode
    p[I_GUIDANCE:I_GAIN_N] = g
    p[I_GAIN_N] = n_gain
    if fin_gains is not None:
        p[N_PARAMS:] = np.concatenate([np.asarray(x, float) for x in fin_gains])
    m_ab = np.array([[a, b] for a, b, _, _ in mass], dtype=float).reshape(-1, 2)
    m_t, m_rows, m_n = _pad([(np.asarray(ts, float), np.asarray(rows, float))
                             for _, _, ts, rows in mass])
    seg = np.array([[a, b, ae] for a, b, ae, _, _ in thrust], dtype=float).reshape(-1, 3)
    th_rows = [(np.asarray(tt, float), np.asarray(ff, float)[:, None])
               for _, _, _, tt, ff in thrust]
    th_t, th_f, th_n = _pad(th_rows) if th_rows else (np.zeros((1, 1)), np.zeros((1, 1, 1)),
                                                      np.ones(1, dtype=np.int64))
    ae = np.vstack(aero) if aero is not None else np.zeros((4, 1))
    wd = np.vstack(wind) if wind is not None else np.zeros((3, 1))
    return CompiledFlight(p, m_ab, m_t, m_rows, m_n, seg, th_t, np.ascontiguousarray(
        th_f[:, :, 0]), th_n, np.ascontiguousarray(ae, float), np.ascontiguousarray(wd, float))
