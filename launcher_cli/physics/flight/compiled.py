"""Compiled (numba) 6-DOF right-hand side: the same physics as
:func:`launcher_cli.physics.flight.reference.rhs` (the readable reference) without its
per-call Python overhead, on the same kernels (:mod:`~launcher_cli.physics.flight.geodetic`,
:mod:`~launcher_cli.physics.flight.atmosphere`, :mod:`~launcher_cli.physics.flight.gravity`,
:mod:`~launcher_cli.physics.flight.quaternion`,
:mod:`~launcher_cli.physics.flight.interpolation`).

The reference takes its tables as Python callables of time; here they are pre-sampled
arrays, interpolated exactly as the reference interpolates them (``np.interp`` on the same
nodes), so the two right-hand sides agree to rounding and the trajectory flown with either
is the same (``tests/unit/test_trajectory.py``: 1e-6 m and 1e-9 rad at the last solid burn-out):

- mass properties per phase (mass, CG, roll and transverse inertia at the phase's nodes; a
  phase holds [a, b); past the last phase its last row);
- thrust per stage (vacuum thrust at the nodes of ``t - t_ignition`` on [t_ignition,
  t_burn-out), nozzle exit area);
- aerodynamics versus Mach (C_A, C_N_alpha, x_cp); wind versus altitude (east, north);
- US76 (:func:`launcher_cli.physics.flight.atmosphere.us76_kernel`), zero above ``TOP``;
- the guidance laws of :mod:`launcher_cli.physics.flight.guidance` by mode number and
  parameter vector (``packed()``, read by its ``command_kernel``);
- the fin gain schedule (``FlightModel.fin_gains``: time, attitude and rate gains) at the
  end of the parameter vector (``params[I_GAIN_N]`` nodes from ``N_PARAMS``), interpolated
  as the reference does; no nodes: the commanded-moment law for the fins too;
- the jets' valve: one first-order lag per axis (``params[I_JET_TAU]``, tau + delay of the
  lateral jets) on the jets' moment commands, its outputs the states ``y[Y_VALVE:]``
  (:func:`valve_kernel`).

:class:`CompiledFlight` holds the arrays; ``rhs(t, y)``, ``altitude(t, y)`` and
``outputs(ts, ys)`` (the named derived quantities of :data:`OUTPUTS` per sample) evaluate
them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from launcher_cli.physics.earth import OMEGA_E
from launcher_cli.physics.flight.atmosphere import TOP, us76_kernel
from launcher_cli.physics.flight.geodetic import eci_altitude, geodetic
from launcher_cli.physics.flight.guidance import N_GUIDANCE_PARAMS, command_kernel
from launcher_cli.physics.flight.interpolation import interp, interp_at, locate
from launcher_cli.physics.flight.quaternion import quat_rate, quat_to_dcm, unit_quat
from launcher_cli.physics.flight.rigid_body import (
    aero_body_forces,
    attitude_error,
    euler_rates,
    roll_jet_moment,
    translation_rates,
)
from launcher_cli.physics.flight.vector import clip, norm3

__all__ = ["CompiledFlight", "OUTPUTS", "compile_flight", "rhs_kernel", "derive_kernel",
           "outputs_kernel", "mass_props_kernel", "thrust_kernel", "I_MODE", "I_GUIDANCE",
           "I_FINS_ACTIVE", "I_GAIN_N", "N_PARAMS", "I_JET_TAU", "Y_VALVE", "N_STATE",
           "valve_kernel"]

F = NDArray[np.float64]

# indices of the parameter vector (``CompiledFlight.params``)
I_S_REF, I_WN, I_ZETA, I_WN_ROLL = 0, 1, 2, 3
I_FIN_K, I_FIN_STATION, I_FIN_MAX, I_FIN_RATE, I_FIN_TAU = 4, 5, 6, 7, 8
I_JET_FORCE, I_JET_STATION, I_JET_ROLL = 9, 10, 11
I_GRAVITY, I_ATMOSPHERE, I_J2ON, I_FINS_ACTIVE, I_HAS_AERO, I_HAS_WIND = 12, 13, 14, 15, 16, 17
I_JET_TAU = 18           # the jets' valve lag [s] (tau + delay); 0: none
I_MODE = 19
I_GUIDANCE = 20          # guidance.N_GUIDANCE_PARAMS values from here (layout: guidance.G_*)
I_GAIN_N = I_GUIDANCE + N_GUIDANCE_PARAMS   # nodes n of the fin gain schedule (0: none)
N_PARAMS = I_GAIN_N + 1  # then n times, n attitude gains [rad/rad], n rate gains [s]

# the state (reference.py's module docstring): ECI position, velocity, quaternion, body
# rates, fin deflections (pitch, yaw), then the moments the jets' valve delivers
Y_VALVE = 15             # roll, pitch, yaw jet moments [N m] (3)
N_STATE = 18


#: columns of ``CompiledFlight.outputs``
OUTPUTS = ("alt", "lat", "lon", "speed", "qbar", "mach", "alpha", "beta", "thrust", "m",
           "xcg", "ix", "it", "v_rel_x", "v_rel_y", "v_rel_z", "x_body_x", "x_body_y",
           "x_body_z", "rho", "p")


# ----------------------------------------------------------------------------- kernels

@njit(cache=True)
def mass_props_kernel(t, m_ab, m_t, m_rows, m_n):  # pragma: no cover - compiled
    """(m [kg], x_cg [m], I_x, I_t [kg m^2]) at time ``t`` [s] from the phase tables
    (:class:`CompiledFlight`'s ``mass_*``)."""
    k = 0
    for i in range(m_ab.shape[0]):
        if m_ab[i, 0] <= t:
            k = i
        if m_ab[i, 0] <= t < m_ab[i, 1]:
            break
    n = m_n[k]
    ts = m_t[k, :n]
    j = locate(t, ts)
    return (interp_at(t, ts, m_rows[k, :n, 0], j), interp_at(t, ts, m_rows[k, :n, 1], j),
            interp_at(t, ts, m_rows[k, :n, 2], j), interp_at(t, ts, m_rows[k, :n, 3], j))


@njit(cache=True)
def thrust_kernel(t, th_seg, th_t, th_f, th_n):  # pragma: no cover - compiled
    """(vacuum thrust [N], nozzle exit area [m^2]) at time ``t`` [s] from the stage tables
    (:class:`CompiledFlight`'s ``thrust_*``); (0, 0) outside every burn."""
    for i in range(th_seg.shape[0]):
        if th_seg[i, 0] <= t < th_seg[i, 1]:
            n = th_n[i]
            return interp(t - th_seg[i, 0], th_t[i, :n], th_f[i, :n]), th_seg[i, 2]
    return 0.0, 0.0


@njit(cache=True)
def derive_kernel(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind):
    # pragma: no cover - compiled
    """reference.derived: (c_bi, q, m, xcg, ix, it, lat, lon, alt, rho, p_a, mach, qbar,
    speed, vb, thrust, v_rel)."""
    q = unit_quat(y[6:10])
    c = quat_to_dcm(q)
    m, xcg, ix, it = mass_props_kernel(t, m_ab, m_t, m_rows, m_n)
    ang = OMEGA_E * t
    ca, sa = math.cos(ang), math.sin(ang)
    lat, lon, alt = geodetic(ca * y[0] + sa * y[1], -sa * y[0] + ca * y[1], y[2])
    if p[I_ATMOSPHERE] != 0.0:
        _temp, p_a, rho, a_s = us76_kernel(alt)
    else:
        p_a, rho, a_s = 0.0, 0.0, 340.0
    v_rel = np.array([y[3] + OMEGA_E * y[1], y[4] - OMEGA_E * y[0], y[5]])
    if p[I_HAS_WIND] != 0.0 and alt < TOP:
        j = locate(alt, wind[0])
        we = interp_at(alt, wind[0], wind[1], j)
        wno = interp_at(alt, wind[0], wind[2], j)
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
    speed = norm3(v_rel)
    qbar = 0.5 * rho * speed * speed
    mach = speed / a_s
    tv, ae = thrust_kernel(t, th_seg, th_t, th_f, th_n)
    thrust = max(tv - p_a * ae, 0.0) if tv > 0 else 0.0
    return (c, q, m, xcg, ix, it, lat, lon, alt, rho, p_a, mach, qbar, speed, vb, thrust,
            v_rel)


@njit(cache=True)
def valve_kernel(out, y, k, u, tau):  # pragma: no cover - compiled
    """The jets' valve on axis ``k`` (0 roll, 1 pitch, 2 yaw): the moment it delivers [N m]
    (the state ``y[Y_VALVE + k]``, or the command ``u`` [N m] itself without a lag) and the
    state's rate ``(u - m) / tau`` [N m/s] into ``out[Y_VALVE + k]`` (0 without a lag):
    the first-order lag of time constant ``tau`` [s], the valve's ``tau + delay`` (the
    documented reduction, :mod:`launcher_cli.physics.effectors`)."""
    i = Y_VALVE + k
    if tau > 0:
        out[i] = (u - y[i]) / tau
        return y[i]
    out[i] = 0.0
    return u


@njit(cache=True)
def rhs_kernel(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, aero, wind):
    # pragma: no cover - compiled
    (c, q, m, xcg, ix, it, lat, lon, alt, rho, p_a, mach, qbar, speed, vb, thrust,
     v_rel) = derive_kernel(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind)
    # forces and moments as scalars (fb*, mb*: body axes): no small arrays per evaluation
    fb0, fb1, fb2 = thrust, 0.0, 0.0
    mb0, mb1, mb2 = 0.0, 0.0, 0.0
    if p[I_HAS_AERO] != 0.0 and qbar > 0:
        fa0, fa1, fa2, _n_alpha, xcp = aero_body_forces(qbar, mach, vb, p[I_S_REF], aero)
        fb0 += fa0
        fb1 += fa1
        fb2 += fa2
        la = xcg - xcp
        mb1 += -la * fa2
        mb2 += la * fa1
    # attitude control
    r, v, w = y[0:3], y[3:6], y[10:13]
    cc = command_kernel(t, r, v, int(p[I_MODE]), p[I_GUIDANCE:I_GAIN_N])
    phi0, phi1, phi2 = attitude_error(c, cc)
    wr, wp, zeta2 = p[I_WN_ROLL], p[I_WN], 2 * p[I_ZETA]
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
        # the fin loop (reference.fin_command): delta_p = K_a phi_y - K_r w_y, yaw mirrored
        gt = p[N_PARAMS:N_PARAMS + n_gain]
        j = locate(t, gt)
        ka = interp_at(t, gt, p[N_PARAMS + n_gain:N_PARAMS + 2 * n_gain], j)
        kr = interp_at(t, gt, p[N_PARAMS + 2 * n_gain:N_PARAMS + 3 * n_gain], j)
        dp_cmd = clip(ka * phi1 - kr * w[1], -fin_max, fin_max)
        dy_cmd = clip(-(ka * phi2 - kr * w[2]), -fin_max, fin_max)
    elif fin_force > 0 and abs(l_fin) > 1e-6:
        dp_cmd = clip(-m_des1 / l_fin / fin_force, -fin_max, fin_max)
        dy_cmd = clip(m_des2 / l_fin / fin_force, -fin_max, fin_max)
    ff1, ff2 = fin_force * dy, fin_force * dp
    fb1 += ff1
    fb2 += ff2
    m_fin1, m_fin2 = -l_fin * ff2, l_fin * ff1
    mb0 += 0.0
    mb1 += m_fin1
    mb2 += m_fin2
    out = np.empty(N_STATE)
    jet_force, jet_roll = p[I_JET_FORCE], p[I_JET_ROLL]
    u0 = u1 = u2 = 0.0               # the jets' moment commands, through the valve
    if jet_force > 0 or jet_roll > 0:
        l_jet = abs(xcg - p[I_JET_STATION])
        lim_pitch = jet_force * l_jet
        u0 = roll_jet_moment(ix, phi0, w[0], wr, p[I_ZETA], jet_roll)
        if not gain_law:             # with the fin loop the jets carry roll only
            u1 = clip(m_des1 - m_fin1, -lim_pitch, lim_pitch)
            u2 = clip(m_des2 - m_fin2, -lim_pitch, lim_pitch)
    tau_j = p[I_JET_TAU]
    mb0 += valve_kernel(out, y, 0, u0, tau_j)
    mb1 += valve_kernel(out, y, 1, u1, tau_j)
    mb2 += valve_kernel(out, y, 2, u2, tau_j)
    if fins_active:
        tau, rate = p[I_FIN_TAU], p[I_FIN_RATE]
        ddp = clip((dp_cmd - dp) / tau, -rate, rate)
        ddy = clip((dy_cmd - dy) / tau, -rate, rate)
    else:
        ddp = ddy = 0.0
    translation_rates(out, v, r, c, fb0, fb1, fb2, m, p[I_GRAVITY] != 0.0, p[I_J2ON] != 0.0)
    out[10], out[11], out[12] = euler_rates(w, ix, it, mb0, mb1, mb2)
    out[6], out[7], out[8], out[9] = quat_rate(q, w)
    out[13] = ddp
    out[14] = ddy
    return out


@njit(cache=True)
def outputs_kernel(ts, ys, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind):
    # pragma: no cover - compiled
    out = np.empty((ts.shape[0], 21))
    for k in range(ts.shape[0]):
        (c, q, m, xcg, ix, it, lat, lon, alt, rho, p_a, mach, qbar, speed, vb, thrust,
         v_rel) = derive_kernel(ts[k], ys[k], p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f,
                          th_n, wind)
        alpha = math.atan2(vb[2], vb[0]) if speed > 1e-6 else 0.0
        beta = math.asin(clip(vb[1] / speed, -1.0, 1.0)) if speed > 1e-6 else 0.0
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
        if y.shape != (N_STATE,):      # the kernel does not check its bounds
            raise ValueError(f"the 6-DOF state has {N_STATE} numbers, not {y.shape}")
        return rhs_kernel(t, y, self.params, self.mass_ab, self.mass_t, self.mass_rows,
                    self.mass_n, self.thrust_seg, self.thrust_t, self.thrust_f,
                    self.thrust_n, self.aero, self.wind)

    def altitude(self, t: float, y: F) -> float:
        return float(eci_altitude(t, y))

    def outputs(self, ts: F, ys: F) -> dict[str, F]:
        """The :data:`OUTPUTS` at each sample (rows of ``ys``), by name."""
        a = outputs_kernel(np.ascontiguousarray(ts, dtype=float),
                     np.ascontiguousarray(ys, dtype=float), self.params, self.mass_ab,
                     self.mass_t, self.mass_rows, self.mass_n, self.thrust_seg,
                     self.thrust_t, self.thrust_f, self.thrust_n, self.wind)
        return {k: a[:, i] for i, k in enumerate(OUTPUTS)}

    def mass_props(self, t: float) -> tuple[float, float, float, float]:
        m = mass_props_kernel(t, self.mass_ab, self.mass_t, self.mass_rows, self.mass_n)
        return float(m[0]), float(m[1]), float(m[2]), float(m[3])


def compile_flight(mass: list[tuple[float, float, F, F]],
                   thrust: list[tuple[float, float, float, F, F]],
                   aero: tuple[F, F, F, F] | None, wind: tuple[F, F, F] | None,
                   guidance: tuple[int, F], *, s_ref: float, wn: float, zeta: float,
                   wn_roll: float, fin_k: float = 0.0, fin_station: float = 0.0,
                   fin_max: float = 0.35, fin_rate: float = 1.0, fin_tau: float = 0.02,
                   jet_force: float = 0.0, jet_station: float = 0.0,
                   jet_roll_moment: float = 0.0, jet_tau: float = 0.0,
                   gravity: bool = True,
                   atmosphere: bool = True, j2: bool = True,
                   fins_active: bool = True,
                   fin_gains: tuple[F, F, F] | None = None) -> CompiledFlight:
    """``mass``: (a, b, nodes, rows (m, x_cg, I_x, I_t)) per phase; ``thrust``: (t_ignition,
    t_burn-out, A_exit, nodes of t - t_ignition, vacuum thrust) per stage; ``aero``: (Mach,
    C_A, C_N_alpha, x_cp); ``wind``: (altitude, east, north); ``guidance``: a law's
    ``packed()``; the rest as :class:`launcher_cli.physics.flight.reference.FlightModel`."""
    n_gain = 0 if fin_gains is None else len(fin_gains[0])
    p = np.zeros(N_PARAMS + 3 * n_gain)
    p[I_S_REF], p[I_WN], p[I_ZETA], p[I_WN_ROLL] = s_ref, wn, zeta, wn_roll
    p[I_FIN_K], p[I_FIN_STATION], p[I_FIN_MAX] = fin_k, fin_station, fin_max
    p[I_FIN_RATE], p[I_FIN_TAU] = fin_rate, fin_tau
    p[I_JET_FORCE], p[I_JET_STATION], p[I_JET_ROLL] = jet_force, jet_station, jet_roll_moment
    p[I_JET_TAU] = jet_tau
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
