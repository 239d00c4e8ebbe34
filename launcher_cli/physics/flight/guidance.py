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

Each law is a frozen dataclass with ``command(t, r, v)`` (the readable reference, numpy)
and ``packed()``, its mode number and parameter vector for the compiled right-hand side.
The vector's layout is the ``G_*`` indices below, used by the packers, by :func:`unpack`
and by :func:`command_kernel`, the same laws compiled (numba) for
:mod:`launcher_cli.physics.flight.compiled` and checked against the reference by
``tests/unit/test_trajectory.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from launcher_cli.physics.earth import MU, OMEGA_E
from launcher_cli.physics.flight import vector as V

__all__ = ["frame", "in_plane", "v_go", "target_plane_normal", "PitchProgramme",
           "AscentLaw", "CoastLaw", "CircularisationLaw", "GuidanceLaw", "V_ORBIT",
           "TO_GAIN_MIN", "YAW_MAX", "PITCH_MIN", "PITCH_MAX", "MODE_ASCENT", "MODE_COAST",
           "MODE_CIRCULARISE", "G_T_KICK", "G_T_KICK_END", "G_KICK", "G_Y_PLANE",
           "G_HAS_UPPER", "G_UPPER_T0", "G_UPPER_THETA0", "G_UPPER_RATE", "G_NORMAL",
           "N_GUIDANCE_PARAMS", "unpack", "command_kernel", "v_go_kernel"]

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

# Layout of the guidance parameter vector (``packed()``): the index of each field; a vector
# field (3 values) starts at its index.  Unused fields are 0.
G_T_KICK = 0            # [s] AscentLaw.t_kick
G_T_KICK_END = 1        # [s] AscentLaw.t_kick_end
G_KICK = 2              # [rad] AscentLaw.kick
G_Y_PLANE = 3           # (3) [1] AscentLaw.y_plane, the launch-plane normal (ECI)
G_HAS_UPPER = 6         # 1: AscentLaw.upper is set, else 0
G_UPPER_T0 = 7          # [s] PitchProgramme.t0
G_UPPER_THETA0 = 8      # [rad] PitchProgramme.theta0
G_UPPER_RATE = 9        # [rad/s] PitchProgramme.rate
G_NORMAL = 10           # (3) [1] the target-plane normal: PitchProgramme.normal,
#                         CircularisationLaw.normal
N_GUIDANCE_PARAMS = G_NORMAL + 3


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
        p[G_T_KICK], p[G_T_KICK_END], p[G_KICK] = self.t_kick, self.t_kick_end, self.kick
        p[G_Y_PLANE:G_Y_PLANE + 3] = self.y_plane
        if self.upper is not None:
            p[G_HAS_UPPER] = 1.0
            p[G_UPPER_T0], p[G_UPPER_THETA0] = self.upper.t0, self.upper.theta0
            p[G_UPPER_RATE] = self.upper.rate
            p[G_NORMAL:G_NORMAL + 3] = self.upper.normal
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
        p[G_NORMAL:G_NORMAL + 3] = self.normal
        return MODE_CIRCULARISE, p


GuidanceLaw = AscentLaw | CoastLaw | CircularisationLaw


def unpack(mode: int, g: F) -> GuidanceLaw:
    """The law whose ``packed()`` is (``mode``, ``g``): the inverse of the packers."""
    if mode == MODE_COAST:
        return CoastLaw()
    normal = np.array(g[G_NORMAL:G_NORMAL + 3])
    if mode == MODE_CIRCULARISE:
        return CircularisationLaw(normal)
    upper = PitchProgramme(float(g[G_UPPER_T0]), float(g[G_UPPER_THETA0]),
                           float(g[G_UPPER_RATE]), normal) if g[G_HAS_UPPER] else None
    return AscentLaw(float(g[G_T_KICK]), float(g[G_T_KICK_END]), float(g[G_KICK]),
                     np.array(g[G_Y_PLANE:G_Y_PLANE + 3]), upper)


# ----------------------------------------------------------------------------- compiled

@njit(cache=True)
def v_go_kernel(r, v, normal):  # pragma: no cover - compiled
    """:func:`v_go` compiled [m/s]."""
    up = V.div3(r, V.norm3(r))
    h = V.cross3(normal, up)
    h = V.div3(h, V.norm3(h))
    s = math.sqrt(MU / V.norm3(r))
    return np.array([s * h[0] - v[0], s * h[1] - v[1], s * h[2] - v[2]])


@njit(cache=True)
def command_kernel(t, r, v, mode, g):  # pragma: no cover - compiled
    """The commanded frame ``C_ci`` (3, 3) of the law (``mode``, ``g``) = ``packed()`` at
    time ``t`` [s], ECI position ``r`` [m] and velocity ``v`` [m/s]: ``AscentLaw``,
    ``CoastLaw`` and ``CircularisationLaw.command`` compiled."""
    if mode == MODE_COAST:
        return V.frame(v, V.cross3(v, r))
    if mode == MODE_CIRCULARISE:
        normal = g[G_NORMAL:G_NORMAL + 3]
        vg = v_go_kernel(r, v, normal)
        if V.norm3(vg) > 1e-6:
            return V.frame(vg, V.cross3(r, vg))
        return V.frame(vg, normal)
    up = V.div3(r, V.norm3(r))
    if g[G_HAS_UPPER] != 0.0 and t >= g[G_UPPER_T0]:
        th = V.clip(g[G_UPPER_THETA0] + g[G_UPPER_RATE] * (t - g[G_UPPER_T0]), PITCH_MIN,
                    PITCH_MAX)
        normal = g[G_NORMAL:G_NORMAL + 3]
        h = V.cross3(normal, up)
        h = V.div3(h, V.norm3(h))
        to_gain = max(V_ORBIT - V.norm3(v), TO_GAIN_MIN)
        vn = v[0] * normal[0] + v[1] * normal[1] + v[2] * normal[2]
        yaw = V.clip(-vn / to_gain, -YAW_MAX, YAW_MAX)
        x = V.comb2(math.cos(th), h, math.sin(th), up)
        x = np.array([x[0] + yaw * normal[0], x[1] + yaw * normal[1], x[2] + yaw * normal[2]])
        return V.frame(x, V.cross3(h, up))
    t_kick, t_kick_end, kick = g[G_T_KICK], g[G_T_KICK_END], g[G_KICK]
    y0 = g[G_Y_PLANE:G_Y_PLANE + 3]
    if t < t_kick:
        return V.frame(up, y0)
    h = V.cross3(up, y0)
    if t < t_kick_end:
        th = math.pi / 2 - kick * (t - t_kick) / (t_kick_end - t_kick)
        return V.frame(V.comb2(math.cos(th), h, math.sin(th), up), y0)
    th_hold = math.pi / 2 - kick
    vrel = np.array([v[0] + OMEGA_E * r[1], v[1] - OMEGA_E * r[0], v[2]])
    s = (vrel[0] * up[0] + vrel[1] * up[1] + vrel[2] * up[2]) / V.norm3(vrel)
    fpa = math.asin(V.clip(s, -1.0, 1.0))
    if fpa > th_hold:
        return V.frame(V.comb2(math.cos(th_hold), h, math.sin(th_hold), up), y0)
    return V.frame(vrel, y0)
