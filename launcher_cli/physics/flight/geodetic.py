"""The geodetic inverse (numba): ECEF position to WGS-84 latitude, longitude and height,
in closed form (Heikkinen 1982, as in Zhu 1994), on the constants of
:mod:`launcher_cli.physics.earth`.  The one geodetic routine of the flight (the reference
and the compiled right-hand side, the ground event); tests/unit/test_trajectory.py checks it
against pymap3d's iterative inverse.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from launcher_cli.physics.earth import OMEGA_E, R_EQ, WGS84_B, WGS84_E2, WGS84_EP2

__all__ = ["geodetic", "eci_altitude"]


@njit(cache=True)
def geodetic(x, y, z):  # pragma: no cover - compiled
    """Geodetic latitude [rad], longitude [rad] and height above the ellipsoid [m] of the
    ECEF position (x, y, z) [m]."""
    a, b, e2, ep2 = R_EQ, WGS84_B, WGS84_E2, WGS84_EP2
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
def eci_altitude(t, y):  # pragma: no cover - compiled
    """Geodetic height [m] of the ECI position ``y[0:3]`` [m] at time ``t`` [s] (ECEF is
    ECI turned by ``OMEGA_E t``, :mod:`launcher_cli.physics.earth`)."""
    ang = OMEGA_E * t
    ca, sa = math.cos(ang), math.sin(ang)
    return geodetic(ca * y[0] + sa * y[1], -sa * y[0] + ca * y[1], y[2])[2]
