"""US Standard Atmosphere 1976 through ``fluids.ATMOSPHERE_1976``, zero above 86 km.

Above 86 km the model returns density and pressure 0 (a clean vacuum for the ascent) and
the 86 km speed of sound and temperature, so Mach stays defined.  Wind: an optional
horizontal profile versus altitude, interpolated.
"""

from __future__ import annotations

from dataclasses import dataclass

from fluids.atmosphere import ATMOSPHERE_1976

__all__ = ["AtmosphereState", "us76", "TOP"]

TOP = 86_000.0   # [m] geometric


@dataclass(frozen=True)
class AtmosphereState:
    temperature: float      # [K]
    pressure: float         # [Pa]
    density: float          # [kg/m^3]
    speed_of_sound: float   # [m/s]


_TOP = ATMOSPHERE_1976(TOP)


def us76(h: float) -> AtmosphereState:
    """Atmosphere at geometric altitude ``h`` [m] (below 0 the sea-level state)."""
    if h >= TOP:
        return AtmosphereState(float(_TOP.T), 0.0, 0.0, float(_TOP.v_sonic))
    a = ATMOSPHERE_1976(max(h, 0.0))
    return AtmosphereState(float(a.T), float(a.P), float(a.rho), float(a.v_sonic))
