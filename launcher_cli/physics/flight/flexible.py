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
angles phi_ki of each tank i and their rates; the sensor filters.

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

import numpy as np
from numba import njit
from numpy.typing import NDArray

from launcher_cli.physics.earth import J2, OMEGA_E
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
)
from launcher_cli.physics.flight.gravity import gravity_j2
from launcher_cli.physics.flight.guidance import N_GUIDANCE_PARAMS, command_kernel
from launcher_cli.physics.flight.interpolation import interp_at, locate
from launcher_cli.physics.flight.quaternion import quat_rate
from launcher_cli.physics.flight.vector import clip
from launcher_cli.physics.pitch_loop import Section, filter_system, series

__all__ = ["MODE_COLS", "PEND_COLS", "FlexTables", "FlexParams", "Layout", "layout",
           "flex_rhs_kernel", "measure_kernel", "air_kernel", "advance", "discrete_filter",
           "tustin",
           "Computer", "N_RIGID", "P_ACT_WN", "P_ACT_ZETA", "P_FIN_MAX", "P_FIN_RATE",
           "P_IMU_BW", "P_GYRO_BW", "P_IMU_AA", "P_GYRO_AA", "P_NOZZLE", "P_FOLLOWER",
           "P_BEND_AERO", "P_GUST_T0", "P_GUST_LEN", "P_GUST_E", "P_GUST_N",
           "P_SHEAR", "P_SHEAR_ALT", "advance_split", "multisine", "identify_response",
           "N_FLEX_PARAMS", "M_OMEGA", "M_ZETA", "M_MASS", "M_Z_FIN",
           "M_S_FIN", "M_Z_CP", "M_S_CP", "M_Z_NOZ", "M_S_NOZ", "M_S_IMU", "M_S_GYRO",
           "Q_MASS", "Q_LENGTH", "Q_HINGE", "Q_ZETA", "FlexModel"]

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
N_FLEX_PARAMS = 17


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
    size: int = 0                              # gyro aa (2): 12 in all
    names: list[str] = field(default_factory=list)


def layout(n_modes: int, n_pend: int) -> Layout:
    """The state layout for ``n_modes`` modes and ``n_pend`` pendulums per plane."""
    eta = N_RIGID + 2
    eta_rate = eta + 2 * n_modes
    phi = eta_rate + 2 * n_modes
    phi_rate = phi + 2 * n_pend
    sensors = phi_rate + 2 * n_pend
    size = sensors + 12
    return Layout(n_modes, n_pend, N_RIGID, eta, eta_rate, phi, phi_rate, sensors, size)


# ----------------------------------------------------------------------------- kernels

@njit(cache=True)
def _row(tab, t, tt):  # pragma: no cover - compiled
    """Linear interpolation of the rows of ``tab`` (n_t, n, c) at time t (held outside)."""
    n_t = tt.shape[0]
    out = np.empty((tab.shape[1], tab.shape[2]))
    if n_t == 1 or t <= tt[0]:
        out[:, :] = tab[0]
        return out
    if t >= tt[n_t - 1]:
        out[:, :] = tab[n_t - 1]
        return out
    j = locate(t, tt)
    w = (t - tt[j]) / (tt[j + 1] - tt[j])
    for a in range(tab.shape[1]):
        for b in range(tab.shape[2]):
            out[a, b] = tab[j, a, b] + w * (tab[j + 1, a, b] - tab[j, a, b])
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
    """(phi_y, phi_z): the small rotation from the body to the commanded frame."""
    cc = command_kernel(t, y[0:3], y[3:6], i_mode, g)
    e12 = c[0, 1] * cc[0, 2] + c[1, 1] * cc[1, 2] + c[2, 1] * cc[2, 2]
    e21 = c[0, 2] * cc[0, 1] + c[1, 2] * cc[1, 1] + c[2, 2] * cc[2, 1]
    e02 = c[0, 0] * cc[0, 2] + c[1, 0] * cc[1, 2] + c[2, 0] * cc[2, 2]
    e20 = c[0, 2] * cc[0, 0] + c[1, 2] * cc[1, 0] + c[2, 2] * cc[2, 0]
    e10 = c[0, 1] * cc[0, 0] + c[1, 1] * cc[1, 0] + c[2, 1] * cc[2, 0]
    e01 = c[0, 0] * cc[0, 1] + c[1, 0] * cc[1, 1] + c[2, 0] * cc[2, 1]
    return 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)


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
def measure_kernel(t, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t,
                   th_f, th_n, aero, wind, fp, tt, modes, pend):  # pragma: no cover
    """The sensed (theta_0, q_0, theta_1, q_1): the last filter state of each channel, or
    the raw reading where a channel has no filter."""
    out = np.empty(4)
    c = derive_kernel(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind)[0]
    raw = _raw_sensors(t, y, c, lay, p, i_mode, _row(modes, t, tt))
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
                out[2 * k + ch] = raw[2 * k + ch]
    return out


