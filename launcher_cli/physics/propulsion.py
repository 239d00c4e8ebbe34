"""Stage sequencing and propellant consumption (pure functions on SI floats)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["StageTimes", "stage_sequence", "burned_fraction", "G0"]

#: Standard gravity [m/s^2] (CGPM 1901), used with Isp in seconds.
G0 = 9.80665

F = NDArray[np.float64]


@dataclass(frozen=True)
class StageTimes:
    ignition: float     # [s] from stage-1 ignition (t = 0)
    burnout: float      # [s]
    separation: float   # [s]


def stage_sequence(burn_times: list[float], ignition_delays: list[float],
                   separation_delays: list[float]) -> list[StageTimes]:
    """Ignition, burn-out and separation times of stages fired in series from t = 0.

    Stage 1 ignites at lift-off plus its ignition delay; each next stage ignites its own
    delay after the previous one separates.
    """
    out = []
    t = 0.0
    for burn, ign, sep in zip(burn_times, ignition_delays, separation_delays, strict=True):
        t_ign = t + ign
        t_bo = t_ign + burn
        out.append(StageTimes(t_ign, t_bo, t_bo + sep))
        t = t_bo + sep
    return out


def burned_fraction(t_since_ignition: float, burn_time: float,
                    thrust_time: F | None = None, thrust: F | None = None) -> float:
    """Fraction of the propellant burnt, proportional to delivered impulse.

    With a thrust table (time from ignition, thrust) the mass flow is proportional to thrust
    (constant Isp); without one, the flow is constant.
    """
    if t_since_ignition <= 0.0:
        return 0.0
    if t_since_ignition >= burn_time:
        return 1.0
    if thrust_time is None or thrust is None:
        return t_since_ignition / burn_time
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (thrust[1:] + thrust[:-1]) * np.diff(
        thrust_time))])
    total = cum[-1]
    if total <= 0.0:
        return t_since_ignition / burn_time
    i = int(np.clip(np.searchsorted(thrust_time, t_since_ignition) - 1, 0, len(thrust) - 2))
    dt = t_since_ignition - thrust_time[i]
    h = thrust_time[i + 1] - thrust_time[i]
    f0, f1 = thrust[i], thrust[i + 1]
    part = f0 * dt + 0.5 * (f1 - f0) * dt * dt / h
    return float((cum[i] + part) / total)
