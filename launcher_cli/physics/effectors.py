"""Effectors and actuators of the vehicle: the one place their physics is written.

Every analysis (``trajectory``, ``hopf``, ``sdre-fos-sim``, ``margins``, ``filter-opt``) takes
its fin and jet forces, moment arms and actuator dynamics from here.

Sign convention (docs/conventions.md): stations x [m] from the nose tip, positive aft; body
z down; pitch theta positive nose up.  A lateral force ``F`` along +z applied at station
``x`` has the pitch moment about the CG ``M_y = (x - x_cg) F``: a force pushing the tail
down pitches the nose up.  Hence the *arm* of an effector is ``x - x_cg`` (positive aft of
the CG) and positive deflection or throttle means force along +z.

Grid fins: ``count`` fins in a cruciform; in pitch only the pair whose planes lie in the
yaw plane (two fins, ``count / 2``) produce a normal force along z, each
``qbar A C_N_delta delta``, so the pitch force per radian is
``qbar (count / 2) A C_N_delta`` (likewise in yaw with the other pair).

Lateral jets (the paper's Eq. 8 with the jet/main-flow interaction factor k): one jet per
direction and axis gives the lateral force ``T_jet k`` at its station, the pitch (and yaw)
moment ``T_jet k (x_jet - x_cg)`` and the roll moment ``2 T_jet k l_roll``.

Actuators: the fins' actuator is second order with a pure delay,
``delta / delta_c = w_n^2 e^(-s d) / (s^2 + 2 zeta w_n s + w_n^2)``; the jets' valve is a
first-order lag with a delay, ``1 / (tau s + 1) e^(-s d)``.  Where an analysis needs a
first-order stand-in (the 6-DOF trajectory and the Hopf model) the one reduction used is the
lag with the same mean delay (first moment of the impulse response, i.e. the same
low-frequency phase slope): ``tau_eq = 2 zeta / w_n + d`` for the second-order actuator and
``tau_eq = tau + d`` for the first-order one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["SecondOrderActuator", "FirstOrderActuator", "GridFins", "LateralJets"]

F = NDArray[np.float64]


@dataclass(frozen=True)
class SecondOrderActuator:
    """``w_n^2 e^(-s d) / (s^2 + 2 zeta w_n s + w_n^2)``; ``natural_frequency`` None: ideal."""

    natural_frequency: float | None     # w_n [rad/s]
    damping_ratio: float = 0.7          # zeta [1]
    delay: float = 0.0                  # d [s]

    @property
    def equivalent_time_constant(self) -> float:
        """First-order stand-in with the same mean delay: ``2 zeta / w_n + d`` [s]."""
        if self.natural_frequency is None:
            return self.delay
        return 2.0 * self.damping_ratio / self.natural_frequency + self.delay

    def state_space(self) -> tuple[F, F, F, F]:
        """(A, B, C, D) of the lag without its delay; states (position, rate)."""
        if self.natural_frequency is None:
            return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
        w, z = self.natural_frequency, self.damping_ratio
        return (np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]]), np.array([[0.0], [w * w]]),
                np.array([[1.0, 0.0]]), np.zeros((1, 1)))

    def response(self, s: complex | NDArray[np.complex128]) -> NDArray[np.complex128]:
        """Transfer function at complex frequency ``s`` [rad/s], delay included."""
        s = np.asarray(s, dtype=complex)
        lag = 1.0 if self.natural_frequency is None else self.natural_frequency**2 / (
            s * s + 2 * self.damping_ratio * self.natural_frequency * s
            + self.natural_frequency**2)
        return np.asarray(lag * np.exp(-s * self.delay), dtype=complex)


@dataclass(frozen=True)
class FirstOrderActuator:
    """``e^(-s d) / (tau s + 1)``; ``time_constant`` 0: no lag."""

    time_constant: float = 0.0          # tau [s]
    delay: float = 0.0                  # d [s]

    @property
    def equivalent_time_constant(self) -> float:
        """``tau + d`` [s]."""
        return self.time_constant + self.delay

    def state_space(self) -> tuple[F, F, F, F]:
        if self.time_constant <= 0:
            return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
        t = self.time_constant
        return (np.array([[-1.0 / t]]), np.array([[1.0 / t]]), np.array([[1.0]]),
                np.zeros((1, 1)))

    def response(self, s: complex | NDArray[np.complex128]) -> NDArray[np.complex128]:
        s = np.asarray(s, dtype=complex)
        return np.asarray(np.exp(-s * self.delay) / (self.time_constant * s + 1.0),
                          dtype=complex)


@dataclass(frozen=True)
class GridFins:
    """Grid fins; forces per radian of deflection, arms from the CG (module docstring)."""

    station: float                      # x [m]
    count: int                          # fins in the cruciform
    area: float                         # one fin's planform area [m^2]
    normal_force_slope: float           # C_N_delta of one fin on its area [1/rad]
    max_deflection: float               # [rad]
    max_rate: float                     # [rad/s]
    actuator: SecondOrderActuator

    @property
    def pitch_area(self) -> float:
        """``k = (count / 2) A C_N_delta`` [m^2]: pitch force per rad = ``qbar k``."""
        return 0.5 * self.count * self.area * self.normal_force_slope

    def pitch_force_per_rad(self, qbar: float) -> float:
        """Lateral force along +z per radian of pitch deflection [N/rad]."""
        return qbar * self.pitch_area

    def arm(self, x_cg: float) -> float:
        """``x_fin - x_cg`` [m], positive aft of the CG."""
        return self.station - x_cg

    def pitch_moment_per_rad(self, qbar: float, x_cg: float) -> float:
        """Pitch moment about the CG per radian of deflection [N m/rad]."""
        return self.pitch_force_per_rad(qbar) * self.arm(x_cg)


@dataclass(frozen=True)
class LateralJets:
    """Lateral jets (Eq. 8 with the interaction factor k)."""

    station: float                      # x [m]
    thrust: float                       # one jet [N]
    interaction_factor: float           # k [1]
    roll_arm: float                     # [m]
    actuator: FirstOrderActuator

    @property
    def force(self) -> float:
        """Lateral force of one jet at full thrust, ``T k`` [N]."""
        return self.thrust * self.interaction_factor

    @property
    def roll_moment(self) -> float:
        """``2 T k l_roll`` [N m]."""
        return 2.0 * self.thrust * self.interaction_factor * self.roll_arm

    def arm(self, x_cg: float) -> float:
        """``x_jet - x_cg`` [m], positive aft of the CG."""
        return self.station - x_cg

    def pitch_moment(self, x_cg: float) -> float:
        """Pitch moment at full positive throttle [N m]."""
        return self.force * self.arm(x_cg)