@njit(cache=True)
def _raw_sensors(t, y, c, lay, p, i_mode, md):  # pragma: no cover - compiled
    """The unfiltered (theta_0, q_0, theta_1, q_1) of the blended units at (t, y)."""
    nm = lay[0]
    _phx, phy, phz = _attitude_error(t, y, c, i_mode, p[I_GUIDANCE:I_GUIDANCE
                                                          + N_GUIDANCE_PARAMS])
    w = y[10:13]
    raw = np.empty(4)
    raw[0], raw[1], raw[2], raw[3] = -phy, w[1], phz, -w[2]
    e0, er0 = lay[2], lay[3]
    for k in range(2):
        for j in range(nm):
            raw[2 * k] += md[j, M_S_IMU] * y[e0 + k * nm + j]
            raw[2 * k + 1] += md[j, M_S_GYRO] * y[er0 + k * nm + j]
    return raw


@njit(cache=True)
def flex_rhs_kernel(t, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t,
                    th_f, th_n, aero, wind, fp, tt, modes, pend):  # pragma: no cover
    """dy/dt of the flexible vehicle (module docstring) with the fin commands ``u`` (2,)
    [rad] (after their delay) held.  ``lay``: (n_modes, n_pend, eta, eta_rate, phi,
    sensors, phi_rate) offsets; ``p``: the rigid parameter vector; ``i_mode``:
    the guidance law's mode."""
    nm, npd = lay[0], lay[1]
    e0, er0, ph0, s0, pr0 = lay[2], lay[3], lay[4], lay[5], lay[6]
    (c, q, m, xcg, ix, it, lat, lon, alt, rho, mach, qbar, speed, vb, thrust,
     v_rel) = _air(t, y, p, m_ab, m_t, m_rows, m_n, th_seg, th_t, th_f, th_n, wind, fp)
    md = _row(modes, t, tt)
    pd = _row(pend, t, tt)
    s_ref = p[I_S_REF]
    fb0, fb1, fb2 = thrust, 0.0, 0.0
    # plane loads: lateral force and moment about the frozen CG, (pitch, yaw)
    flat = np.zeros(2)
    mom = np.zeros(2)
    n_alpha = 0.0
    xcp = xcg
    if p[I_HAS_AERO] != 0.0 and qbar > 0:
        j = locate(mach, aero[0])
        c_a = interp_at(mach, aero[0], aero[1], j)
        c_na = interp_at(mach, aero[0], aero[2], j)
        xcp = interp_at(mach, aero[0], aero[3], j)
        n_alpha = qbar * s_ref * c_na
        cross = math.hypot(vb[1], vb[2])
        at = math.atan2(cross, vb[0])
        fb0 += -qbar * s_ref * c_a
        if cross > 1e-9:
            cn = qbar * s_ref * c_na * math.sin(at)
            flat[0] += -cn * vb[2] / cross
            flat[1] += -cn * vb[1] / cross
    f_cp = flat.copy()                     # the body's normal force at the cp, per plane
    fins_active = p[I_FINS_ACTIVE] != 0.0
    n_fin = qbar * p[I_FIN_K] if fins_active else 0.0
    x_fin = p[I_FIN_STATION]
    x_noz = fp[P_NOZZLE]
    f_fin = np.zeros(2)
    f_noz = np.zeros(2)
    dfl = (y[13], y[14])
    vel = max(speed, 1.0)
    for k in range(2):
        f_fin[k] = n_fin * dfl[k]
        for j in range(nm):
            eta = y[e0 + k * nm + j]
            etad = y[er0 + k * nm + j]
            if fp[P_BEND_AERO] != 0.0:
                f_cp[k] -= n_alpha * (md[j, M_S_CP] * eta + md[j, M_Z_CP] * etad / vel)
                f_fin[k] -= n_fin * (md[j, M_S_FIN] * eta + md[j, M_Z_FIN] * etad / vel)
            if fp[P_FOLLOWER] != 0.0:
                f_noz[k] -= thrust * md[j, M_S_NOZ] * eta
        flat[k] = f_cp[k] + f_fin[k] + f_noz[k]
        mom[k] = (xcp - xcg) * f_cp[k] + (x_fin - xcg) * f_fin[k] + (x_noz - xcg) * f_noz[k]
    fb2 += flat[0]
    fb1 += flat[1]
    mb0 = 0.0
    mb1 = mom[0]
    mb2 = -mom[1]
    # roll: the jets' roll law of the rigid model
    w = y[10:13]
    r = y[0:3]
    v = y[3:6]
    if p[I_JET_ROLL] > 0:
        phx, _phy, _phz = _attitude_error(t, y, c, i_mode, p[I_GUIDANCE:I_GUIDANCE
                                                                 + N_GUIDANCE_PARAMS])
        wr, zeta2 = p[I_WN_ROLL], 2 * p[I_ZETA]
        mb0 += clip(ix * (wr * wr * phx - zeta2 * wr * w[0]), -p[I_JET_ROLL], p[I_JET_ROLL])
    out = np.zeros(y.shape[0])
    for i in range(3):
        out[i] = v[i]
        out[3 + i] = (c[i, 0] * fb0 + c[i, 1] * fb1 + c[i, 2] * fb2) / m
    if p[I_GRAVITY] != 0.0:
        gx, gy, gz = gravity_j2(r[0], r[1], r[2], J2 if p[I_J2ON] != 0.0 else 0.0)
        out[3] += gx
        out[4] += gy
        out[5] += gz
    iw0, iw1, iw2 = ix * w[0], it * w[1], it * w[2]
    out[10] = (mb0 - (w[1] * iw2 - w[2] * iw1)) / ix
    a_y = (mb1 - (w[2] * iw0 - w[0] * iw2)) / it
    a_z = (mb2 - (w[0] * iw1 - w[1] * iw0)) / it
    out[6], out[7], out[8], out[9] = quat_rate(q, w)
    # slosh: per plane, the pendulums' coupled accelerations (module docstring)
    alpha0 = (a_y, -a_z)
    fx = fb0 / m
    f_lat = (fb2 / m, fb1 / m)
    th2 = np.empty(2)
    dA = np.zeros(2)
    lat_axis = (2, 1)
    for k in range(2):
        if npd == 0:
            th2[k] = alpha0[k]
            continue
        n = 2 + npd
        mat = np.zeros((n, n))
        rhs = np.zeros(n)
        mat[0, 0] = m
        mat[1, 1] = it
        rhs[1] = it * alpha0[k]
        for i in range(npd):
            mi, li, hi, zi = pd[i, Q_MASS], pd[i, Q_LENGTH], pd[i, Q_HINGE], pd[i, Q_ZETA]
            ph = y[ph0 + k * npd + i]
            phd = y[pr0 + k * npd + i]
            cph, sph = math.cos(ph), math.sin(ph)
            b = xcg - hi
            xb = hi + li * cph
            # centripetal acceleration of the hinge (r_h = b along body x)
            rh = np.array([b, 0.0, 0.0])
            wxr = np.array([w[1] * rh[2] - w[2] * rh[1], w[2] * rh[0] - w[0] * rh[2],
                            w[0] * rh[1] - w[1] * rh[0]])
            cent = np.array([w[1] * wxr[2] - w[2] * wxr[1], w[2] * wxr[0] - w[0] * wxr[2],
                             w[0] * wxr[1] - w[1] * wxr[0]])
            fhx = fx + cent[0]
            fhz = f_lat[k] + cent[lat_axis[k]]
            wi = math.sqrt(fhx / li) if fhx > 0 else 0.0
            mat[0, 2 + i] = mi * li * cph
            rhs[0] += mi * li * sph * phd * phd
            mat[1, 2 + i] = (xb - xcg) * mi * li * cph
            rhs[1] += (xb - xcg) * mi * li * sph * phd * phd - mi * li * sph * fhx
            mat[2 + i, 2 + i] = li
            mat[2 + i, 1] = li - b * cph
            mat[2 + i, 0] = cph
            rhs[2 + i] = -fhx * sph - cph * fhz - 2 * zi * wi * li * phd
        sol = np.linalg.solve(mat, rhs)
        dA[k] = sol[0]
        th2[k] = sol[1]
        for i in range(npd):
            out[ph0 + k * npd + i] = y[pr0 + k * npd + i]
            out[pr0 + k * npd + i] = sol[2 + i]
    for i in range(3):
        out[3 + i] += c[i, 2] * dA[0] + c[i, 1] * dA[1]
    out[11] = th2[0]
    out[12] = -th2[1]
    # bending
    for k in range(2):
        for j in range(nm):
            ie, ir = e0 + k * nm + j, er0 + k * nm + j
            om, ze, gm = md[j, M_OMEGA], md[j, M_ZETA], md[j, M_MASS]
            qj = md[j, M_Z_FIN] * f_fin[k] + md[j, M_Z_CP] * f_cp[k] + md[j, M_Z_NOZ] * f_noz[k]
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
    raw = _raw_sensors(t, y, c, lay, p, i_mode, md)
    for k in range(2):
        for ch in range(2):
            o = s0 + 6 * k + 3 * ch
            bw = fp[P_IMU_BW + ch]
            aa = fp[P_IMU_AA + ch]
            x_in = raw[2 * k + ch]
            if bw > 0:
                out[o] = bw * (x_in - y[o])
                x_in = y[o]
            if aa > 0:
                out[o + 1] = y[o + 2]
                out[o + 2] = aa * aa * (x_in - y[o + 1]) - math.sqrt(2.0) * aa * y[o + 2]
    return out


