"""Compiled (numba) pieces of the rigid 6-DOF right-hand side shared by the rigid flight
(:mod:`launcher_cli.physics.flight.compiled`) and the flexible one
(:mod:`launcher_cli.physics.flight.flexible`): one implementation of each, so the two
models cannot drift apart.

- :func:`aero_body_forces`: the axial force and the nonlinear normal force of the
  air-relative velocity in body axes, C_A, C_N_alpha and x_cp interpolated in Mach;
- :func:`attitude_error`: the small rotation from the body frame to the commanded frame;
- :func:`roll_jet_moment`: the jets' roll law (a second-order attitude law, clipped);
- :func:`translation_rates`: dr/dt and dv/dt (the body force rotated to ECI, J2 gravity);
- :func:`euler_rates`: the body rates' derivatives of the axisymmetric body (Euler's
  equations, I_y = I_z).

Every kernel takes and returns scalars (or writes into a caller's array), so that numba
inlines them and neither model pays for the sharing.
"""

from __future__ import annotations

import math

from numba import njit

from launcher_cli.physics.earth import J2
from launcher_cli.physics.flight.gravity import gravity_j2
from launcher_cli.physics.flight.interpolation import interp_at, locate
from launcher_cli.physics.flight.vector import clip

__all__ = ["aero_body_forces", "attitude_error", "roll_jet_moment", "translation_rates",
           "euler_rates"]


@njit(cache=True)
def aero_body_forces(qbar, mach, vb, s_ref, aero):  # pragma: no cover - compiled
    """(F_x, F_y, F_z [N] in body axes, N_alpha = qbar S C_N_alpha [N/rad], x_cp [m]) at
    dynamic pressure ``qbar`` [Pa], Mach ``mach`` and the body-axis air-relative velocity
    ``vb`` (3,) [m/s]; ``aero`` (4, n): Mach, C_A, C_N_alpha, x_cp.  The normal force is
    ``qbar S C_N_alpha sin(alpha_total)`` opposite the cross-flow."""
    j = locate(mach, aero[0])
    c_a = interp_at(mach, aero[0], aero[1], j)
    c_na = interp_at(mach, aero[0], aero[2], j)
    xcp = interp_at(mach, aero[0], aero[3], j)
    cross = math.hypot(vb[1], vb[2])
    at = math.atan2(cross, vb[0])
    fa0, fa1, fa2 = -qbar * s_ref * c_a, 0.0, 0.0
    if cross > 1e-9:
        cn = qbar * s_ref * c_na * math.sin(at)
        fa1 = -cn * vb[1] / cross
        fa2 = -cn * vb[2] / cross
    return fa0, fa1, fa2, qbar * s_ref * c_na, xcp


@njit(cache=True)
def attitude_error(c, cc):  # pragma: no cover - compiled
    """(phi_x, phi_y, phi_z) [rad]: the small rotation from the body (``c``: body to ECI) to
    the commanded frame (``cc``: commanded to ECI), the antisymmetric part of ``c^T cc``."""
    e21 = c[0, 2] * cc[0, 1] + c[1, 2] * cc[1, 1] + c[2, 2] * cc[2, 1]
    e12 = c[0, 1] * cc[0, 2] + c[1, 1] * cc[1, 2] + c[2, 1] * cc[2, 2]
    e02 = c[0, 0] * cc[0, 2] + c[1, 0] * cc[1, 2] + c[2, 0] * cc[2, 2]
    e20 = c[0, 2] * cc[0, 0] + c[1, 2] * cc[1, 0] + c[2, 2] * cc[2, 0]
    e10 = c[0, 1] * cc[0, 0] + c[1, 1] * cc[1, 0] + c[2, 1] * cc[2, 0]
    e01 = c[0, 0] * cc[0, 1] + c[1, 0] * cc[1, 1] + c[2, 0] * cc[2, 1]
    return 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)


@njit(cache=True)
def roll_jet_moment(ix, phi_x, w_x, wn_roll, zeta, jet_roll):  # pragma: no cover
    """The jets' roll moment [N m]: ``I_x (w_n^2 phi_x - 2 zeta w_n w_x)`` clipped to the
    jets' ``jet_roll`` [N m] (``ix`` [kg m^2], ``phi_x`` [rad], ``w_x`` [rad/s], ``wn_roll``
    [rad/s])."""
    m_des = ix * (wn_roll * wn_roll * phi_x - 2 * zeta * wn_roll * w_x)
    return clip(m_des - 0.0, -jet_roll, jet_roll)


@njit(cache=True)
def translation_rates(out, v, r, c, fb0, fb1, fb2, m, gravity, j2):  # pragma: no cover
    """``out[0:3] = v``, ``out[3:6] = C fb / m + g(r)`` [m/s, m/s^2]: the body force (fb0,
    fb1, fb2) [N] rotated to ECI by ``c`` over the mass ``m`` [kg], plus the J2 gravity
    (``gravity``, ``j2``: switches)."""
    for i in range(3):
        out[i] = v[i]
        out[3 + i] = (c[i, 0] * fb0 + c[i, 1] * fb1 + c[i, 2] * fb2) / m
    if gravity:
        gx, gy, gz = gravity_j2(r[0], r[1], r[2], J2 if j2 else 0.0)
        out[3] += gx
        out[4] += gy
        out[5] += gz


@njit(cache=True)
def euler_rates(w, ix, it, mb0, mb1, mb2):  # pragma: no cover - compiled
    """(dw_x, dw_y, dw_z) [rad/s^2] of the body rates ``w`` (3,) [rad/s] under the body
    moment (mb0, mb1, mb2) [N m], roll inertia ``ix``, transverse ``it`` [kg m^2]."""
    iw0, iw1, iw2 = ix * w[0], it * w[1], it * w[2]
    return ((mb0 - (w[1] * iw2 - w[2] * iw1)) / ix, (mb1 - (w[2] * iw0 - w[0] * iw2)) / it,
            (mb2 - (w[0] * iw1 - w[1] * iw0)) / it)
