"""The flexible 6-DOF ascent: the rigid 6-DOF of :mod:`launcher_cli.physics.flight.compiled`
plus, in both lateral planes, the bending modes, the slosh pendulums, the second-order fin
actuators, the sensors at their stations and the sampled flight computer's filters.

**Coordinates and frames.**
The rigid states are the compiled flight's 15 (ECI position r, velocity v, attitude
quaternion body to ECI, body rates w, fin deflections d_p, d_y).  Body axes: x forward
along the axis, z = the pitch plane's lateral axis, y the yaw plane's.  Stations x [m]
from the nose, positive aft (docs/conventions.md).  The vehicle whose mass properties the
ascent's tables give (mass M, CG station x_c, transverse inertia I) is the *frozen*
vehicle, the liquids frozen in their tanks.

Each lateral plane k is written in the pitch loop's coordinates
(:mod:`launcher_cli.physics.pitch_loop`): a lateral axis (k = 0: body +z; k = 1: body
+y) and an angle theta_k about the axis that makes a lateral force F at station x give the
moment ``(x - x_c) F`` (k = 0: body +y, the nose-up pitch; k = 1: body -z).  Hence, for
k = 1, ``q_1 = -w_z`` and the moment ``M_z = -M_1``; the attitude error the computer sees is
``theta_0 = -phi_y`` and ``theta_1 = +phi_z`` (phi the small rotation from the body to the
commanded frame of the guidance law, as the rigid fin law uses it), so the rigid law
``d_p = K_a phi_y - K_r w_y``, ``d_y = -(K_a phi_z - K_r w_z)`` is ``u_k = -(K_a theta_k +
K_r q_k)`` in both planes; the fin force per rad N_f = qbar S_f C_N_f acts along the
plane's lateral axis at the fin station x_f.

Extra states (:func:`layout`), per plane: the actuator rate d_k'; the bending coordinates
eta_kj and their rates (modes j of the frozen vehicle, orthonormal to its rigid modes:
shape Z_j, slope Z_j', generalised mass M_j, frequency w_j, damping zeta_j, all
interpolated linearly in time between the flight points they come from); the pendulum
angles phi_ki of each tank i and their rates; the sensor filters; the roll jets' valve.

Bending (linear, as in the pitch loop; the same "model terms"):
``eta_j'' + 2 zeta_j w_j eta_j' + w_j^2 eta_j = sum_s Z_j(x_s) F_s / M_j`` over the lateral
point loads F_s of the plane: the fins (``N_f (d - Z'(x_f) eta - Z(x_f) eta' / V)``, the
bending-induced incidence of the fin root), the body's normal force at the centre of
pressure (the 6-DOF's nonlinear normal force of the air-relative velocity, wind and gust
included, plus ``-N_alpha (Z'(x_cp) eta + Z(x_cp) eta' / V)``) and the thrust follower at
the nozzle (``-T sum Z'(x_n) eta``).  The same loads act on the rigid body (lateral force
and moment ``(x_s - x_c) F_s``).  The slosh-bending hinge coupling of the pitch loop is
not carried here (a listed gap).

Slosh (nonlinear, planar in each plane): pendulum i of mass m_i, length l_i, hinge at
station h_i (SP-106 parameters of the flight points, as ``hopf`` and ``margins``), at
angle phi from the body axis (bob aft of the hinge at ``d = l (-cos phi, sin phi)`` in the
plane's (x, lateral) axes), damping ``c/(m l) = 2 zeta w l`` with ``w^2 = f_x / l``.  The
whole system (frozen vehicle + deviation of each bob from its frozen place) is exact for
the momentum and for the moment about the frozen CG:

- lateral: ``M dA + sum m l cos(phi) phi'' = sum m l sin(phi) phi'^2``
- moment: ``I theta'' + sum (x_b - x_c) m l cos(phi) phi'' = M_k + sum (x_b - x_c) m l
  sin(phi) phi'^2 - sum m l sin(phi) f_x``
- pendulum: ``l phi'' + (l - b cos(phi)) theta'' + cos(phi) dA = -f_x sin(phi) -
  cos(phi) (f_z + c_z) - 2 zeta w l phi'``

with dA the lateral acceleration of the frozen CG the pendulums add, ``b = x_c - h`` the
hinge ahead of the CG, ``x_b = h + l cos(phi)``, f_x, f_z the axial and lateral specific
force of the frozen vehicle without the pendulums' reactions, c_z the centripetal term
``(w x (w x r_h))`` at the hinge.  Linearised at small phi these are the pitch loop's
equations (there written for the non-sloshing body).  Neglected: the products of two
small quantities in the bob's relative acceleration (Coriolis ``2 w x v_rel``, ``w' x
dr``) and ``(1 - cos phi) f_z`` in the moment.  The pendulums add to the rigid body's
lateral accelerations and replace its two transverse angular accelerations by theta''.

Actuator (each plane): ``d'' = w_a^2 (u - d) - 2 zeta_a w_a d'``, the rate d' held within
the rate limit and d within the position limit (hard stops), u the delayed command.

Jets (roll; through the fin phase the lateral jets carry roll only, as in the rigid
model): the computer evaluates the rigid model's roll law
(:func:`~launcher_cli.physics.flight.rigid_body.roll_jet_moment`, clipped to the jets' roll
moment) at each sample; the command is held, reaches the valve after the computation delay
plus the valve's pure delay, and the valve delivers it through its first-order lag
``m' = (u - m) / tau`` (one state; no state without a lag): the jets' actuator of the pitch
loop's jet phase (``delay_s``, ``time_constant_s`` of ``vehicle.effectors.lateral_jets``).

Sensors (each plane): the IMU reads ``theta_k + sum_j s_imu,j eta_j``, the gyro ``q_k + sum_j
s_gyro,j eta_j'`` (s the blended slopes of the flight points), each through its
first-order lag (bandwidth, if any) and its anti-alias Butterworth (cut-off, if any), the
realisation of the pitch loop's ``_channel``.

The flight computer is sampled (:func:`discrete_filter`, :class:`Computer`): the Eq. 20
sections each by the bilinear transform prewarped at its numerator frequency, as the pitch
loop's ``discrete_loop`` realises them; the command ``u = -(K_a y_att + K_r y_rate + K_i
x_int)`` is held for one sample and reaches the actuator after the actuator's and the
computation delays (:func:`advance` integrates one sample period at a time, split at the
delay's fraction of a sample, as the zero-order hold with delay of ``discrete_loop``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit
from numpy.typing import NDArray

from launcher_cli.physics.earth import OMEGA_E
from launcher_cli.physics.flight.compiled import (
    I_FIN_K,
    I_FIN_STATION,
    I_FINS_ACTIVE,
    I_GRAVITY,
    I_GUIDANCE,
    I_HAS_AERO,
    I_J2ON,
    I_JET_ROLL,
    I_MODE,
    I_S_REF,
    I_WN_ROLL,
    I_ZETA,
    CompiledFlight,
    derive_kernel,
    mass_props_kernel,
)
from launcher_cli.physics.flight.guidance import N_GUIDANCE_PARAMS, command_kernel
from launcher_cli.physics.flight.interpolation import locate
from launcher_cli.physics.flight.quaternion import quat_rate, quat_to_dcm, unit_quat
from launcher_cli.physics.flight.rigid_body import (
    aero_body_forces,
    attitude_error,
    euler_rates,
    roll_jet_moment,
    translation_rates,
)
from launcher_cli.physics.flight.vector import clip
from launcher_cli.physics.pitch_loop import Section, filter_system, series

__all__ = ["MODE_COLS", "PEND_COLS", "FlexTables", "FlexParams", "Layout", "layout",
           "flex_rhs_kernel", "measure_kernel", "air_kernel", "advance", "discrete_filter",
           "tustin",
           "Computer", "N_RIGID", "P_VALVE_TAU", "roll_kernel", "jet_hold", "P_ACT_WN",
           "P_ACT_ZETA", "P_FIN_MAX", "P_FIN_RATE",
           "P_IMU_BW", "P_GYRO_BW", "P_IMU_AA", "P_GYRO_AA", "P_NOZZLE", "P_FOLLOWER",
           "P_BEND_AERO", "P_GUST_T0", "P_GUST_LEN", "P_GUST_E", "P_GUST_N",
           "P_SHEAR", "P_SHEAR_ALT", "advance_split", "multisine", "identify_response",
           "N_FLEX_PARAMS", "M_OMEGA", "M_ZETA", "M_MASS", "M_Z_FIN",
           "M_S_FIN", "M_Z_CP", "M_S_CP", "M_Z_NOZ", "M_S_NOZ", "M_S_IMU", "M_S_GYRO",
           "Q_MASS", "Q_LENGTH", "Q_HINGE", "Q_ZETA", "FlexModel", "fly_kernel",
           "N_PROBE", "PR_EXC_START", "PR_EXC_END", "PR_AMPLITUDE", "PR_PERT_START",
           "PR_PERT_END", "PR_GAIN_SCALE", "PR_EXTRA_DELAY"]

F = NDArray[np.float64]

N_RIGID = 15

# columns of the mode table (FlexTables.modes[t, j, :])
M_OMEGA, M_ZETA, M_MASS = 0, 1, 2           # [rad/s], [1], [kg]
M_Z_FIN, M_S_FIN, M_Z_CP, M_S_CP, M_Z_NOZ, M_S_NOZ = 3, 4, 5, 6, 7, 8   # [1], [1/m]
M_S_IMU, M_S_GYRO = 9, 10                   # blended sensor slopes [1/m]
MODE_COLS = 11
# columns of the pendulum table (FlexTables.pendulums[t, i, :])
Q_MASS, Q_LENGTH, Q_HINGE, Q_ZETA = 0, 1, 2, 3   # [kg], [m], station [m], [1]
PEND_COLS = 4

# the flexible parameter vector (FlexParams.vector)
P_ACT_WN, P_ACT_ZETA, P_FIN_MAX, P_FIN_RATE = 0, 1, 2, 3   # [rad/s], [1], [rad], [rad/s]
P_IMU_BW, P_GYRO_BW, P_IMU_AA, P_GYRO_AA = 4, 5, 6, 7      # [rad/s]; 0: none
P_NOZZLE, P_FOLLOWER, P_BEND_AERO = 8, 9, 10               # station [m], switches
P_GUST_T0, P_GUST_LEN, P_GUST_E, P_GUST_N = 11, 12, 13, 14  # [s], [s], [m/s], [m/s]
P_SHEAR, P_SHEAR_ALT = 15, 16                              # [m/s per m] along the gust dir, [m]
P_VALVE_TAU = 17                                           # the jets' valve lag [s]; 0: none
N_FLEX_PARAMS = 18


@dataclass(frozen=True)
class FlexTables:
    """Mode and pendulum data at flight times, interpolated linearly between them.

    ``times`` (n_t,) [s]; ``modes`` (n_t, n_modes, :data:`MODE_COLS`); ``pendulums``
    (n_t, n_pend, :data:`PEND_COLS`).  A mode's sign must be consistent from one time to the
    next (the caller aligns them)."""

    times: F
    modes: F
    pendulums: F

    @property
    def n_modes(self) -> int:
        return int(self.modes.shape[1])

    @property
    def n_pendulums(self) -> int:
        return int(self.pendulums.shape[1])


@dataclass(frozen=True)
class FlexParams:
    """Actuator, sensors, model-term switches, gust (SI; 0 for a sensor filter: none).

    Gust: a discrete 1-cosine ``w(t) = (1 - cos(2 pi (t - t0) / L)) / 2 (E, N)`` over
    ``t0 <= t <= t0 + L`` [s] (E, N the peak east and north components [m/s]); shear: a
    wind along the gust's direction growing by ``shear`` [m/s per m] above ``shear_alt``
    [m] (0: none)."""

    actuator_wn: float
    actuator_zeta: float
    fin_max: float
    fin_rate: float
    imu_bandwidth: float = 0.0
    gyro_bandwidth: float = 0.0
    imu_anti_alias: float = 0.0
    gyro_anti_alias: float = 0.0
    nozzle_station: float = 0.0
    thrust_follower: bool = True
    bending_aerodynamics: bool = True
    gust_t0: float = 0.0
    gust_length: float = 0.0
    gust_east: float = 0.0
    gust_north: float = 0.0
    shear: float = 0.0
    shear_altitude: float = 0.0
    valve_tau: float = 0.0

    @property
    def vector(self) -> F:
        p = np.zeros(N_FLEX_PARAMS)
        p[P_ACT_WN], p[P_ACT_ZETA] = self.actuator_wn, self.actuator_zeta
        p[P_FIN_MAX], p[P_FIN_RATE] = self.fin_max, self.fin_rate
        p[P_IMU_BW], p[P_GYRO_BW] = self.imu_bandwidth, self.gyro_bandwidth
        p[P_IMU_AA], p[P_GYRO_AA] = self.imu_anti_alias, self.gyro_anti_alias
        p[P_NOZZLE], p[P_FOLLOWER] = self.nozzle_station, self.thrust_follower
        p[P_BEND_AERO] = self.bending_aerodynamics
        p[P_GUST_T0], p[P_GUST_LEN] = self.gust_t0, self.gust_length
        p[P_GUST_E], p[P_GUST_N] = self.gust_east, self.gust_north
        p[P_SHEAR], p[P_SHEAR_ALT] = self.shear, self.shear_altitude
        p[P_VALVE_TAU] = self.valve_tau
        return p


@dataclass(frozen=True)
class Layout:
    """Offsets of the extra states in the flexible state vector (per plane k, index
    ``o + k * n`` for a block of n)."""

    n_modes: int
    n_pend: int
    act_rate: int = N_RIGID                    # d_k' (2)
    eta: int = 0                               # eta_kj (2 n_modes)
    eta_rate: int = 0
    phi: int = 0                               # phi_ki (2 n_pend)
    phi_rate: int = 0
    sensors: int = 0                           # per plane: imu lag, imu aa (2), gyro lag,
    #                                            gyro aa (2): 12 in all
    valve: int = 0                             # the roll jets' valve output [N m] (1)
    size: int = 0
    names: list[str] = field(default_factory=list)


def layout(n_modes: int, n_pend: int) -> Layout:
    """The state layout for ``n_modes`` modes and ``n_pend`` pendulums per plane."""
    eta = N_RIGID + 2
    eta_rate = eta + 2 * n_modes
    phi = eta_rate + 2 * n_modes
    phi_rate = phi + 2 * n_pend
    sensors = phi_rate + 2 * n_pend
    valve = sensors + 12
    size = valve + 1
    return Layout(n_modes, n_pend, N_RIGID, eta, eta_rate, phi, phi_rate, sensors, valve,
                  size)


# ----------------------------------------------------------------------------- kernels

@njit(cache=True)
def _span(t, tt):  # pragma: no cover - compiled
    """(j0, j1, w): the table rows at time t are ``tab[j0] + w (tab[j1] - tab[j0])``
    (linear between the flight times ``tt``, held outside them)."""
    n_t = tt.shape[0]
    if n_t == 1 or t <= tt[0]:
        return 0, 0, 0.0
    if t >= tt[n_t - 1]:
        return n_t - 1, n_t - 1, 0.0
    j = locate(t, tt)
    return j, j + 1, (t - tt[j]) / (tt[j + 1] - tt[j])


@njit(cache=True)
def _row_into(out, tab, j0, j1, w):  # pragma: no cover - compiled
    """``out[:, :] = tab[j0] + w (tab[j1] - tab[j0])`` (see :func:`_span`)."""
    for a in range(tab.shape[1]):
        for b in range(tab.shape[2]):
            out[a, b] = tab[j0, a, b] + w * (tab[j1, a, b] - tab[j0, a, b])


@njit(cache=True)
def _row(tab, t, tt):  # pragma: no cover - compiled
    """Linear interpolation of the rows of ``tab`` (n_t, n, c) at time t (held outside)."""
    out = np.empty((tab.shape[1], tab.shape[2]))
    j0, j1, w = _span(t, tt)
    _row_into(out, tab, j0, j1, w)
    return out


@njit(cache=True)
def _gust(t, alt, fp):  # pragma: no cover - compiled
    """(east, north) of the 1-cosine gust plus the shear at time t, altitude alt [m/s]."""
    e, n = 0.0, 0.0
    t0, ln = fp[P_GUST_T0], fp[P_GUST_LEN]
    ge, gn = fp[P_GUST_E], fp[P_GUST_N]
    if ln > 0 and t0 <= t <= t0 + ln:
        s = 0.5 * (1.0 - math.cos(2 * math.pi * (t - t0) / ln))
        e += s * ge
        n += s * gn
    if fp[P_SHEAR] != 0.0 and alt > fp[P_SHEAR_ALT]:
        g = math.hypot(ge, gn)
        if g > 0:
            w = fp[P_SHEAR] * (alt - fp[P_SHEAR_ALT])
            e += w * ge / g
            n += w * gn / g
    return e, n


@njit(cache=True)
def _attitude_error(t, y, c, i_mode, g):  # pragma: no cover - compiled
    """(phi_x, phi_y, phi_z): the small rotation from the body to the commanded frame."""
    return attitude_error(c, command_kernel(t, y[0:3], y[3:6], i_mode, g))


@njit(cache=True)
def _air(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind, fp):
    # pragma: no cover - compiled
    """derive_kernel with the gust and shear of ``fp`` added to the mission wind."""
    (c, q, m, xcg, ix, it, lat, lon, alt, rho, _p_a, mach, qbar, speed, vb, thrust,
     v_rel) = derive_kernel(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind)
    # the gust and shear: an extra wind (east, north) at the vehicle
    ge, gn = _gust(t, alt, fp)
    if ge != 0.0 or gn != 0.0:
        ang = OMEGA_E * t
        ca, sa = math.cos(ang), math.sin(ang)
        sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
        w0 = ge * -so + gn * (-sl * co)
        w1 = ge * co + gn * (-sl * so)
        w2 = gn * cl
        v_rel = v_rel.copy()
        v_rel[0] -= ca * w0 - sa * w1
        v_rel[1] -= sa * w0 + ca * w1
        v_rel[2] -= w2
        for j in range(3):
            vb[j] = c[0, j] * v_rel[0] + c[1, j] * v_rel[1] + c[2, j] * v_rel[2]
        speed_new = math.sqrt(v_rel[0] ** 2 + v_rel[1] ** 2 + v_rel[2] ** 2)
        if speed > 0:
            mach = mach * speed_new / speed
        speed = speed_new
        qbar = 0.5 * rho * speed * speed
    return (c, q, m, xcg, ix, it, lat, lon, alt, rho, mach, qbar, speed, vb, thrust, v_rel)


@njit(cache=True)
def air_kernel(ts, ys, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind, fp):
    # pragma: no cover - compiled
    """(qbar [Pa], total angle of attack [rad], alpha, beta [rad]) at each sample, the
    gust included."""
    out = np.empty((ts.shape[0], 4))
    for k in range(ts.shape[0]):
        r = _air(ts[k], ys[k], p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind, fp)
        qbar, speed, vb = r[11], r[12], r[13]
        out[k, 0] = qbar
        out[k, 1] = math.atan2(math.hypot(vb[1], vb[2]), vb[0]) if speed > 1e-6 else 0.0
        out[k, 2] = math.atan2(vb[2], vb[0]) if speed > 1e-6 else 0.0
        out[k, 3] = math.asin(clip(vb[1] / speed, -1.0, 1.0)) if speed > 1e-6 else 0.0
    return out


@njit(cache=True)
def _reading(i, phy, phz, y, lay, md):  # pragma: no cover - compiled
    """The unfiltered reading i of (theta_0, q_0, theta_1, q_1) of the blended units:
    the rigid attitude error or rate plus the bending slopes times the modal coordinates
    (``phy``, ``phz``: the attitude error's body y and z components [rad])."""
    nm, e0, er0 = lay[0], lay[2], lay[3]
    k, ch = i // 2, i % 2
    if i == 0:
        x = -phy
    elif i == 1:
        x = y[11]
    elif i == 2:
        x = phz
    else:
        x = -y[12]
    if ch == 0:
        for j in range(nm):
            x += md[j, M_S_IMU] * y[e0 + k * nm + j]
    else:
        for j in range(nm):
            x += md[j, M_S_GYRO] * y[er0 + k * nm + j]
    return x


@njit(cache=True)
def _measure_into(out, t, y, lay, p, i_mode, fp, tt, modes, md):  # pragma: no cover
    """The sensed (theta_0, q_0, theta_1, q_1) into ``out``: the last filter state of each
    channel, or the raw reading where a channel has no filter (``md``: workspace for the
    interpolated mode table)."""
    j0, j1, w = _span(t, tt)
    _row_into(md, modes, j0, j1, w)
    c = quat_to_dcm(unit_quat(y[6:10]))
    _phx, phy, phz = _attitude_error(t, y, c, i_mode, p[I_GUIDANCE:I_GUIDANCE
                                                          + N_GUIDANCE_PARAMS])
    s0 = lay[5]
    for k in range(2):
        for ch in range(2):
            o = s0 + 6 * k + 3 * ch
            bw = fp[P_IMU_BW + ch]
            aa = fp[P_IMU_AA + ch]
            if aa > 0:
                out[2 * k + ch] = y[o + 1]
            elif bw > 0:
                out[2 * k + ch] = y[o]
            else:
                out[2 * k + ch] = _reading(2 * k + ch, phy, phz, y, lay, md)


@njit(cache=True)
def measure_kernel(t, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t,
                   th_f, th_n, aero, wind, fp, tt, modes, pend):  # pragma: no cover
    """The sensed (theta_0, q_0, theta_1, q_1): the last filter state of each channel, or
    the raw reading where a channel has no filter."""
    out = np.empty(4)
    md = np.empty((modes.shape[1], modes.shape[2]))
    _measure_into(out, t, y, lay, p, i_mode, fp, tt, modes, md)
    return out


@njit(cache=True)
def _plane_loads(y, e0, er0, nm, k, md, f_cp, n_alpha, n_fin, d, vel, thrust, bend_aero,
                 follower):  # pragma: no cover - compiled
    """(body normal force at the cp, fin force, thrust follower) [N] of plane k: the rigid
    loads ``f_cp`` and ``n_fin d`` with the bending-induced incidence and the follower of
    the modal coordinates (module docstring)."""
    f_fin = n_fin * d
    f_noz = 0.0
    for j in range(nm):
        eta = y[e0 + k * nm + j]
        etad = y[er0 + k * nm + j]
        if bend_aero:
            f_cp -= n_alpha * (md[j, M_S_CP] * eta + md[j, M_Z_CP] * etad / vel)
            f_fin -= n_fin * (md[j, M_S_FIN] * eta + md[j, M_Z_FIN] * etad / vel)
        if follower:
            f_noz -= thrust * md[j, M_S_NOZ] * eta
    return f_cp, f_fin, f_noz


@njit(cache=True)
def _slosh_plane(out, k, y, ph0, pr0, npd, pd, m, it, xcg, alpha0, fx, f_lat, w, axis):
    # pragma: no cover - compiled
    """(dA, theta'') of plane k with its pendulums (the module docstring's lateral, moment
    and pendulum equations), the pendulums' angle rates and accelerations into ``out``.
    The pendulum rows are eliminated (each is ``l phi'' = r - cos(phi) dA - (l - b
    cos(phi)) theta''``), leaving a 2 x 2 system in (dA, theta'') solved by Cramer's rule.
    ``alpha0``: the plane's angular acceleration without the pendulums; ``axis``: the
    plane's lateral body axis (2: z, 1: y) for the hinge's centripetal term."""
    if npd == 0:
        return 0.0, alpha0
    a00, a01, a10, a11 = m, 0.0, 0.0, it
    r0, r1 = 0.0, it * alpha0
    w0, w1, w2 = w[0], w[1], w[2]
    for i in range(npd):
        mi, li, hi, zi = pd[i, Q_MASS], pd[i, Q_LENGTH], pd[i, Q_HINGE], pd[i, Q_ZETA]
        ph = y[ph0 + k * npd + i]
        phd = y[pr0 + k * npd + i]
        cph, sph = math.cos(ph), math.sin(ph)
        b = xcg - hi
        xb = hi + li * cph
        # centripetal acceleration of the hinge w x (w x r_h), r_h = b along body x
        wxr0, wxr1, wxr2 = w1 * 0.0 - w2 * 0.0, w2 * b - w0 * 0.0, w0 * 0.0 - w1 * b
        cen0 = w1 * wxr2 - w2 * wxr1
        cen_lat = w0 * wxr1 - w1 * wxr0 if axis == 2 else w2 * wxr0 - w0 * wxr2
        fhx = fx + cen0
        fhz = f_lat + cen_lat
        wi = math.sqrt(fhx / li) if fhx > 0 else 0.0
        c0 = mi * li * cph
        c1 = (xb - xcg) * mi * li * cph
        r0 += mi * li * sph * phd * phd
        r1 += (xb - xcg) * mi * li * sph * phd * phd - mi * li * sph * fhx
        ri = -fhx * sph - cph * fhz - 2 * zi * wi * li * phd
        gi = li - b * cph
        a00 -= c0 * cph / li
        a01 -= c0 * gi / li
        r0 -= c0 * ri / li
        a10 -= c1 * cph / li
        a11 -= c1 * gi / li
        r1 -= c1 * ri / li
        out[ph0 + k * npd + i] = phd
        out[pr0 + k * npd + i] = ri          # the pendulum row's right side, for now
    det = a00 * a11 - a01 * a10
    da = (r0 * a11 - a01 * r1) / det
    th2 = (a00 * r1 - a10 * r0) / det
    for i in range(npd):
        li, hi = pd[i, Q_LENGTH], pd[i, Q_HINGE]
        cph = math.cos(y[ph0 + k * npd + i])
        o = pr0 + k * npd + i
        out[o] = (out[o] - cph * da - (li - (xcg - hi) * cph) * th2) / li
    return da, th2


@njit(cache=True)
def _valve_moment(out, y, u, iv, tau):  # pragma: no cover - compiled
    """The jets' valve: the moment it delivers [N m] (its state ``y[iv]``, or the command
    ``u`` [N m] itself without a lag) and its rate ``(u - m) / tau`` into ``out[iv]`` (the
    first-order lag ``time_constant_s`` of ``vehicle.effectors.lateral_jets``, as the pitch
    loop's jet actuator)."""
    if tau > 0:
        out[iv] = (u - y[iv]) / tau
        return y[iv]
    out[iv] = 0.0
    return u


@njit(cache=True)
def _roll_command(t, y, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n,
                  wind):  # pragma: no cover - compiled
    """The roll jets' moment command [N m] the computer sends at sample time t: the rigid
    model's roll law (:func:`~launcher_cli.physics.flight.rigid_body.roll_jet_moment`,
    clipped to the jets' roll moment) of the roll attitude error and rate at the sample."""
    if p[I_JET_ROLL] <= 0:
        return 0.0
    c = quat_to_dcm(unit_quat(y[6:10]))
    _m, _xcg, ix, _it = mass_props_kernel(t, m_ab, m_t, m_rows, m_n)
    phx, _phy, _phz = _attitude_error(t, y, c, i_mode, p[I_GUIDANCE:I_GUIDANCE
                                                          + N_GUIDANCE_PARAMS])
    return roll_jet_moment(ix, phx, y[10], p[I_WN_ROLL], p[I_ZETA], p[I_JET_ROLL])


@njit(cache=True)
def roll_kernel(t, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n,
                aero, wind, fp, tt, modes, pend):  # pragma: no cover - compiled
    """:func:`_roll_command` with the kernels' arguments (:attr:`FlexModel.kernel_args`)."""
    return _roll_command(t, y, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n,
                         wind)


@njit(cache=True)
def _flex_rhs(out, t, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f,
              th_n, aero, wind, fp, tt, modes, pend, md, pd):  # pragma: no cover
    """:func:`flex_rhs_kernel` into ``out``; ``md``, ``pd``: workspaces for the
    interpolated mode and pendulum tables."""
    nm, npd = lay[0], lay[1]
    e0, er0, ph0, s0, pr0 = lay[2], lay[3], lay[4], lay[5], lay[6]
    (c, q, m, xcg, ix, it, lat, lon, alt, rho, mach, qbar, speed, vb, thrust,
     v_rel) = _air(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind, fp)
    j0, j1, wt = _span(t, tt)
    _row_into(md, modes, j0, j1, wt)
    _row_into(pd, pend, j0, j1, wt)
    for i in range(out.shape[0]):
        out[i] = 0.0
    r, v, w = y[0:3], y[3:6], y[10:13]
    phx, phy, phz = _attitude_error(t, y, c, i_mode, p[I_GUIDANCE:I_GUIDANCE
                                                         + N_GUIDANCE_PARAMS])
    # plane loads: the body's normal force at the cp (per plane: body z, body y), the fins,
    # the thrust follower; lateral force and moment about the frozen CG
    fb0 = thrust
    f_cp0, f_cp1, n_alpha, xcp = 0.0, 0.0, 0.0, xcg
    if p[I_HAS_AERO] != 0.0 and qbar > 0:
        fa0, fa1, fa2, n_alpha, xcp = aero_body_forces(qbar, mach, vb, p[I_S_REF], aero)
        fb0 += fa0
        f_cp0, f_cp1 = fa2, fa1
    fins_active = p[I_FINS_ACTIVE] != 0.0
    n_fin = qbar * p[I_FIN_K] if fins_active else 0.0
    x_fin = p[I_FIN_STATION]
    x_noz = fp[P_NOZZLE]
    vel = max(speed, 1.0)
    bend_aero, follower = fp[P_BEND_AERO] != 0.0, fp[P_FOLLOWER] != 0.0
    fc0, ff0, fn0 = _plane_loads(y, e0, er0, nm, 0, md, f_cp0, n_alpha, n_fin, y[13], vel,
                                 thrust, bend_aero, follower)
    fc1, ff1, fn1 = _plane_loads(y, e0, er0, nm, 1, md, f_cp1, n_alpha, n_fin, y[14], vel,
                                 thrust, bend_aero, follower)
    fb2 = fc0 + ff0 + fn0
    fb1 = fc1 + ff1 + fn1
    mb1 = (xcp - xcg) * fc0 + (x_fin - xcg) * ff0 + (x_noz - xcg) * fn0
    mb2 = -((xcp - xcg) * fc1 + (x_fin - xcg) * ff1 + (x_noz - xcg) * fn1)
    mb0 = 0.0
    if p[I_JET_ROLL] > 0:        # roll: the sampled jet command u[2] through the valve
        mb0 += _valve_moment(out, y, u[2], lay[7], fp[P_VALVE_TAU])
    translation_rates(out, v, r, c, fb0, fb1, fb2, m, p[I_GRAVITY] != 0.0,
                      p[I_J2ON] != 0.0)
    out[10], a_y, a_z = euler_rates(w, ix, it, mb0, mb1, mb2)
    out[6], out[7], out[8], out[9] = quat_rate(q, w)
    # slosh: per plane, the pendulums' coupled accelerations (module docstring)
    fx = fb0 / m
    da0, th0 = _slosh_plane(out, 0, y, ph0, pr0, npd, pd, m, it, xcg, a_y, fx, fb2 / m, w, 2)
    da1, th1 = _slosh_plane(out, 1, y, ph0, pr0, npd, pd, m, it, xcg, -a_z, fx, fb1 / m, w,
                            1)
    for i in range(3):
        out[3 + i] += c[i, 2] * da0 + c[i, 1] * da1
    out[11] = th0
    out[12] = -th1
    # bending
    for k in range(2):
        f_cp, f_fin, f_noz = (fc0, ff0, fn0) if k == 0 else (fc1, ff1, fn1)
        for j in range(nm):
            ie, ir = e0 + k * nm + j, er0 + k * nm + j
            om, ze, gm = md[j, M_OMEGA], md[j, M_ZETA], md[j, M_MASS]
            qj = md[j, M_Z_FIN] * f_fin + md[j, M_Z_CP] * f_cp + md[j, M_Z_NOZ] * f_noz
            out[ie] = y[ir]
            out[ir] = qj / gm - 2 * ze * om * y[ir] - om * om * y[ie]
    # actuators: second order, rate and position limits
    wa, za = fp[P_ACT_WN], fp[P_ACT_ZETA]
    fmax, rmax = fp[P_FIN_MAX], fp[P_FIN_RATE]
    for k in range(2):
        d = y[13 + k]
        dd = y[N_RIGID + k]
        if fins_active:
            acc = wa * wa * (clip(u[k], -fmax, fmax) - d) - 2 * za * wa * dd
            if (dd >= rmax and acc > 0) or (dd <= -rmax and acc < 0):
                acc = 0.0
            rate = dd
            if (d >= fmax and rate > 0) or (d <= -fmax and rate < 0):
                rate = 0.0
                if (d >= fmax and acc > 0) or (d <= -fmax and acc < 0):
                    acc = 0.0
            out[13 + k] = rate
            out[N_RIGID + k] = acc
    # sensors: lag then anti-alias filter, per channel
    for k in range(2):
        for ch in range(2):
            o = s0 + 6 * k + 3 * ch
            bw = fp[P_IMU_BW + ch]
            aa = fp[P_IMU_AA + ch]
            x_in = _reading(2 * k + ch, phy, phz, y, lay, md)
            if bw > 0:
                out[o] = bw * (x_in - y[o])
                x_in = y[o]
            if aa > 0:
                out[o + 1] = y[o + 2]
                out[o + 2] = aa * aa * (x_in - y[o + 1]) - math.sqrt(2.0) * aa * y[o + 2]


@njit(cache=True)
def flex_rhs_kernel(t, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t,
                    th_f, th_n, aero, wind, fp, tt, modes, pend):  # pragma: no cover
    """dy/dt of the flexible vehicle (module docstring) with the fin commands ``u`` (2,)
    [rad] (after their delay) held.  ``lay``: (n_modes, n_pend, eta, eta_rate, phi,
    sensors, phi_rate) offsets; ``p``: the rigid parameter vector; ``i_mode``:
    the guidance law's mode."""
    out = np.empty(y.shape[0])
    md = np.empty((modes.shape[1], modes.shape[2]))
    pd = np.empty((pend.shape[1], pend.shape[2]))
    _flex_rhs(out, t, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f,
              th_n, aero, wind, fp, tt, modes, pend, md, pd)
    return out


@njit(cache=True)
def _rk4_into(t0, t1, n, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t,
              th_f, th_n, aero, wind, fp, tt, modes, pend, ws, md, pd):
    # pragma: no cover - compiled
    """``n`` RK4 steps from t0 to t1 [s] with ``u`` held, ``y`` advanced in place; ``ws``
    (5, size), ``md``, ``pd``: workspaces."""
    h = (t1 - t0) / n
    k1, k2, k3, k4, ya = ws[0], ws[1], ws[2], ws[3], ws[4]
    size = y.shape[0]
    fmax, rmax = fp[P_FIN_MAX], fp[P_FIN_RATE]
    for s in range(n):
        t = t0 + s * h
        _flex_rhs(k1, t, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f,
                  th_n, aero, wind, fp, tt, modes, pend, md, pd)
        for i in range(size):
            ya[i] = y[i] + h / 2 * k1[i]
        _flex_rhs(k2, t + h / 2, ya, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg,
                  th_t, th_f, th_n, aero, wind, fp, tt, modes, pend, md, pd)
        for i in range(size):
            ya[i] = y[i] + h / 2 * k2[i]
        _flex_rhs(k3, t + h / 2, ya, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg,
                  th_t, th_f, th_n, aero, wind, fp, tt, modes, pend, md, pd)
        for i in range(size):
            ya[i] = y[i] + h * k3[i]
        _flex_rhs(k4, t + h, ya, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t,
                  th_f, th_n, aero, wind, fp, tt, modes, pend, md, pd)
        for i in range(size):
            y[i] = y[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
        # the hard stops: a step that crossed a limit ends on it
        for k in range(2):
            y[13 + k] = clip(y[13 + k], -fmax, fmax)
            y[N_RIGID + k] = clip(y[N_RIGID + k], -rmax, rmax)
        nq = math.sqrt(y[6] ** 2 + y[7] ** 2 + y[8] ** 2 + y[9] ** 2)
        for i in range(6, 10):
            y[i] /= nq


@njit(cache=True)
def _rk4(t0, t1, n, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t,
         th_f, th_n, aero, wind, fp, tt, modes, pend):  # pragma: no cover - compiled
    yy = y.copy()
    ws = np.empty((5, y.shape[0]))
    md = np.empty((modes.shape[1], modes.shape[2]))
    pd = np.empty((pend.shape[1], pend.shape[2]))
    _rk4_into(t0, t1, n, yy, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f,
              th_n, aero, wind, fp, tt, modes, pend, ws, md, pd)
    return yy


# probe vector of :func:`fly_kernel`
PR_EXC_START, PR_EXC_END, PR_AMPLITUDE, PR_PERT_START, PR_PERT_END = 0, 1, 2, 3, 4
PR_GAIN_SCALE, PR_EXTRA_DELAY = 5, 6
N_PROBE = 7


@njit(cache=True)
def _multisine_at(t, omegas, amplitude):  # pragma: no cover - compiled
    """:func:`multisine` at one time t [s]."""
    n = omegas.shape[0]
    s = 0.0
    for j in range(n):
        s += math.sin(omegas[j] * t + -math.pi * j * (j - 1) / n)
    return amplitude * s


@njit(cache=True)
def _filter_step(x, a, b, c, d, v):  # pragma: no cover - compiled
    """One sample of a discrete filter (A, B, C, D) of state ``x`` (advanced in place) with
    the input v: its output ``C x + D v``."""
    n = x.shape[0]
    y = d[0, 0] * v
    acc = 0.0
    for i in range(n):
        acc += c[0, i] * x[i]
    y += acc
    xn = np.empty(n)
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += a[i, j] * x[j]
        xn[i] = s + b[i, 0] * v
    for i in range(n):
        x[i] = xn[i]
    return y


@njit(cache=True)
def fly_kernel(ts, dt, n_sub, nd, frac, nd_j, frac_j, gains, fa_a, fa_b, fa_c, fa_d, fr_a,
               fr_b, fr_c, fr_d, probe, omegas, offsets, y0, lay, p, i_mode, m_ab, m_t, m_rows,
               m_n, th_seg, th_t, th_f, th_n, aero, wind, fp, tt, modes, pend):
    # pragma: no cover - compiled
    """The sample loop of the flexible stage 1, compiled: at each sample time ``ts[k]`` [s]
    the computer reads the sensors (plus ``offsets[k]``, the sensor errors), filters them
    (the discrete filters (A, B, C, D) of attitude ``fa_*`` and rate ``fr_*``), computes
    ``u = -(K_a y_att + K_r y_rate + K_i x_int)`` (``gains[k]``), the probes act on the
    pitch command (``probe``: :data:`N_PROBE` values, ``omegas`` [rad/s]), and the vehicle
    is integrated to the next sample by RK4, the command reaching the actuator ``nd``
    samples and ``frac`` [s] later (:func:`advance`, :func:`advance_split`).  The roll jets'
    moment command (:func:`_roll_command`) reaches their valve ``nd_j`` samples and
    ``frac_j`` [s] later (the computation delay and the valve's own).

    Returns (states (n, size), commands (n, 2), computer outputs (n, 2), sensed (n, 4),
    applied (n, 2), roll jet commands (n,) [N m], the first sample whose state is not finite
    or -1)."""
    n = ts.shape[0]
    size = y0.shape[0]
    ys = np.empty((n, size))
    cmds = np.zeros((n, 2))
    ctrl = np.zeros((n, 2))
    sensed = np.zeros((n, 4))
    applied = np.zeros((n, 2))
    jets = np.zeros(n)
    xa = np.zeros((2, fa_a.shape[0]))
    xr = np.zeros((2, fr_a.shape[0]))
    xi = np.zeros(2)
    ws = np.empty((5, size))
    md = np.empty((modes.shape[1], modes.shape[2]))
    pd = np.empty((pend.shape[1], pend.shape[2]))
    y = y0.copy()
    u_old = np.zeros(3)
    u_new = np.zeros(3)
    u = np.zeros(3)
    u_a = np.zeros(3)
    meas = np.empty(4)
    gain_scale, extra = probe[PR_GAIN_SCALE], probe[PR_EXTRA_DELAY]
    # the pitch command's delay while the margin probe's extra delay acts
    nd_p = int(math.floor((nd * dt + frac + extra) / dt + 1e-12))
    frac_p = nd * dt + frac + extra - nd_p * dt
    cuts = np.empty(5)
    for k in range(n):
        t = ts[k]
        ys[k] = y
        jets[k] = _roll_command(t, y, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f,
                                th_n, wind)
        _measure_into(meas, t, y, lay, p, i_mode, fp, tt, modes, md)
        for i in range(4):
            sensed[k, i] = meas[i] + offsets[k, i]
        ka, kr, ki = gains[k, 0], gains[k, 1], gains[k, 2]
        for pl in range(2):
            ya = _filter_step(xa[pl], fa_a, fa_b, fa_c, fa_d, sensed[k, 2 * pl])
            yr = _filter_step(xr[pl], fr_a, fr_b, fr_c, fr_d, sensed[k, 2 * pl + 1])
            ctrl[k, pl] = -(ka * ya + kr * yr + ki * xi[pl])
            xi[pl] += dt * ya
            cmds[k, pl] = ctrl[k, pl]
        pert = probe[PR_PERT_START] - 1e-9 <= t < probe[PR_PERT_END] - 1e-9
        if pert:
            cmds[k, 0] *= gain_scale
        if (omegas.shape[0] > 0 and probe[PR_EXC_START] - 1e-9 <= t
                < probe[PR_EXC_END] - 1e-9):
            cmds[k, 0] += _multisine_at(t, omegas, probe[PR_AMPLITUDE])
        if k == n - 1:
            break
        h = ts[k + 1] - t
        m_sub = n_sub if abs(h - dt) < 1e-12 else max(1, int(math.ceil(n_sub * h / dt)))
        u_new[2] = jets[k - nd_j] if k - nd_j >= 0 else 0.0
        u_old[2] = jets[k - nd_j - 1] if k - nd_j - 1 >= 0 else 0.0
        fr, fj = min(frac, h), min(frac_j, h)
        if (pert and extra > 0) or (1e-12 < fj < h - 1e-12 and abs(fj - fr) > 1e-12):
            # advance_split: plane 0 delayed by nd_p samples and frac_p (nd and frac without
            # the probe), plane 1 as usual, the jets by their own delay
            for pl in range(2):
                ndq = nd_p if pl == 0 and pert and extra > 0 else nd
                u_new[pl] = cmds[k - ndq, pl] if k - ndq >= 0 else 0.0
                u_old[pl] = cmds[k - ndq - 1, pl] if k - ndq - 1 >= 0 else 0.0
            f0 = min(frac_p, h) if pert and extra > 0 else fr
            f1 = fr
            nc = 0
            for x in (0.0, h, f0, f1, fj):
                if x == 0.0 or x == h or 1e-12 < x < h - 1e-12:
                    new = True
                    for i in range(nc):
                        if cuts[i] == x:
                            new = False
                    if new:
                        cuts[nc] = x
                        nc += 1
            cs = np.sort(cuts[:nc])
            for i in range(nc - 1):
                a, b = cs[i], cs[i + 1]
                u[0] = u_old[0] if a < f0 - 1e-12 else u_new[0]
                u[1] = u_old[1] if a < f1 - 1e-12 else u_new[1]
                u[2] = u_old[2] if a < fj - 1e-12 else u_new[2]
                _rk4_into(t + a, t + b, max(1, int(np.rint(m_sub * (b - a) / h))), y, u,
                          lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n,
                          aero, wind, fp, tt, modes, pend, ws, md, pd)
        else:
            for pl in range(2):
                u_new[pl] = cmds[k - nd, pl] if k - nd >= 0 else 0.0
                u_old[pl] = cmds[k - nd - 1, pl] if k - nd - 1 >= 0 else 0.0
            # advance: u_old over [t, t + fr), u_new over [t + fr, t + h); the jets' cut is
            # at 0, at fr or beyond h (jet_hold)
            u_a[0], u_a[1] = u_old[0], u_old[1]
            u_a[2] = u_old[2] if fj > 1e-12 else u_new[2]
            if fj > fr + 1e-12:
                u_new[2] = u_old[2]
            if fr <= 1e-12:
                _rk4_into(t, t + h, m_sub, y, u_new, lay, p, i_mode, m_ab, m_t, m_rows,
                          m_n, th_seg, th_t, th_f, th_n, aero, wind, fp, tt, modes, pend,
                          ws, md, pd)
            else:
                n1 = max(1, int(np.rint(m_sub * fr / h)))
                n2 = max(1, m_sub - n1)
                _rk4_into(t, t + fr, n1, y, u_a, lay, p, i_mode, m_ab, m_t, m_rows, m_n,
                          th_seg, th_t, th_f, th_n, aero, wind, fp, tt, modes, pend, ws, md,
                          pd)
                _rk4_into(t + fr, t + h, n2, y, u_new, lay, p, i_mode, m_ab, m_t, m_rows,
                          m_n, th_seg, th_t, th_f, th_n, aero, wind, fp, tt, modes, pend,
                          ws, md, pd)
        applied[k, 0], applied[k, 1] = u_new[0], u_new[1]
        for i in range(size):
            if not math.isfinite(y[i]):
                return ys, cmds, ctrl, sensed, applied, jets, k + 1
    return ys, cmds, ctrl, sensed, applied, jets, -1


def _u3(u: F) -> F:
    """The kernels' command vector (pitch fin, yaw fin [rad], roll jets [N m]) from ``u``
    (2 or 3 entries; a missing roll command is 0)."""
    out = np.zeros(3)
    uu = np.asarray(u, float).ravel()
    out[:len(uu)] = uu
    return out


def _lay_vec(lay: Layout) -> NDArray[np.int64]:
    return np.array([lay.n_modes, lay.n_pend, lay.eta, lay.eta_rate, lay.phi, lay.sensors,
                     lay.phi_rate, lay.valve], dtype=np.int64)


@dataclass(frozen=True)
class FlexModel:
    """The compiled rigid flight and the flexible data, ready for the kernels."""

    rigid: CompiledFlight
    tables: FlexTables
    params: FlexParams

    @property
    def layout(self) -> Layout:
        return layout(self.tables.n_modes, self.tables.n_pendulums)

    @cached_property
    def kernel_args(self) -> tuple:
        """The kernels' arguments after (t, y, u), built once: (layout vector, rigid
        parameters, guidance mode, the rigid tables, the flexible parameters, the flight
        times and the mode and pendulum tables)."""
        r = self.rigid
        return (_lay_vec(self.layout), r.params, int(r.params[I_MODE]), r.mass_ab,
                r.mass_t, r.mass_rows, r.mass_n, r.thrust_seg, r.thrust_t, r.thrust_f,
                r.thrust_n, r.aero, r.wind, self.params.vector, self.tables.times,
                np.ascontiguousarray(self.tables.modes),
                np.ascontiguousarray(self.tables.pendulums))

    def rhs(self, t: float, y: F, u: F) -> F:
        """dy/dt at (t, y) with the delayed fin commands ``u`` [rad] (pitch, yaw) and the
        roll jets' moment command [N m] (third, 0 if absent)."""
        return flex_rhs_kernel(t, np.asarray(y, float), _u3(u), *self.kernel_args)

    def roll_command(self, t: float, y: F) -> float:
        """The roll jets' moment command [N m] the computer sends at sample time t."""
        return float(roll_kernel(t, np.asarray(y, float), np.zeros(3), *self.kernel_args))

    def measure(self, t: float, y: F) -> F:
        """The sensed (theta_pitch, q_pitch, theta_yaw, q_yaw) [rad, rad/s]."""
        return measure_kernel(t, np.asarray(y, float), np.zeros(2), *self.kernel_args)

    def air(self, ts: F, ys: F) -> F:
        """(qbar [Pa], total angle of attack, alpha, beta [rad]) per sample (rows of
        ``ys``), the gust included."""
        r = self.rigid
        return air_kernel(np.ascontiguousarray(ts, dtype=float),
                          np.ascontiguousarray(ys, dtype=float), r.params, r.mass_ab, r.mass_t,
                          r.mass_rows, r.mass_n, r.thrust_seg, r.thrust_t, r.thrust_f,
                          r.thrust_n, r.wind, self.params.vector)

    def step(self, t0: float, t1: float, n: int, y: F, u: F) -> F:
        """``n`` RK4 steps from t0 to t1 [s] with ``u`` held."""
        return _rk4(t0, t1, n, np.asarray(y, float), _u3(u), *self.kernel_args)


def advance(model: FlexModel, t: float, y: F, dt: float, frac: float, u_old: F, u_new: F,
            n_sub: int) -> F:
    """One sample period [t, t + dt) [s]: the command ``u_old`` (the one before) acts over
    [t, t + frac), ``u_new`` over [t + frac, t + dt) (the zero-order hold with the loop's
    delay, as ``discrete_loop``), ``n_sub`` RK4 steps per period in all."""
    if frac <= 1e-12:
        return model.step(t, t + dt, n_sub, y, u_new)
    n1 = max(1, int(round(n_sub * frac / dt)))
    n2 = max(1, n_sub - n1)
    y1 = model.step(t, t + frac, n1, y, u_old)
    return model.step(t + frac, t + dt, n2, y1, u_new)


def jet_hold(fr: float, fj: float, h: float, u_old: F, u_new: F) -> tuple[F, F] | None:
    """The commands of :func:`advance`'s two pieces [t, t + fr) and [t + fr, t + h) with the
    roll jets' command (entry 2) switching at ``fj`` [s] instead of ``fr`` (both already
    clipped to h): ``fj`` at 0, at ``fr`` or at h or beyond; None when ``fj`` falls inside a
    piece (the period must be cut there: :func:`advance_split`).  As :func:`fly_kernel`."""
    if 1e-12 < fj < h - 1e-12 and abs(fj - fr) > 1e-12:
        return None
    ua, ub = np.array(u_old, float), np.array(u_new, float)
    ua[2] = u_old[2] if fj > 1e-12 else u_new[2]
    if fj > fr + 1e-12:
        ub[2] = u_old[2]
    return ua, ub


def advance_split(model: FlexModel, t: float, y: F, dt: float, fracs: F, u_old: F, u_new: F,
                  n_sub: int) -> F:
    """:func:`advance` with a delay fraction per command: command p (pitch, yaw fin, roll
    jets) is ``u_old[p]`` over [t, t + fracs[p]) and ``u_new[p]`` over [t + fracs[p], t +
    dt) [s] (the margin probe's extra pitch delay, the jets' own delay); the period is cut
    at each fraction, ``n_sub`` RK4 steps in all shared by length (at least one a piece)."""
    cuts = sorted({0.0, dt, *(float(f) for f in fracs if 1e-12 < f < dt - 1e-12)})
    yy = y
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        u = np.array([u_old[p] if a < fracs[p] - 1e-12 else u_new[p]
                      for p in range(len(fracs))])
        yy = model.step(t + a, t + b, max(1, int(round(n_sub * (b - a) / dt))), yy, u)
    return yy


def multisine(t: F, omegas: F, amplitude: float) -> F:
    """The probe's multi-sine ``a sum_j sin(w_j t + p_j)`` at times t [s] (amplitude a
    [rad] each, w_j [rad/s]), Schroeder's phases ``p_j = -pi j (j - 1) / n`` (a low crest
    factor; Schroeder, IEEE Trans. Inf. Theory 16, 1970)."""
    n = len(omegas)
    ph = -np.pi * np.arange(n) * (np.arange(n) - 1) / n
    return amplitude * np.sin(np.outer(np.asarray(t, float), omegas) + ph).sum(axis=1)


def identify_response(t: F, u: F, c: F, omegas: F, t0: float, t1: float
                      ) -> NDArray[np.complex128]:
    """The broken-loop response ``L(j w) = -C(j w) / U(j w)`` at each probe frequency from
    sampled signals: u the actuator command, c the computer's output [rad], times t [s].

    For each w_j, the samples of the last whole number of its periods ending at t1 and
    starting no earlier than t0 are fitted by least squares with the cosine and sine of
    every probe frequency plus a quadratic trend (the ascent's own slow command): the
    correlation with each sinusoid over whole periods, the other sinusoids and the trend
    removed from it.  Raises ValueError if a frequency has no whole period in [t0, t1]."""
    out = np.empty(len(omegas), dtype=complex)
    t = np.asarray(t, float)
    for j, w in enumerate(omegas):
        per = 2 * np.pi / w
        n_per = int(np.floor((t1 - t0) / per + 1e-9))
        if n_per < 1:
            raise ValueError(f"no whole period of {w:g} rad/s in [{t0:g}, {t1:g}] s")
        sel = (t >= t1 - n_per * per - 1e-9) & (t < t1 - 1e-9)
        ts = t[sel]
        tm = 0.5 * (ts[0] + ts[-1])
        cols = [np.ones_like(ts), ts - tm, (ts - tm) ** 2]
        for ww in omegas:
            cols += [np.cos(ww * ts), np.sin(ww * ts)]
        a = np.column_stack(cols)
        i = 3 + 2 * j
        cu = np.linalg.lstsq(a, u[sel], rcond=None)[0]
        cc = np.linalg.lstsq(a, c[sel], rcond=None)[0]
        out[j] = -(cc[i] - 1j * cc[i + 1]) / (cu[i] - 1j * cu[i + 1])
    return out


# ----------------------------------------------------------------------------- computer

def tustin(a: F, b: F, c: F, d: F, dt: float, prewarp: float) -> tuple[F, F, F, F]:
    """Bilinear transform ``s = k (z - 1)/(z + 1)``, ``k = w / tan(w dt / 2)`` (prewarped at
    ``w`` [rad/s]) or ``2 / dt`` (w = 0), the generalised-bilinear formulas with the
    effective step ``2 / k``: the same formulas as the pitch loop's sampled realisation (a
    public copy of its private helper)."""
    n = a.shape[0]
    if n == 0:
        return a, b, c, d
    k = (prewarp / np.tan(prewarp * dt / 2)) if 0 < prewarp * dt < np.pi else 2.0 / dt
    h = 2.0 / k
    ima = np.eye(n) - 0.5 * h * a
    ad = np.asarray(np.linalg.solve(ima, np.eye(n) + 0.5 * h * a), dtype=float)
    bd = np.asarray(np.linalg.solve(ima, h * b), dtype=float)
    cd = np.asarray(np.linalg.solve(ima.T, c.T).T, dtype=float)
    dd = np.asarray(d + 0.5 * c @ bd, dtype=float)
    return ad, bd, cd, dd


def discrete_filter(sections: tuple[Section, ...], dt: float, prewarp: bool = True
                    ) -> tuple[F, F, F, F]:
    """(A, B, C, D) of a filter as flight code runs it: each Eq. 20 section (the pitch
    loop's :func:`~launcher_cli.physics.pitch_loop.filter_system`) by its own bilinear
    transform prewarped at its numerator frequency, the sections in series."""
    out = None
    for sec in sections:
        one = filter_system((sec,), "f", "x")
        ad, bd, cd, dd = tustin(one.A, one.B, one.C, one.D, dt, sec.wn if prewarp else 0.0)
        one.A, one.B, one.C, one.D = ad, bd, cd, dd
        out = one if out is None else series(out, one)
    if out is None:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    return out.A, out.B, out.C, out.D


class Computer:
    """The sampled flight computer of both planes: ``u_k = -(K_a y_att + K_r y_rate + K_i
    x_int)``, ``y`` the discrete filters' outputs of the sensed attitude and rate, ``x_int``
    the forward-Euler sum ``x_int += dt y_att`` (as ``pitch_loop._combine``)."""

    def __init__(self, attitude: tuple[Section, ...], rate: tuple[Section, ...], dt: float,
                 prewarp: bool = True) -> None:
        self.fa = discrete_filter(attitude, dt, prewarp)
        self.fr = discrete_filter(rate, dt, prewarp)
        self.dt = dt
        self.xa = np.zeros((2, self.fa[0].shape[0]))
        self.xr = np.zeros((2, self.fr[0].shape[0]))
        self.xi = np.zeros(2)

    def filtered(self, k: int, theta: float, q: float) -> tuple[float, float]:
        """The filter outputs of plane k at this sample, the states advanced."""
        a, b, c, d = self.fa
        ya = float(c[0] @ self.xa[k] + d[0, 0] * theta)
        self.xa[k] = a @ self.xa[k] + b[:, 0] * theta
        a, b, c, d = self.fr
        yr = float(c[0] @ self.xr[k] + d[0, 0] * q)
        self.xr[k] = a @ self.xr[k] + b[:, 0] * q
        return ya, yr

    def command(self, sensed: F, ka: float, kr: float, ki: float = 0.0) -> F:
        """The commands (pitch, yaw) [rad] from the sensed (theta_0, q_0, theta_1, q_1)."""
        u = np.empty(2)
        for k in range(2):
            ya, yr = self.filtered(k, float(sensed[2 * k]), float(sensed[2 * k + 1]))
            u[k] = -(ka * ya + kr * yr + ki * self.xi[k])
            self.xi[k] += self.dt * ya
        return u
