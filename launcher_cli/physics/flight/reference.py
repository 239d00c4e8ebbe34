"""6-DOF rigid launcher: translation in ECI, attitude quaternion, Euler's equations.

State ``y = (r_I [m] (3), v_I [m/s] (3), q (4, scalar first, body to ECI), omega_b [rad/s]
(3), delta_pitch, delta_yaw [rad], M_jet [N m] (3: roll, pitch, yaw))``, 18 numbers; the
last three are the moments the jets' valve delivers.  Translation ``m dv_I/dt = F_I`` in
the inertial frame (REFERENCES.md, C-RIGID: the inertial form of Eq. 1), gravity with J2;
rotation
``I domega/dt + omega x (I omega) = L`` with the inertia of the current mass state (the
jet-damping and dI/dt terms are neglected); ``dq/dt = q (x) (0, omega)/2``, renormalised on
output.  Body axes: x forward along the vehicle axis, z "down" in the pitch plane; stations
are measured aft from the nose, so a point at station s sits at ``(x_cg - s) e_x``.

Forces: thrust ``(T_vac - p_a A_e) e_x``; aerodynamics on the air-relative velocity (Earth
rotation and wind removed), axial ``-qbar S C_A`` and normal ``-qbar S C_Na sin(alpha_t)`` along
the cross-flow (Eq. 2's drag, lift and side force resolved in body axes for an axisymmetric
body); grid-fin forces ``qbar k_fin delta``; the lateral jets give moments only (the paper's
choice for translation).  Moments: aerodynamic at the centre of pressure, fins at their
station, jets up to ``T_jet k l`` in pitch and yaw and ``2 T_jet l_roll k`` in roll (Eq. 8).
Attitude control: the commanded moment ``I (w_n^2 phi - 2 zeta w_n omega)`` with ``phi`` the
small rotation from the body to the commanded frame, allocated to the fins first (position
and rate limited, first-order actuator) and the jets for the rest.  The jets' moment
commands reach the vehicle through their valve, one first-order lag
``dM/dt = (M_c - M) / tau_j`` per axis with ``tau_j`` the valve's time constant plus its
pure delay (``lateral_jets``: ``time_constant_s + delay_s``, the one first-order reduction
of :mod:`launcher_cli.physics.effectors`; ``tau_j = 0``: the command itself, the states
unused).  With a fin gain schedule
(``fin_gains``: the margins analysis's ``vehicle.autopilot.gains``) the fins fly the fin
loop of :mod:`launcher_cli.physics.pitch_loop` instead, ``delta_c = -(K_a theta + K_r q)``
with the gains interpolated at t (``np.interp``, bit for bit) and the pitch-loop signs (positive
deflection: force along +z, :mod:`launcher_cli.physics.effectors`): in pitch the attitude
error is ``theta = -phi_y``, so ``delta_p = K_a phi_y - K_r omega_y``; in yaw the same law
mirrored (``delta_y = -(K_a phi_z - K_r omega_z)``, a +y force aft gives a negative yaw
moment); the jets then carry roll only while the fins are active (the fin loop margins
analyses has no jets).  The schedule's filters, sample rate and computation delay are not
flown (unit DC gain; the rigid 6-DOF has no bending to filter).

This module is the readable reference; :mod:`launcher_cli.physics.flight.compiled` is the
same right-hand side compiled (numba) on pre-sampled tables, which ``lvdyn trajectory``
flies.  Both call the same kernels for the Earth, the air and the attitude algebra
(:func:`~launcher_cli.physics.flight.geodetic.geodetic`,
:func:`~launcher_cli.physics.flight.atmosphere.us76`,
:func:`~launcher_cli.physics.flight.gravity.gravity_j2`,
:mod:`~launcher_cli.physics.flight.quaternion`,
:func:`~launcher_cli.physics.flight.interpolation.interp`), each tested on its own against
an independent implementation; what this module adds in readable numpy is how they are put
together: the forces, the moments and the control law.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from launcher_cli.physics.earth import J2, OMEGA_E, enu_basis
from launcher_cli.physics.flight.atmosphere import TOP, us76
from launcher_cli.physics.flight.geodetic import geodetic
from launcher_cli.physics.flight.gravity import gravity_j2
from launcher_cli.physics.flight.interpolation import interp
from launcher_cli.physics.flight.quaternion import quat_rate, quat_to_dcm, unit_quat

__all__ = ["FlightModel", "rhs", "fin_command", "derived"]

F = NDArray[np.float64]


@dataclass(frozen=True)
class FlightModel:
    """Everything the right-hand side needs, as SI numbers and callables of time."""

    mass_props: Callable[[float], tuple[float, float, float, float]]  # m, x_cg, I_x, I_t
    thrust: Callable[[float], tuple[float, float]]                    # T_vac [N], A_exit
    aero: Callable[[float], tuple[float, float, float]] | None        # Mach -> C_A, C_Na, x_cp
    s_ref: float
    command: Callable[[float, F, F], F]                               # t, r, v -> C_ci
    wn: float = 3.0
    zeta: float = 0.8
    wn_roll: float = 2.0
    fin_k: float = 0.0               # k per axis [m^2]: force = qbar k delta
    fin_station: float = 0.0
    fin_max: float = 0.35
    fin_rate: float = 1.0
    fin_tau: float = 0.02
    jet_force: float = 0.0           # T_jet k per axis [N]
    jet_station: float = 0.0
    jet_roll_moment: float = 0.0     # 2 T_jet l_roll k [N m]
    jet_tau: float = 0.0             # the jets' valve: first-order lag tau + delay [s]; 0: none
    wind: Callable[[float], tuple[float, float]] | None = None   # altitude -> (east, north)
    gravity: bool = True
    atmosphere: bool = True
    j2: bool = True
    fins_active: bool = True         # off: fins stay where they are (out of the atmosphere)
    # fin gain schedule (time [s], attitude gain [rad/rad], rate gain [s]); None: the
    # commanded-moment law above for the fins too
    fin_gains: tuple[F, F, F] | None = None


def fin_command(t: float, phi: F, w: F, gains: tuple[F, F, F], fin_max: float
                ) -> tuple[float, float]:
    """(pitch, yaw) fin deflection command [rad] of the fin loop (module docstring), held
    at +-fin_max."""
    ts, ka_s, kr_s = gains
    ka, kr = float(interp(t, ts, ka_s)), float(interp(t, ts, kr_s))
    dp = float(np.clip(ka * phi[1] - kr * w[1], -fin_max, fin_max))
    dy = float(np.clip(-(ka * phi[2] - kr * w[2]), -fin_max, fin_max))
    return dp, dy


def derived(t: float, y: F, fm: FlightModel) -> dict[str, float | F]:
    """Everything rhs computes on the way: for the outputs and the flight conditions."""
    r, v, q, w = y[0:3], y[3:6], y[6:10], y[10:13]
    q = unit_quat(q)
    c_bi = quat_to_dcm(q)
    m, xcg, ix, it = fm.mass_props(t)
    ang = OMEGA_E * t
    ca, sa = np.cos(ang), np.sin(ang)
    r_ecef = np.array([ca * r[0] + sa * r[1], -sa * r[0] + ca * r[1], r[2]])
    lat, lon, alt = geodetic(r_ecef[0], r_ecef[1], r_ecef[2])
    if fm.atmosphere:
        atm = us76(alt)
        rho, p_a, a_s = atm.density, atm.pressure, atm.speed_of_sound
    else:
        rho, p_a, a_s = 0.0, 0.0, 340.0
    v_rel = v - np.array([-OMEGA_E * r[1], OMEGA_E * r[0], 0.0])
    if fm.wind is not None and alt < TOP:
        we, wnorth = fm.wind(alt)
        if we or wnorth:
            east, north, _ = enu_basis(lat, lon)
            wind_ecef = we * east + wnorth * north
            v_rel = v_rel - np.array([ca * wind_ecef[0] - sa * wind_ecef[1],
                                      sa * wind_ecef[0] + ca * wind_ecef[1], wind_ecef[2]])
    vb = c_bi.T @ v_rel
    speed = float(np.linalg.norm(v_rel))
    qbar = 0.5 * rho * speed * speed
    mach = speed / a_s
    alpha = float(np.arctan2(vb[2], vb[0])) if speed > 1e-6 else 0.0
    beta = float(np.arcsin(np.clip(vb[1] / speed, -1, 1))) if speed > 1e-6 else 0.0
    tv, ae = fm.thrust(t)
    thrust = max(tv - p_a * ae, 0.0) if tv > 0 else 0.0
    return {"r": r, "v": v, "q": q, "w": w, "c_bi": c_bi, "m": m, "xcg": xcg, "ix": ix,
            "it": it, "lat": lat, "lon": lon, "alt": alt, "rho": rho, "p": p_a, "mach": mach,
            "qbar": qbar, "speed": speed, "vb": vb, "alpha": alpha, "beta": beta,
            "thrust": thrust, "v_rel": v_rel}


def rhs(t: float, y: F, fm: FlightModel) -> F:
    """The state derivative (18,) at time ``t`` [s] and state ``y`` (module docstring)."""
    if np.shape(y) != (18,):
        raise ValueError(f"the 6-DOF state has 18 numbers, not {np.shape(y)}")
    d = derived(t, y, fm)
    r, v, q, w = d["r"], d["v"], d["q"], d["w"]
    c_bi = d["c_bi"]
    m, xcg, ix, it = float(d["m"]), float(d["xcg"]), float(d["ix"]), float(d["it"])
    qbar, mach, vb = float(d["qbar"]), float(d["mach"]), d["vb"]
    assert isinstance(r, np.ndarray) and isinstance(v, np.ndarray)
    assert isinstance(q, np.ndarray) and isinstance(w, np.ndarray)
    assert isinstance(c_bi, np.ndarray) and isinstance(vb, np.ndarray)
    fb = np.array([float(d["thrust"]), 0.0, 0.0])
    mb = np.zeros(3)
    if fm.aero is not None and qbar > 0:
        c_a, c_na, xcp = fm.aero(mach)
        cross = float(np.hypot(vb[1], vb[2]))
        at = np.arctan2(cross, vb[0])
        fa = np.array([-qbar * fm.s_ref * c_a, 0.0, 0.0])
        if cross > 1e-9:
            cn = qbar * fm.s_ref * c_na * np.sin(at)
            fa[1] = -cn * vb[1] / cross
            fa[2] = -cn * vb[2] / cross
        fb = fb + fa
        mb = mb + np.cross([xcg - xcp, 0.0, 0.0], fa)
    # attitude control
    c_ci = fm.command(t, r, v)
    e = c_bi.T @ c_ci
    phi = 0.5 * np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])
    inertia = np.array([ix, it, it])
    wn = np.array([fm.wn_roll, fm.wn, fm.wn])
    m_des = inertia * (wn * wn * phi - 2 * fm.zeta * wn * w)
    dp, dy = y[13], y[14]
    l_fin = xcg - fm.fin_station
    fin_force = qbar * fm.fin_k
    dp_cmd = dy_cmd = 0.0
    if not fm.fins_active:
        fin_force = 0.0
    gain_law = fm.fin_gains is not None and fm.fins_active
    if gain_law:
        assert fm.fin_gains is not None
        dp_cmd, dy_cmd = fin_command(t, phi, w, fm.fin_gains, fm.fin_max)
    elif fin_force > 0 and abs(l_fin) > 1e-6:
        # M_y = -l F_z, M_z = l F_y; fins push F = qbar k delta along z (pitch), y (yaw)
        dp_cmd = float(np.clip(-m_des[1] / l_fin / fin_force, -fm.fin_max, fm.fin_max))
        dy_cmd = float(np.clip(m_des[2] / l_fin / fin_force, -fm.fin_max, fm.fin_max))
    ff = np.array([0.0, fin_force * dy, fin_force * dp])
    fb = fb + ff
    m_fin = np.cross([l_fin, 0.0, 0.0], ff)
    mb = mb + m_fin
    u_jet = np.zeros(3)              # the jets' moment commands (roll, pitch, yaw)
    if fm.jet_force > 0 or fm.jet_roll_moment > 0:
        l_jet = abs(xcg - fm.jet_station)
        rest = m_des - m_fin
        if gain_law:                 # the fin loop alone in pitch and yaw
            rest[1:] = 0.0
        lim = np.array([fm.jet_roll_moment, fm.jet_force * l_jet, fm.jet_force * l_jet])
        u_jet = np.clip(rest, -lim, lim)
    m_valve = y[15:18]               # the moments the valve delivers
    if fm.jet_tau > 0:
        dvalve = (u_jet - m_valve) / fm.jet_tau
        mb = mb + m_valve
    else:
        dvalve = np.zeros(3)
        mb = mb + u_jet
    if fm.fins_active:
        ddp = float(np.clip((dp_cmd - dp) / fm.fin_tau, -fm.fin_rate, fm.fin_rate))
        ddy = float(np.clip((dy_cmd - dy) / fm.fin_tau, -fm.fin_rate, fm.fin_rate))
    else:
        ddp = ddy = 0.0
    acc = c_bi @ fb / m
    if fm.gravity:
        acc = acc + np.array(gravity_j2(r[0], r[1], r[2], J2 if fm.j2 else 0.0))
    wdot = (mb - np.cross(w, inertia * w)) / inertia
    qdot = np.array(quat_rate(q, w))
    out = np.empty(18)
    out[0:3] = v
    out[3:6] = acc
    out[6:10] = qdot
    out[10:13] = wdot
    out[13] = ddp
    out[14] = ddy
    out[15:18] = dvalve
    return out
