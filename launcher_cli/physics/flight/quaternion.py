"""Attitude quaternions (scalar first, body to ECI): the kernels (numba) of the reference
and the compiled right-hand side, and the conversion from a rotation matrix the launch
state needs once (numpy).

``dq/dt = q (x) (0, omega) / 2`` with ``omega`` the body rate (:func:`quat_rate`);
:func:`quat_to_dcm` the body-to-inertial rotation matrix.  tests/unit/test_trajectory.py checks
them against scipy's ``Rotation``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["unit_quat", "quat_to_dcm", "quat_rate", "dcm_to_quat"]

F = NDArray[np.float64]


@njit(cache=True)
def unit_quat(q):  # pragma: no cover - compiled
    """``q / |q|`` for a quaternion (4,)."""
    qn = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return np.array([q[0] / qn, q[1] / qn, q[2] / qn, q[3] / qn])


@njit(cache=True)
def quat_to_dcm(q):  # pragma: no cover - compiled
    """Body-to-inertial rotation matrix (3, 3) of a unit quaternion (4,), scalar first."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    c = np.empty((3, 3))
    c[0, 0], c[0, 1], c[0, 2] = (1 - 2 * (y * y + z * z), 2 * (x * y - w * z),
                                 2 * (x * z + w * y))
    c[1, 0], c[1, 1], c[1, 2] = (2 * (x * y + w * z), 1 - 2 * (x * x + z * z),
                                 2 * (y * z - w * x))
    c[2, 0], c[2, 1], c[2, 2] = (2 * (x * z - w * y), 2 * (y * z + w * x),
                                 1 - 2 * (x * x + y * y))
    return c


@njit(cache=True)
def quat_rate(q, w):  # pragma: no cover - compiled
    """``dq/dt = q (x) (0, w) / 2`` [1/s] (4 values) of the quaternion ``q`` (4,) at the
    body rate ``w`` (3,) [rad/s]."""
    w1, x1, y1, z1 = q[0], q[1], q[2], q[3]
    x2, y2, z2 = w[0], w[1], w[2]
    return (0.5 * (-x1 * x2 - y1 * y2 - z1 * z2), 0.5 * (w1 * x2 + y1 * z2 - z1 * y2),
            0.5 * (w1 * y2 - x1 * z2 + z1 * x2), 0.5 * (w1 * z2 + x1 * y2 - y1 * x2))


def dcm_to_quat(c: F) -> F:
    """Unit quaternion (scalar first, w >= 0) of a rotation matrix (Shepperd's method)."""
    tr = np.trace(c)
    k = int(np.argmax([tr, c[0, 0], c[1, 1], c[2, 2]]))
    if k == 0:
        w = 0.5 * np.sqrt(1 + tr)
        q = np.array([w, (c[2, 1] - c[1, 2]) / (4 * w), (c[0, 2] - c[2, 0]) / (4 * w),
                      (c[1, 0] - c[0, 1]) / (4 * w)])
    else:
        i, j, l = [(0, 1, 2), (1, 2, 0), (2, 0, 1)][k - 1]
        s = 0.5 * np.sqrt(1 + c[i, i] - c[j, j] - c[l, l])
        q = np.empty(4)
        q[1 + i] = s
        q[0] = (c[l, j] - c[j, l]) / (4 * s)
        q[1 + j] = (c[j, i] + c[i, j]) / (4 * s)
        q[1 + l] = (c[l, i] + c[i, l]) / (4 * s)
    return q if q[0] >= 0 else -q
