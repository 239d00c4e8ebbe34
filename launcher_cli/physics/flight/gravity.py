"""Gravity with J2 (numba; Vallado, *Fundamentals of Astrodynamics*, 4th ed., Eq. 8-30), on
the constants of :mod:`launcher_cli.physics.earth`: the one gravity model of the reference
and the compiled right-hand side."""

from __future__ import annotations

import math

from numba import njit

from launcher_cli.physics.earth import MU, R_EQ

__all__ = ["gravity_j2"]


@njit(cache=True)
def gravity_j2(x, y, z, j2):  # pragma: no cover - compiled
    """Gravitational acceleration (gx, gy, gz) [m/s^2] at the ECI or ECEF position
    (x, y, z) [m], with the zonal coefficient ``j2`` [1] (0: the point mass)."""
    rn2 = x * x + y * y + z * z
    rn = math.sqrt(rn2)
    k = 1.5 * j2 * (R_EQ * R_EQ / rn2)
    zr2 = z * z / rn2
    f = -MU / (rn2 * rn)
    return (f * x * (1 + k * (1 - 5 * zr2)), f * y * (1 + k * (1 - 5 * zr2)),
            f * z * (1 + k * (3 - 5 * zr2)))
