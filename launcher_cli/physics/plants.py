"""Nonlinear plants for the SDRE autopilot: dynamics ``f(x) + B(x) u`` and SDC ``A(x), B(x)``.

Each plant gives the truth dynamics (with its own, possibly scaled, parameters), the
state-dependent coefficient factorisation ``A(x) x + B(x) u = f(x) + B(x) u`` of its
*nominal* model, and a trim point for a commanded angle of attack.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["Plant", "MissileBenchmark", "LauncherPitch", "ActuatedPlant", "MISSILE_CONSTANTS"]

F = NDArray[np.float64]


class Plant(Protocol):
    state_names: list[str]
    input_names: list[str]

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
class LauncherPitch:
    """The launcher's rigid pitch plane at a frozen flight condition (short period).

    States ``(alpha [rad], q [rad/s])``; inputs grid-fin deflection ``delta [rad]`` (positive
    nose up) and, where present, the lateral-jet throttle ``u_jet`` in [-1, 1]:
    ``alpha' = q - (qbar S C_Na sin(alpha) - qbar k_fin delta + F_jet u_jet) / (m V)``,
    ``q' = (qbar S C_Na sin(alpha) l_alpha + qbar k_fin l_fin delta + F_jet l_jet u_jet) / I``
    with ``l_alpha = x_cg - x_cp`` (> 0: aerodynamically unstable), ``l_fin = x_fin - x_cg``,
    ``l_jet = x_cg - x_jet``, ``k_fin = count A_fin C_N_delta``, ``F_jet = T_jet k``.
    """

    qbar: float
    velocity: float
    mass: float
    inertia: float
    s_ref: float
    cn_alpha: float
    l_alpha: float
    k_fin: float
    l_fin: float
    f_jet: float = 0.0
    l_jet: float = 0.0
    aero: float = 1.0

    @property
    def state_names(self) -> list[str]:
        return ["alpha", "q"]

    @property
    def input_names(self) -> list[str]:
        return ["delta", "u_jet"] if self.f_jet > 0 else ["delta"]

    def sdc(self, x: F) -> tuple[F, F]:
        a = x[0]
        sinc = np.sinc(a / np.pi)                    # sin(a)/a, regular at 0
        na = self.qbar * self.s_ref * self.cn_alpha * self.aero
        kf = self.qbar * self.k_fin * self.aero
        am = np.array([[-na * sinc / (self.mass * self.velocity), 1.0],
                       [na * sinc * self.l_alpha / self.inertia, 0.0]])
        cols = [[kf / (self.mass * self.velocity)], [kf * self.l_fin / self.inertia]]
        bm = np.array(cols)
        if self.f_jet > 0:
            bm = np.hstack([bm, [[-self.f_jet / (self.mass * self.velocity)],
                                 [self.f_jet * self.l_jet / self.inertia]]])
        return am, bm

    def f(self, x: F) -> F:
        """Drift from the physical equations (written independently of the SDC)."""
        a, q = x
        n = self.qbar * self.s_ref * self.cn_alpha * self.aero * np.sin(a)
        return np.array([q - n / (self.mass * self.velocity), n * self.l_alpha / self.inertia])

    def b(self, x: F) -> F:
        kf = self.qbar * self.k_fin * self.aero
        cols = [[kf / (self.mass * self.velocity)], [kf * self.l_fin / self.inertia]]
        bm = np.array(cols)
        if self.f_jet > 0:
            bm = np.hstack([bm, [[-self.f_jet / (self.mass * self.velocity)],
                                 [self.f_jet * self.l_jet / self.inertia]]])
        return bm

    def trim(self, alpha: float, x: F) -> tuple[F, F]:
        """Moment balance with the fins alone (jets at zero); q from alpha' = 0."""
        na = self.qbar * self.s_ref * self.cn_alpha * self.aero * np.sin(alpha)
        kf = self.qbar * self.k_fin * self.aero
        delta = -na * self.l_alpha / (kf * self.l_fin)
        q = (na - kf * delta) / (self.mass * self.velocity)
        u = [delta, 0.0] if self.f_jet > 0 else [delta]
        return np.array([alpha, q]), np.array(u)

    def scaled(self, aero: float) -> LauncherPitch:
        return replace(self, aero=self.aero * aero)


@dataclass(frozen=True)
class ActuatedPlant:
    """A plant with a first-order actuator per input appended to its state, for a
    controller that models its actuators: states ``(x, delta)``, input the command,
    ``delta' = (u - delta) / tau``; the SDC ``[[A(x), B(x)], [0, -1/tau]]`` is exact."""

    base: Plant
    tau: F

    @property
    def state_names(self) -> list[str]:
        return list(self.base.state_names) + [f"{u}_actual" for u in self.base.input_names]

    @property
    def input_names(self) -> list[str]:
        return list(self.base.input_names)

    def _split(self, x: F) -> tuple[F, F]:
        n = len(self.base.state_names)
        return x[:n], x[n:]

    def f(self, x: F) -> F:
        xb, d = self._split(x)
        return np.concatenate([self.base.f(xb) + self.base.b(xb) @ d, -d / self.tau])

    def b(self, x: F) -> F:
        n, m = len(self.base.state_names), len(self.tau)
        return np.vstack([np.zeros((n, m)), np.diag(1.0 / self.tau)])

    def sdc(self, x: F) -> tuple[F, F]:
        xb, _ = self._split(x)
        a, b = self.base.sdc(xb)
        n, m = a.shape[0], len(self.tau)
        am = np.zeros((n + m, n + m))
        am[:n, :n] = a
        am[:n, n:] = b
        am[n:, n:] = -np.diag(1.0 / self.tau)
        return am, self.b(x)

    def trim(self, alpha: float, x: F) -> tuple[F, F]:
        xb, _ = self._split(x)
        xr, ur = self.base.trim(alpha, xb)
        return np.concatenate([xr, ur]), ur

    def scaled(self, aero: float) -> ActuatedPlant:
        return ActuatedPlant(self.base.scaled(aero), self.tau)
