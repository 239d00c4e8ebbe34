"""Earth: the WGS-84 and gravity constants (defined here only), frames, the launch state,
orbital elements.

ECI here is the Earth-centred frame aligned with ECEF at t = 0 (lift-off): ECEF is ECI
rotated by ``OMEGA_E t`` about z.  The nodal regression rate ``-1.5 n J2 (R/p)^2 cos i``
(Vallado, *Fundamentals of Astrodynamics*, 4th ed., Eq. 9-41).  The launch pad's ECEF
position through pymap3d's forward map.  The kernels the flight integrates (J2 gravity,
Vallado Eq. 8-30; the geodetic inverse) are :mod:`launcher_cli.physics.flight.gravity` and
:mod:`launcher_cli.physics.flight.geodetic`, on these constants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d
from numpy.typing import NDArray

__all__ = ["MU", "R_EQ", "J2", "OMEGA_E", "WGS84_F", "WGS84_B", "WGS84_E2", "WGS84_EP2",
           "eci_to_ecef", "ecef_to_eci_vec", "launch_state", "OrbitElements",
           "orbit_elements", "nodal_regression_rate", "enu_basis"]

F = NDArray[np.float64]

MU = 3.986004418e14          # [m^3/s^2] WGS-84 (with atmosphere)
R_EQ = 6378137.0             # [m] WGS-84 semi-major axis
J2 = 1.08262668e-3           # [1] EGM96 / WGS-84 C20 (unnormalised)
OMEGA_E = 7.2921150e-5       # [rad/s] WGS-84
WGS84_F = 1.0 / 298.257223563                      # [1] WGS-84 flattening
WGS84_B = R_EQ * (1 - WGS84_F)                     # [m] semi-minor axis
WGS84_E2 = WGS84_F * (2 - WGS84_F)                 # [1] first eccentricity squared
WGS84_EP2 = (R_EQ**2 - WGS84_B**2) / WGS84_B**2    # [1] second eccentricity squared


def _rz(angle: float) -> F:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def eci_to_ecef(r: F, t: float) -> F:
    """Rotate an ECI vector into ECEF at time t [s] (frames aligned at t = 0)."""
    return _rz(OMEGA_E * t) @ r


def ecef_to_eci_vec(v: F, t: float) -> F:
    return _rz(OMEGA_E * t).T @ v


def enu_basis(lat: float, lon: float) -> tuple[F, F, F]:
    """East, north, up unit vectors (ECEF) at a geodetic latitude and longitude [rad]."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return (np.array([-so, co, 0.0]), np.array([-sl * co, -sl * so, cl]),
            np.array([cl * co, cl * so, sl]))


def launch_state(lat: float, lon: float, alt: float) -> tuple[F, F]:
    """ECI position [m] and inertial velocity [m/s] of a pad at rest on the rotating Earth."""
    x, y, z = pymap3d.geodetic2ecef(lat, lon, alt, deg=False)
    r = np.array([x, y, z], dtype=float)
    return r, np.cross([0.0, 0.0, OMEGA_E], r)


@dataclass(frozen=True)
class OrbitElements:
    a: float                 # [m]
    e: float                 # [1]
    inclination: float       # [rad]
    raan: float              # [rad]
    perigee_altitude: float  # [m] above R_EQ
    apogee_altitude: float   # [m] above R_EQ
    energy: float            # [m^2/s^2]
    h: F                     # angular momentum [m^2/s]


def orbit_elements(r: F, v: F) -> OrbitElements:
    """Keplerian elements from an inertial state (Vallado Algorithm 9)."""
    rn = float(np.linalg.norm(r))
    h = np.cross(r, v)
    hn = float(np.linalg.norm(h))
    energy = 0.5 * float(v @ v) - MU / rn
    a = -MU / (2 * energy)
    evec = np.cross(v, h) / MU - r / rn
    e = float(np.linalg.norm(evec))
    inc = float(np.arccos(np.clip(h[2] / hn, -1.0, 1.0)))
    node = np.cross([0.0, 0.0, 1.0], h)
    raan = float(np.arctan2(node[1], node[0]))
    rp = a * (1 - e)
    ra = a * (1 + e) if e < 1 else np.inf
    return OrbitElements(a, e, inc, raan, rp - R_EQ, ra - R_EQ, energy, h)


def nodal_regression_rate(a: float, e: float, inc: float, j2: float = J2) -> float:
    """Secular RAAN rate [rad/s] from J2 (Vallado Eq. 9-41)."""
    n = np.sqrt(MU / a**3)
    p = a * (1 - e * e)
    return float(-1.5 * n * j2 * (R_EQ / p) ** 2 * np.cos(inc))
