"""Ascent guidance: the commanded body frame ``C_ci(t, r, v)`` (columns: the commanded body
axes x, y, z in ECI) of every flight phase, in numpy.

The laws (docs/trajectory.md, "Guidance"):

- :class:`AscentLaw`, solid stages: vertical rise; a pitch-over by ``kick`` in the launch
  plane; the kicked attitude held until the air-relative flight-path angle has come down to
  it; then zero angle of attack on the air-relative velocity (gravity turn); after stage-1
  burn-out (``upper``, a :class:`PitchProgramme`) a linear pitch programme in the target
  orbit plane with yaw steering (:func:`in_plane`);
- :class:`CoastLaw`: along the inertial velocity;
- :class:`CircularisationLaw`: along the velocity still to be gained for a circular orbit
  in the target plane (:func:`v_go`).

Each law is a frozen dataclass with ``command(t, r, v)`` (this module: the readable
reference) and ``packed()``, its mode number and parameter vector for the compiled
right-hand side (:mod:`launcher_cli.physics.flight_fast`, the same mathematics, checked
against this module by ``tests/test_trajectory.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from launcher_cli.physics.earth import MU, OMEGA_E

__all__ = ["frame", "in_plane", "v_go", "target_plane_normal", "PitchProgramme", "AscentLaw",
           "CoastLaw", "CircularisationLaw", "GuidanceLaw", "V_ORBIT", "TO_GAIN_MIN",
           "YAW_MAX", "PITCH_MIN", "PITCH_MAX", "MODE_ASCENT", "MODE_COAST",
           "MODE_CIRCULARISE", "N_GUIDANCE_PARAMS"]

F = NDArray[np.float64]

# Yaw steering (project choices, docs/trajectory.md "Guidance"): the out-of-plane velocity
# is spread over the velocity still to be gained, estimated as V_ORBIT - |v| but not below
# TO_GAIN_MIN, and the yaw term (a direction cosine) is limited to YAW_MAX.
V_ORBIT = 7.5e3          # [m/s] the order of the orbital speed to be reached
TO_GAIN_MIN = 300.0      # [m/s]
YAW_MAX = 0.3            # [1]
# The pitch programme's commanded pitch is held within [PITCH_MIN, PITCH_MAX] above the
# local horizontal (project choice: never pitched through the vertical, never more than
# 30 deg nose down, whatever the solved rate).
PITCH_MIN = float(np.radians(-30.0))   # [rad]
PITCH_MAX = float(np.radians(89.0))    # [rad]

MODE_ASCENT, MODE_COAST, MODE_CIRCULARISE = 0, 1, 2
#: layout of ``packed()``: [t_kick, t_kick_end, kick, y_plane (3), has_upper, t0, theta0,
#: rate, normal (3)]
N_GUIDANCE_PARAMS = 14


def frame(x: F, y_hint: F) -> F:
    """Right-handed frame (as columns) with x along ``x`` and y the part of ``y_hint``
    normal to it."""
    x = x / np.linalg.norm(x)
    y = y_hint - (y_hint @ x) * x
    y = y / np.linalg.norm(y)
    return np.column_stack([x, y, np.cross(x, y)])


def in_plane(r: F, v: F, theta: float, normal: F | None = None) -> F:
    """Frame with x at pitch ``theta`` above the local horizontal, in the plane of r and v
    (or the plane with unit ``normal`` through r, with yaw steering)."""
    up = r / np.linalg.norm(r)
    if normal is None:
        h = v - (v @ up) * up
        h = h / np.linalg.norm(h)
        x = np.cos(theta) * h + np.sin(theta) * up
    else:
        h = np.cross(normal, up)
        h = h / np.linalg.norm(h)
        # yaw steering: spread the out-of-plane velocity over the velocity still to be
        # gained (a plane change then costs about (v.n)^2 / (2 dV) instead of |v.n|)
        to_gain = max(V_ORBIT - float(np.linalg.norm(v)), TO_GAIN_MIN)
        yaw = float(np.clip(-(v @ normal) / to_gain, -YAW_MAX, YAW_MAX))
        x = np.cos(theta) * h + np.sin(theta) * up + yaw * normal
    return frame(x, np.cross(h, up))


def v_go(r: F, v: F, normal: F) -> F:
    """Velocity still to be gained for a circular orbit at the current radius, in the plane
    with unit ``normal``."""
    up = r / np.linalg.norm(r)
    h = np.cross(normal, up)
    h = h / np.linalg.norm(h)
    return np.sqrt(MU / np.linalg.norm(r)) * h - v


def target_plane_normal(r: F, v: F, inclination: float) -> F:
    """Unit normal of the plane of inclination ``inclination`` through r, the one nearer the
    current angular momentum: n = (sin i sin W, -sin i cos W, cos i), n . r = 0."""
    x, y, z = r / np.linalg.norm(r)
    rxy = np.hypot(x, y)
    arg = float(np.clip(-z / np.tan(inclination) / rxy, -1.0, 1.0)) if abs(
        np.tan(inclination)) > 1e-12 else 0.0
    phi = np.arctan2(y, x)
    h = np.cross(r, v)
    h = h / np.linalg.norm(h)
    best = None
    for om in (phi + np.arcsin(arg), phi + np.pi - np.arcsin(arg)):
        n = np.array([np.sin(inclination) * np.sin(om), -np.sin(inclination) * np.cos(om),
                      np.cos(inclination)])
        if best is None or n @ h > best @ h:
            best = n
    assert best is not None
    return best


@dataclass(frozen=True)
class PitchProgramme:
    """Linear pitch programme from ``t0``: ``theta = theta0 + rate (t - t0)`` [rad] above
    the local horizontal, in the plane with unit ``normal``."""

    t0: float
    theta0: float
    rate: float
    normal: F


@dataclass(frozen=True)
class AscentLaw:
    """Solid-stage ascent (module docstring); times [s], ``kick`` [rad], ``y_plane`` the
    launch-plane normal (ECI)."""

    t_kick: float
    t_kick_end: float
    kick: float
    y_plane: F
    upper: PitchProgramme | None = None

    def command(self, t: float, r: F, v: F) -> F:
        up = r / np.linalg.norm(r)
        p = self.upper
        if p is not None and t >= p.t0:
            th = float(np.clip(p.theta0 + p.rate * (t - p.t0), PITCH_MIN, PITCH_MAX))
            return in_plane(r, v, th, p.normal)
        y0 = self.y_plane
        if t < self.t_kick:
            return frame(up, y0)
        h = np.cross(up, y0)                 # downrange: up x (down x up) = down
        if t < self.t_kick_end:
            th = np.pi / 2 - self.kick * (t - self.t_kick) / (self.t_kick_end - self.t_kick)
            return frame(np.cos(th) * h + np.sin(th) * up, y0)
        th_hold = np.pi / 2 - self.kick
        vrel = v - np.array([-OMEGA_E * r[1], OMEGA_E * r[0], 0.0])
        fpa = np.arcsin(np.clip(vrel @ up / np.linalg.norm(vrel), -1.0, 1.0))
        if fpa > th_hold:
            return frame(np.cos(th_hold) * h + np.sin(th_hold) * up, y0)
        return frame(vrel, y0)

    def packed(self) -> tuple[int, F]:
        p = np.zeros(N_GUIDANCE_PARAMS)
        p[0:3] = self.t_kick, self.t_kick_end, self.kick
        p[3:6] = self.y_plane
        if self.upper is not None:
            p[6:10] = 1.0, self.upper.t0, self.upper.theta0, self.upper.rate
            p[10:13] = self.upper.normal
        return MODE_ASCENT, p


@dataclass(frozen=True)
class CoastLaw:
    """Along the inertial velocity, wings in the orbit plane."""

    def command(self, t: float, r: F, v: F) -> F:
        return frame(v, np.cross(v, r))

    def packed(self) -> tuple[int, F]:
        return MODE_COAST, np.zeros(N_GUIDANCE_PARAMS)


@dataclass(frozen=True)
class CircularisationLaw:
    """Along :func:`v_go` in the plane with unit ``normal``."""

    normal: F

    def command(self, t: float, r: F, v: F) -> F:
        vg = v_go(r, v, self.normal)
        return frame(vg, np.cross(r, vg) if np.linalg.norm(vg) > 1e-6 else self.normal)

    def packed(self) -> tuple[int, F]:
        p = np.zeros(N_GUIDANCE_PARAMS)
        p[10:13] = self.normal
        return MODE_CIRCULARISE, p


GuidanceLaw = AscentLaw | CoastLaw | CircularisationLaw
