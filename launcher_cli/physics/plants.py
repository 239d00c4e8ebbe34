"""Nonlinear plants for the SDRE autopilot: dynamics ``f(x) + B(x) u`` and SDC ``A(x), B(x)``.

Each plant gives the truth dynamics (with its own, possibly scaled, parameters), the
state-dependent coefficient factorisation ``A(x) x + B(x) u = f(x) + B(x) u`` of its
*nominal* model, and a trim point for a commanded angle of attack.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from launcher_cli.physics.pitch_loop import FlightPoint

__all__ = ["Plant", "MissileBenchmark", "LauncherRigid", "ActuatedPlant", "MISSILE_CONSTANTS"]

F = NDArray[np.float64]


class Plant(Protocol):
    @property
    def state_names(self) -> Sequence[str]: ...

    @property
    def input_names(self) -> Sequence[str]: ...

    def f(self, x: F) -> F: ...            # drift f(x)
    def b(self, x: F) -> F: ...            # input matrix B(x), (n, m)
    def sdc(self, x: F) -> tuple[F, F]: ...  # (A(x), B(x))
    def trim(self, alpha: float, x: F) -> tuple[F, F]: ...  # (x_ref, u_ref)
    def scaled(self, aero: float) -> Plant: ...


#: Mracek and Cloutier (1997) / Reichert (1992) benchmark constants, SI, per radian
#: (REFERENCES.md, D-SDRE).
MISSILE_CONSTANTS = dict(P0=46601.85, S=0.040877, m=204.023, vs=315.89, d=0.2286,
                         Iy=247.44, an=19.373, bn=-31.023, cn=-9.717, dn=-1.948,
                         am=40.440, bm=-64.015, cm=2.922, dm=-11.803, Ca=-0.3)


@dataclass(frozen=True)
class MissileBenchmark:
    """The paper's example (our reading: the Mracek-Cloutier pitch-plane benchmark).

    States ``(alpha [rad], q [rad/s], M [1], gamma [rad])``, input fin deflection
    ``delta [rad]``:

    - ``alpha' = K_a M C_n cos(alpha) + q``
    - ``q' = K_q M^2 C_m``
    - ``M' = K_a M^2 (C_a cos(alpha) + C_n sin(alpha))`` (axial and normal force along the
      velocity, ``K_a = 0.7 P0 S / (m v_s)``)
    - ``gamma' = -K_a M C_n cos(alpha)`` (``theta = alpha + gamma``, ``theta' = q``)

    with ``C_n = a_n a^3 + b_n a|a| + c_n (2 - M/3) a + d_n delta`` and
    ``C_m = a_m a^3 + b_m a|a| + c_m (-7 + 8M/3) a + d_m delta``.  Gravity is neglected over
    the few seconds of the benchmark (as in the two-state original), so f(0) = 0.
    ``aero`` scales every aerodynamic coefficient of the truth plant (the paper's Fig. 9).
    """

    aero: float = 1.0
    state_names: tuple[str, ...] = ("alpha", "q", "mach", "gamma")
    input_names: tuple[str, ...] = ("delta",)
    #: parameters of the SDC, not states to regulate: the alpha and q rows of A(x) have no
    #: Mach or gamma column, so the (alpha, q) model alone is the Riccati model of tracking
    scheduling_states: tuple[str, ...] = ("mach", "gamma")

    def _k(self) -> dict[str, float]:
        c = dict(MISSILE_CONSTANTS)
        for key in ("an", "bn", "cn", "dn", "am", "bm", "cm", "dm", "Ca"):
            c[key] *= self.aero
        c["Ka"] = 0.7 * c["P0"] * c["S"] / (c["m"] * c["vs"])
        c["Kq"] = 0.7 * c["P0"] * c["S"] * c["d"] / c["Iy"]
        return c

    def _cn0(self, k: dict[str, float], a: float, mach: float) -> tuple[float, float]:
        """(C_n without delta) / alpha and (C_m without delta) / alpha."""
        cn = k["an"] * a * a + k["bn"] * abs(a) + k["cn"] * (2 - mach / 3)
        cm = k["am"] * a * a + k["bm"] * abs(a) + k["cm"] * (-7 + 8 * mach / 3)
        return cn, cm

    def sdc(self, x: F) -> tuple[F, F]:
        """One valid SDC split (REFERENCES.md, D-SDRE), extended to Mach and gamma."""
        k = self._k()
        a, _, mach, _ = x
        cn_a, cm_a = self._cn0(k, a, mach)
        ka, kq = k["Ka"], k["Kq"]
        am = np.zeros((4, 4))
        am[0, 0] = ka * mach * np.cos(a) * cn_a
        am[0, 1] = 1.0
        am[1, 0] = kq * mach**2 * cm_a
        am[2, 2] = ka * mach * (k["Ca"] * np.cos(a) + cn_a * a * np.sin(a))
        am[3, 0] = -am[0, 0]
        bm = np.array([[ka * mach * np.cos(a) * k["dn"]], [kq * mach**2 * k["dm"]],
                       [ka * mach**2 * k["dn"] * np.sin(a)], [-ka * mach * np.cos(a) * k["dn"]]])
        return am, bm

    def f(self, x: F) -> F:
        """Drift from the physical equations (written independently of the SDC)."""
        k = self._k()
        a, q, mach, _ = x
        cn = k["an"] * a**3 + k["bn"] * a * abs(a) + k["cn"] * (2 - mach / 3) * a
        cm = k["am"] * a**3 + k["bm"] * a * abs(a) + k["cm"] * (-7 + 8 * mach / 3) * a
        return np.array([k["Ka"] * mach * cn * np.cos(a) + q, k["Kq"] * mach**2 * cm,
                         k["Ka"] * mach**2 * (k["Ca"] * np.cos(a) + cn * np.sin(a)),
                         -k["Ka"] * mach * cn * np.cos(a)])

    def b(self, x: F) -> F:
        k = self._k()
        a, _, mach, _ = x
        return np.array([[k["Ka"] * mach * k["dn"] * np.cos(a)], [k["Kq"] * mach**2 * k["dm"]],
                         [k["Ka"] * mach**2 * k["dn"] * np.sin(a)],
                         [-k["Ka"] * mach * k["dn"] * np.cos(a)]])

    def trim(self, alpha: float, x: F) -> tuple[F, F]:
        """Trim at the commanded alpha and the current Mach: q' = 0 and alpha' = 0 give
        delta and q; Mach and gamma are scheduling states (their error is zero)."""
        k = self._k()
        mach = x[2]
        cn_a, cm_a = self._cn0(k, alpha, mach)
        delta = -cm_a * alpha / k["dm"]
        cn = cn_a * alpha + k["dn"] * delta
        q = -k["Ka"] * mach * cn * np.cos(alpha)
        return np.array([alpha, q, mach, x[3]]), np.array([delta])

    def scaled(self, aero: float) -> MissileBenchmark:
        return replace(self, aero=self.aero * aero)


@dataclass(frozen=True)
class LauncherRigid:
    """The launcher's rigid pitch plane with lateral drift at a frozen flight point: the
    nonlinear form of :func:`launcher_cli.physics.pitch_loop.rigid_plant` (drift on).

    States ``(theta [rad], drift_velocity z' [m/s], q [rad/s])``, input the fin deflection
    ``delta [rad]`` (force along +z positive).  With ``alpha = theta + z'/V`` (no wind,
    docs/conventions.md), ``N = qbar S C_N_alpha sin(alpha)``, ``f = qbar k_fin``:

    - ``theta' = q``
    - ``M z'' = -(T - D_A) sin(theta) - N + f delta``
    - ``I q' = N (x_cg - x_cp) + (x_e - x_cg) f delta``

    whose linearisation at the origin is ``rigid_plant(fp, drift=True)`` exactly.  ``aero``
    scales every aerodynamic force of the truth plant (N, the fins' force and D_A).
    """

    velocity: float
    thrust: float
    axial_force: float
    mass: float
    inertia: float
    normal_force_slope: float      # qbar S C_N_alpha [N/rad]
    l_alpha: float                 # x_cg - x_cp [m]
    fin_force: float               # lateral force per rad, effectiveness included [N/rad]
    l_fin: float                   # x_e - x_cg [m]
    aero: float = 1.0
    state_names: tuple[str, ...] = ("theta", "drift_velocity", "q")
    input_names: tuple[str, ...] = ("delta",)

    @staticmethod
    def from_flight_point(fp: FlightPoint) -> LauncherRigid:
        if fp.effector != "fins":
            raise ValueError(f"the flight point at t = {fp.time} s flies on the jets: the "
                             "SDRE launcher plant is the fin phase")
        return LauncherRigid(fp.velocity, fp.thrust, fp.axial_force, fp.mass,
                             fp.pitch_inertia, fp.normal_force_slope, fp.cg - fp.cp_station,
                             fp.effector_force * fp.effectiveness, fp.effector_station - fp.cg)

    def _alpha(self, x: F) -> float:
        return float(x[0] + x[1] / self.velocity)

    def sdc(self, x: F) -> tuple[F, F]:
        """``sin(alpha) = sinc(alpha) (theta + z'/V)``, ``sin(theta) = sinc(theta) theta``."""
        na = self.normal_force_slope * self.aero * np.sinc(self._alpha(x) / np.pi)
        tx = (self.thrust - self.axial_force * self.aero) * np.sinc(x[0] / np.pi)
        m, i, v = self.mass, self.inertia, self.velocity
        am = np.array([[0.0, 0.0, 1.0],
                       [(-tx - na) / m, -na / (v * m), 0.0],
                       [na * self.l_alpha / i, na * self.l_alpha / (v * i), 0.0]])
        return am, self.b(x)

    def f(self, x: F) -> F:
        """Drift from the physical equations (written independently of the SDC)."""
        n = self.normal_force_slope * self.aero * np.sin(self._alpha(x))
        tl = (self.thrust - self.axial_force * self.aero) * np.sin(x[0])
        return np.array([x[2], (-tl - n) / self.mass, n * self.l_alpha / self.inertia])

    def b(self, x: F) -> F:
        f = self.fin_force * self.aero
        return np.array([[0.0], [f / self.mass], [f * self.l_fin / self.inertia]])

    def trim(self, theta: float, x: F) -> tuple[F, F]:
        """Attitude held (q = 0) with no lateral acceleration: from the moment balance
        ``f delta = -N l_alpha / l_fin``, so ``N (1 + l_alpha / l_fin) = -(T - D_A)
        sin(theta)`` gives alpha, then ``z' = V (alpha - theta)``."""
        na = self.normal_force_slope * self.aero
        tl = (self.thrust - self.axial_force * self.aero) * np.sin(theta)
        s = -tl / (na * (1.0 + self.l_alpha / self.l_fin))
        if abs(s) >= 1.0:
            raise ArithmeticError(f"no trim at theta = {theta} rad: the normal force cannot "
                                  "balance the thrust's lateral component")
        alpha = float(np.arcsin(s))
        delta = -na * np.sin(alpha) * self.l_alpha / (self.l_fin * self.fin_force * self.aero)
        return np.array([theta, self.velocity * (alpha - theta), 0.0]), np.array([delta])

    def scaled(self, aero: float) -> LauncherRigid:
        return replace(self, aero=self.aero * aero)


@dataclass(frozen=True)
class ActuatedPlant:
    """A plant with the truth's second-order actuator per input appended to its state, for
    a controller that models its actuators: states ``(x, delta_1..m, rate_1..m)``, input the
    command, ``delta' = rate``, ``rate' = w_n^2 (u - delta) - 2 zeta w_n rate``.  The SDC
    ``[[A(x), B(x), 0], [0, 0, I], [0, -w_n^2 I, -2 zeta w_n I]]`` is exact, and the state
    order is the simulator's truth state (position, then rate), so FOS estimates both."""

    base: Plant
    wn: F
    zeta: F

    @property
    def state_names(self) -> list[str]:
        u = list(self.base.input_names)
        return list(self.base.state_names) + [f"{v}_actual" for v in u] + \
            [f"{v}_rate" for v in u]

    @property
    def input_names(self) -> list[str]:
        return list(self.base.input_names)

    @property
    def scheduling_states(self) -> tuple[str, ...]:
        return tuple(getattr(self.base, "scheduling_states", ()))

    def _split(self, x: F) -> tuple[F, F, F]:
        n, m = len(self.base.state_names), len(self.wn)
        return x[:n], x[n:n + m], x[n + m:]

    def f(self, x: F) -> F:
        xb, d, w = self._split(x)
        return np.concatenate([self.base.f(xb) + self.base.b(xb) @ d, w,
                               -self.wn**2 * d - 2 * self.zeta * self.wn * w])

    def b(self, x: F) -> F:
        n, m = len(self.base.state_names), len(self.wn)
        return np.vstack([np.zeros((n + m, m)), np.diag(self.wn**2)])

    def sdc(self, x: F) -> tuple[F, F]:
        xb, _, _ = self._split(x)
        a, b = self.base.sdc(xb)
        n, m = a.shape[0], len(self.wn)
        am = np.zeros((n + 2 * m, n + 2 * m))
        am[:n, :n] = a
        am[:n, n:n + m] = b
        am[n:n + m, n + m:] = np.eye(m)
        am[n + m:, n:n + m] = -np.diag(self.wn**2)
        am[n + m:, n + m:] = -np.diag(2 * self.zeta * self.wn)
        return am, self.b(x)

    def trim(self, alpha: float, x: F) -> tuple[F, F]:
        xb, _, _ = self._split(x)
        xr, ur = self.base.trim(alpha, xb)
        return np.concatenate([xr, ur, np.zeros(len(ur))]), ur

    def scaled(self, aero: float) -> ActuatedPlant:
        return ActuatedPlant(self.base.scaled(aero), self.wn, self.zeta)