@njit(cache=True)
def _rk4(t0, t1, n, y, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n, th_seg, th_t,
         th_f, th_n, aero, wind, fp, tt, modes, pend):  # pragma: no cover - compiled
    h = (t1 - t0) / n
    yy = y.copy()
    for s in range(n):
        t = t0 + s * h
        k1 = flex_rhs_kernel(t, yy, u, lay, p, i_mode, m_ab, m_t, m_rows, m_n,
                             th_seg, th_t, th_f, th_n, aero, wind, fp, tt, modes, pend)
        k2 = flex_rhs_kernel(t + h / 2, yy + h / 2 * k1, u, lay, p, i_mode, m_ab, m_t,
                             m_rows, m_n, th_seg, th_t, th_f, th_n, aero, wind, fp, tt, modes,
                             pend)
        k3 = flex_rhs_kernel(t + h / 2, yy + h / 2 * k2, u, lay, p, i_mode, m_ab, m_t,
                             m_rows, m_n, th_seg, th_t, th_f, th_n, aero, wind, fp, tt, modes,
                             pend)
        k4 = flex_rhs_kernel(t + h, yy + h * k3, u, lay, p, i_mode, m_ab, m_t,
                             m_rows, m_n, th_seg, th_t, th_f, th_n, aero, wind, fp, tt, modes,
                             pend)
        yy = yy + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        # the hard stops: a step that crossed a limit ends on it
        fmax, rmax = fp[P_FIN_MAX], fp[P_FIN_RATE]
        for k in range(2):
            yy[13 + k] = clip(yy[13 + k], -fmax, fmax)
            yy[N_RIGID + k] = clip(yy[N_RIGID + k], -rmax, rmax)
        nq = math.sqrt(yy[6] ** 2 + yy[7] ** 2 + yy[8] ** 2 + yy[9] ** 2)
        for i in range(6, 10):
            yy[i] /= nq
    return yy


