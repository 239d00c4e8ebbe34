"""US Standard Atmosphere 1976 (numba), zero above 86 km: the one atmosphere of the
reference and the compiled right-hand side.

The formulas and layer constants of ``fluids.ATMOSPHERE_1976`` (its layer bases in
geopotential altitude, lapse rates, base temperatures and pressures, g0 and the Earth
radius of the geopotential conversion), written out so that numba compiles them;
tests/unit/test_trajectory.py checks them against ``fluids`` itself and the published table.
Above ``TOP`` (86 km) density and pressure are 0 (a clean vacuum for the ascent) and the
temperature and speed of sound those of 86 km, so Mach stays defined; below 0 the
sea-level state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from fluids.atmosphere import H_std, P_std, T_grad, T_std, g0, r0
from numba import njit

__all__ = ["TOP", "AtmosphereState", "us76", "us76_kernel"]

TOP = 86_000.0   # [m] geometric

# R* = 8314.32 J/(kmol K), M0 = 28.9644 kg/kmol (US76, as fluids writes them)
H_STD = np.array(H_std, dtype=float)      # [m] layer bases, geopotential
T_GRAD = np.array(T_grad, dtype=float)    # [K/m] lapse rates
T_STD = np.array(T_std, dtype=float)      # [K] base temperatures
P_STD = np.array(P_std, dtype=float)      # [Pa] base pressures
R_STAR = 8314.32                          # [J/(kmol K)]
M0 = 28.9644                              # [kg/kmol]
RHO_K = 0.00348367635597379               # [kg K/J] M0 / R*, as fluids writes it
A2_K = 401.87430086589046                 # [m^2/(s^2 K)] gamma R* / M0, as fluids writes it
G0_US76, R0_US76 = float(g0), float(r0)   # [m/s^2], [m]
TOP_H = R0_US76 * TOP / (R0_US76 + TOP)   # [m] geopotential altitude of TOP


@njit(cache=True)
def us76_kernel(z):  # pragma: no cover - compiled
    """(temperature [K], pressure [Pa], density [kg/m^3], speed of sound [m/s]) at
    geometric altitude ``z`` [m] (module docstring)."""
    if z >= TOP:
        hh = TOP_H
    else:
        zz = max(z, 0.0)
        hh = R0_US76 * zz / (R0_US76 + zz)
    i = 7
    if hh <= 0.0:
        i = 0
    else:
        for k in range(8):
            if H_STD[k] >= hh:
                i = k - 1
                break
    t_layer, lapse = T_STD[i], T_GRAD[i]
    dh = hh - H_STD[i]
    temp = t_layer + lapse * dh
    if lapse == 0.0:
        p = P_STD[i] * math.exp(-G0_US76 * M0 * dh / (R_STAR * t_layer))
    else:
        p = P_STD[i] * (t_layer / temp) ** (G0_US76 * M0 / (R_STAR * lapse))
    a = math.sqrt(A2_K * temp)
    if z >= TOP:
        return temp, 0.0, 0.0, a
    return temp, p, p * RHO_K / temp, a


@dataclass(frozen=True)
class AtmosphereState:
    temperature: float      # [K]
    pressure: float         # [Pa]
    density: float          # [kg/m^3]
    speed_of_sound: float   # [m/s]


def us76(h: float) -> AtmosphereState:
    """Atmosphere at geometric altitude ``h`` [m] (:func:`us76_kernel`, by name)."""
    t, p, rho, a = us76_kernel(float(h))
    return AtmosphereState(float(t), float(p), float(rho), float(a))