def _lay_vec(lay: Layout) -> NDArray[np.int64]:
    return np.array([lay.n_modes, lay.n_pend, lay.eta, lay.eta_rate, lay.phi, lay.sensors,
                     lay.phi_rate], dtype=np.int64)


@dataclass(frozen=True)
class FlexModel:
    """The compiled rigid flight and the flexible data, ready for the kernels."""

    rigid: CompiledFlight
    tables: FlexTables
    params: FlexParams

    @property
    def layout(self) -> Layout:
        return layout(self.tables.n_modes, self.tables.n_pendulums)

    def _args(self) -> tuple:
        r = self.rigid
        return (_lay_vec(self.layout), r.params, int(r.params[I_MODE]), r.mass_ab,
                r.mass_t, r.mass_rows, r.mass_n, r.thrust_seg, r.thrust_t, r.thrust_f,
                r.thrust_n, r.aero, r.wind, self.params.vector, self.tables.times,
                np.ascontiguousarray(self.tables.modes),
                np.ascontiguousarray(self.tables.pendulums))

    def rhs(self, t: float, y: F, u: F) -> F:
        """dy/dt at (t, y) with the delayed fin commands ``u`` (2,) [rad]."""
        return flex_rhs_kernel(t, np.asarray(y, float), np.asarray(u, float), *self._args())

    def measure(self, t: float, y: F) -> F:
        """The sensed (theta_pitch, q_pitch, theta_yaw, q_yaw) [rad, rad/s]."""
        return measure_kernel(t, np.asarray(y, float), np.zeros(2), *self._args())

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
        return _rk4(t0, t1, n, np.asarray(y, float), np.asarray(u, float), *self._args())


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


def advance_split(model: FlexModel, t: float, y: F, dt: float, fracs: F, u_old: F, u_new: F,
                  n_sub: int) -> F:
    """:func:`advance` with a delay fraction per plane: plane p's command is ``u_old[p]``
    over [t, t + fracs[p]) and ``u_new[p]`` over [t + fracs[p], t + dt) [s] (the margin
    probe's extra pitch delay); the period is cut at each fraction, ``n_sub`` RK4 steps in
    all shared by length (at least one a piece)."""
    cuts = sorted({0.0, dt, *(float(f) for f in fracs if 1e-12 < f < dt - 1e-12)})
    yy = y
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        u = np.array([u_old[p] if a < fracs[p] - 1e-12 else u_new[p] for p in range(2)])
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
