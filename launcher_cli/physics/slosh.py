"""Planar slosh-vehicle dynamics: a rigid body with one equivalent pendulum per tank.

Derivation (replaces the garbled Eqs. 15-16 of the paper)
----------------------------------------------------------
Planar motion in an inertial frame, in orbit or in free flight, where uniform gravity acts
on every mass alike and drops out of the relative motion.  Unit vectors: body axis
``e1 = (cos theta, sin theta)`` (forward) and ``e2 = (-sin theta, cos theta)``; theta and
every angle are counter-clockwise in the pitch plane, i.e. nose up for x forward, z down.

- Non-sloshing body: mass ``m0``, inertia ``I0`` about its own CG ``R``; thrust ``T e1``
  acts through the CG line; the control force ``F_c e2`` acts at ``L_c e1`` from the CG
  (``L_c`` positive forward, so the control moment is ``L_c F_c``); an optional
  disturbance moment ``D``.
- Pendulum i: point mass ``m_i`` on a massless rod of length ``l_i``, hinged at ``R + b_i e1``
  (``b_i`` positive forward of the non-sloshing CG), hanging aft under thrust:
  ``r_i = R + b_i e1 - l_i p_i`` with ``p_i = (cos psi_i, sin psi_i)``,
  ``psi_i = theta + phi_i``, ``phi_i`` the angle from the body axis.  The hinge has a
  viscous moment ``-c_i phi_i'`` on the pendulum (and ``+c_i phi_i'`` on the body);
  the code carries ``c_i / m_i = 2 zeta_i omega_i l_i^2`` so that equation 3, divided by
  ``m_i l_i``, stays regular as a tank empties.

With ``A = a1 e1 + a2 e2`` the CG acceleration,
``r_i'' = A + b_i (theta'' e2 - theta'^2 e1) - l_i (psi_i'' p_i' - psi_i'^2 p_i)``, and
(2-D cross product ``u x v = u_1 v_2 - u_2 v_1``):

1. total force, e1: ``M a1 + sum m_i (l_i psi_i'' sin phi_i - b_i theta'^2
   + l_i psi_i'^2 cos phi_i) = T``;
2. total force, e2: ``M a2 + sum m_i (b_i theta'' - l_i psi_i'' cos phi_i
   + l_i psi_i'^2 sin phi_i) = F_c``;
3. pendulum i, moment about its hinge (massless rod): ``m_i l_i^2 psi_i''
   + m_i l_i (a1 sin phi_i - a2 cos phi_i) - m_i l_i b_i (theta'' cos phi_i
   + theta'^2 sin phi_i) = -c_i phi_i'``;
4. body, moment about its CG (the rod pulls the hinge with ``-m_i r_i''``):
   ``I0 theta'' = L_c F_c + D - sum m_i b_i (e1 x r_i'') + sum c_i phi_i'`` with
   ``e1 x r_i'' = a2 + b_i theta'' - l_i (psi_i'' cos phi_i - psi_i'^2 sin phi_i)``,

where ``M = m0 + sum m_i``.  These are linear in the accelerations
``(a1, a2, theta'', phi_i'')`` and solved at each evaluation; the state is
``(theta, q, phi_1..n, phi_1'..n', [M_c])``: the lateral translation is cyclic and drops out.
Linearised with ``a = T / M`` and no control, one pendulum oscillates at
``omega^2 = (a / l)(1 + m_1/m0 + m_1 b (b - l) / I0)``: ``a / l`` corrected for coupling.

Control: the commanded moment ``M_cmd = -(k_theta theta + k_q q)`` [N m], through an
optional first-order lag ``tau`` (state ``M_c``); the jets give ``F_c = M_c / L_c``.

Pendulum parameters (NASA SP-106, Abramson 1966; Dodge 2000), cylindrical tank of radius
R, liquid depth h, ``xi1 = 1.8412``: ``m1/m_L = 2 tanh(xi1 h/R) / (xi1 (xi1^2 - 1) h/R)``,
``l1 = R / (xi1 tanh(xi1 h/R))``, hinge above the liquid CG
``h/2 - (R/xi1)(cosh(xi1 h/R) - 2)/sinh(xi1 h/R)``; smooth-wall damping (Stephens et al.,
NASA TN D-1367) ``zeta = 0.79 sqrt(nu / (a^0.5 R^1.5)) [1 + 0.318/sinh(1.84 h/R)
(1 + (1 - h/R)/cosh(1.84 h/R))]``.  The hinge damping is ``c = 2 zeta omega m l^2`` with
``omega^2 = a / l``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

__all__ = ["XI1", "PendulumSP106", "pendulum_sp106", "stephens_damping", "SloshParams",
           "rhs", "jacobian", "equilibrium", "closed_loop_eigenvalues", "TankGeometry",
           "SloshVehicle", "slosh_split", "simulate", "coupled_slosh_frequency", "state_size"]

F = NDArray[np.float64]

#: First root of J1'(x) = 0 (SP-106).
XI1 = 1.8412


@dataclass(frozen=True)
class PendulumSP106:
    mass_ratio: float     # m1 / m_L [1]
    length: float         # l1 [m]
    hinge_above_cg: float  # [m] from the liquid CG towards the free surface


def pendulum_sp106(radius: float, depth: float) -> PendulumSP106:
    """First-mode pendulum of a cylindrical tank (SP-106 / Dodge 2000), depth > 0."""
    x = XI1 * depth / radius
    ratio = 2.0 * np.tanh(x) / (XI1 * (XI1**2 - 1.0) * depth / radius)
    length = radius / (XI1 * np.tanh(x))
    hinge = depth / 2.0 - (radius / XI1) * (np.cosh(x) - 2.0) / np.sinh(x)
    return PendulumSP106(float(ratio), float(length), float(hinge))


def stephens_damping(radius: float, depth: float, nu: float, accel: float) -> float:
    """Smooth-wall damping ratio, Stephens et al. NASA TN D-1367 (REFERENCES.md, C-SLOSH)."""
    hr = depth / radius
    return float(0.79 * np.sqrt(nu / (np.sqrt(accel) * radius**1.5)) * (
        1.0 + 0.318 / np.sinh(1.84 * hr) * (1.0 + (1.0 - hr) / np.cosh(1.84 * hr))))


@dataclass(frozen=True)
class SloshParams:
    """Coefficients of the coupled model at one fill state (SI)."""

    m0: float              # non-sloshing mass [kg]
    i0: float              # its inertia about its CG [kg m^2]
    thrust: float          # [N]
    m: F                   # pendulum masses [kg]
    l: F                   # lengths [m]
    b: F                   # hinge positions forward of the non-sloshing CG [m]
    cm: F                  # hinge damping per pendulum mass, c/m = 2 zeta omega l^2 [m^2/s]
    lever: float           # L_c, jet station forward of the CG [m]
    k_theta: float         # [N m / rad]
    k_q: float             # [N m s / rad]
    tau: float = 0.0       # actuator lag [s]; 0 = none
    disturbance: float = 0.0  # [N m]

    @property
    def n(self) -> int:
        return len(self.m)


def state_size(p: SloshParams) -> int:
    return 2 + 2 * p.n + (1 if p.tau > 0 else 0)


def rhs(x: F, p: SloshParams) -> F:
    """Time derivative of ``(theta, q, phi, phi', [M_c])``; complex-safe (complex step)."""
    return rhs_rows(np.asarray(x)[None, :], p)[0]


def rhs_rows(x: F, p: SloshParams) -> F:
    """:func:`rhs` of every row of ``x`` (shape ``(k, state_size(p))``) at once: the same
    arithmetic on each row, the ``k`` linear systems solved by one batched call."""
    n = p.n
    k = x.shape[0]
    q = x[:, 1]
    phi = x[:, 2:2 + n]
    phid = x[:, 2 + n:2 + 2 * n]
    m_cmd = -(p.k_theta * x[:, 0] + p.k_q * q)
    mc = x[:, 2 + 2 * n] if p.tau > 0 else m_cmd
    fc = mc / p.lever
    s, co = np.sin(phi), np.cos(phi)
    psid = q[:, None] + phid
    q2 = (q**2)[:, None]
    mt = p.m0 + np.sum(p.m)
    dt = np.result_type(x, float)
    a = np.zeros((k, 3 + n, 3 + n), dtype=dt)
    r = np.zeros((k, 3 + n), dtype=dt)
    m, l, b = p.m, p.l, p.b
    # unknowns: a1, a2, theta'', phi''_1..n
    a[:, 0, 0] = mt
    a[:, 0, 2] = np.sum(m * l * s, axis=1)
    a[:, 0, 3:] = m * l * s
    r[:, 0] = p.thrust + np.sum(m * (b * q2 - l * psid**2 * co), axis=1)
    a[:, 1, 1] = mt
    a[:, 1, 2] = np.sum(m * (b - l * co), axis=1)
    a[:, 1, 3:] = -m * l * co
    r[:, 1] = fc - np.sum(m * l * psid**2 * s, axis=1)
    a[:, 2, 1] = np.sum(m * b)
    a[:, 2, 2] = p.i0 + np.sum(m * b * (b - l * co), axis=1)
    a[:, 2, 3:] = -m * b * l * co
    r[:, 2] = p.lever * fc + p.disturbance + np.sum(m * p.cm * phid, axis=1) - np.sum(
        m * b * l * psid**2 * s, axis=1)
    # pendulum rows divided by m_i l_i: regular as the liquid (m_i) goes to zero
    idx = np.arange(n)
    a[:, 3 + idx, 0] = s
    a[:, 3 + idx, 1] = -co
    a[:, 3 + idx, 2] = l - b * co
    a[:, 3 + idx, 3 + idx] = l
    r[:, 3:] = -p.cm * phid / l + b * q2 * s
    z = np.linalg.solve(a, r[..., None])[..., 0]
    out = np.empty_like(x, dtype=dt)
    out[:, 0] = q
    out[:, 1] = z[:, 2]
    out[:, 2:2 + n] = phid
    out[:, 2 + n:2 + 2 * n] = z[:, 3:]
    if p.tau > 0:
        out[:, 2 + 2 * n] = (m_cmd - mc) / p.tau
    return out


def jacobian(x: F, p: SloshParams, h: float = 1e-30) -> F:
    """df/dx by complex-step differentiation (exact to round-off; Squire and Trapp 1998):
    the ``len(x)`` perturbed states evaluated as the rows of one :func:`rhs_rows` call."""
    nx = len(x)
    xc = np.tile(np.asarray(x, dtype=complex), (nx, 1))
    xc[np.arange(nx), np.arange(nx)] += 1j * h
    return np.ascontiguousarray((rhs_rows(xc, p).imag / h).T)


def equilibrium(p: SloshParams, x0: F | None = None, tol: float = 1e-12,
                max_iter: int = 30) -> F:
    """Newton on f(x) = 0 from the origin; raises ``ArithmeticError`` when none is found."""
    x = np.zeros(state_size(p)) if x0 is None else np.array(x0, dtype=float)
    for _ in range(max_iter):
        f = rhs(x, p)
        if np.max(np.abs(f)) < tol:
            return x
        jac = jacobian(x, p)
        if not np.all(np.isfinite(jac)) or np.linalg.cond(jac) > 1e14:
            raise ArithmeticError("the Jacobian is singular: no isolated equilibrium "
                                  "(an attitude gain of zero leaves theta free?)")
        x = x - np.linalg.solve(jac, f)
    raise ArithmeticError(f"Newton found no equilibrium in {max_iter} iterations "
                          f"(residual {np.max(np.abs(rhs(x, p))):.3g})")


def closed_loop_eigenvalues(p: SloshParams) -> NDArray[np.complex128]:
    x = equilibrium(p)
    return np.linalg.eigvals(jacobian(x, p)).astype(complex)


def coupled_slosh_frequency(accel: float, m1: float, l1: float, b: float, m0: float,
                            i0: float) -> float:
    """Analytic linear frequency [rad/s] of one undamped pendulum on a free body, no control.

    Derived in the module docstring: ``omega^2 = (a/l)(1 + m1/m0 + m1 b (b - l)/I0)``.
    """
    return float(np.sqrt(accel / l1 * (1.0 + m1 / m0 + m1 * b * (b - l1) / i0)))


@dataclass(frozen=True)
class TankGeometry:
    """Arrays over tanks: cylinder radius, height, bottom (aft) station, liquid data."""

    radius: F
    height: F
    bottom: F            # [m] station, aft end
    density: F
    viscosity: F         # kinematic [m^2/s]
    baffle_zeta: F       # NaN where smooth-wall damping applies


def slosh_split(dry_mass: float, dry_cg: float, dry_inertia: float, t: TankGeometry,
                eps: F, accel: float, eps_floor: float = 0.01,
                pendulum_override: Callable[[int, float], tuple[float, float, float, float]]
                | None = None) -> dict[str, F | float]:
    """Split the liquid of each tank into an SP-106 pendulum and a frozen slug.

    The one place the slosh pendulums are computed (``hopf`` and ``margins`` alike).
    ``dry_*``: the vehicle without its tank liquids (mass [kg], CG station [m], inertia
    about that CG [kg m^2]); ``eps`` fill fractions; ``accel`` the axial acceleration that
    settles the liquid [m/s^2] (thrust less axial drag, over the total mass).  Below
    ``eps_floor`` the pendulum geometry is frozen (l1 -> inf at zero depth) while its mass
    goes to zero with the liquid.  Returns the non-sloshing body (``m0``, CG station ``x0``,
    inertia ``i0`` about it) and per tank the pendulum mass ``m1``, ``length``, hinge station
    ``x_hinge``, damping ratio ``zeta``, with ``accel``, the liquid masses and the total.
    """
    eps = np.asarray(eps, dtype=float)
    depth = eps * t.height
    m_liq = t.density * np.pi * t.radius**2 * depth
    total = dry_mass + float(np.sum(m_liq))
    n = len(eps)
    m1, x_pend, x_hinge, length, zeta = (np.zeros(n) for _ in range(5))
    for i in range(n):
        e = max(eps[i], eps_floor)
        d = e * t.height[i]
        if pendulum_override is not None:
            mass, length[i], x_hinge[i], zeta[i] = pendulum_override(i, eps[i])
            m1[i] = min(mass, m_liq[i])
        else:
            sp = pendulum_sp106(t.radius[i], d)
            m1[i] = sp.mass_ratio * m_liq[i]
            x_cg = t.bottom[i] - 0.5 * d
            x_hinge[i] = x_cg - sp.hinge_above_cg
            length[i] = sp.length
            zeta[i] = (t.baffle_zeta[i] if np.isfinite(t.baffle_zeta[i]) else
                       stephens_damping(t.radius[i], d, t.viscosity[i], accel))
        x_pend[i] = x_hinge[i] + length[i]
    x_liq = t.bottom - 0.5 * depth
    m_fix = m_liq - m1
    with np.errstate(invalid="ignore", divide="ignore"):
        x_fix = np.where(m_fix > 0, (m_liq * x_liq - m1 * x_pend) / np.where(
            m_fix > 0, m_fix, 1.0), x_liq)
    i_fix = m_fix * (3 * t.radius**2 + depth**2) / 12.0
    m0 = dry_mass + float(np.sum(m_fix))
    x0 = (dry_mass * dry_cg + float(np.sum(m_fix * x_fix))) / m0
    i0 = (dry_inertia + dry_mass * (dry_cg - x0) ** 2
          + float(np.sum(i_fix + m_fix * (x_fix - x0) ** 2)))
    return {"m0": m0, "x0": x0, "i0": i0, "m1": m1, "length": length,
            "x_hinge": x_hinge, "zeta": zeta, "accel": accel, "liquid": m_liq,
            "total_mass": total}


@dataclass(frozen=True)
class SloshVehicle:
    """Maps fill fractions epsilon to :class:`SloshParams` (all SI, stations from the nose).

    The dry composite (``dry_mass``, ``dry_cg`` station, ``dry_inertia`` about its CG) plus,
    per tank, the SP-106 pendulum and the fixed part of the liquid (a frozen slug: inertia
    ``m (3R^2 + h^2)/12``).  Below ``eps_floor`` the SP-106 pendulum is singular (l1 -> inf):
    its length, hinge and damping stay at their ``eps_floor`` values while its mass goes to
    zero with the liquid.
    """

    dry_mass: float
    dry_cg: float
    dry_inertia: float
    thrust: float
    jet_station: float
    k_theta: float
    k_q: float
    tau: float
    tanks: TankGeometry
    eps_floor: float = 0.01
    disturbance: float = 0.0
    pendulum_override: Callable[[int, float], tuple[float, float, float, float]] | None = None

    def parts(self, eps: F) -> dict[str, F | float]:
        """Pendulum and fixed-mass data at fill fractions ``eps`` (one per tank)."""
        t = self.tanks
        eps = np.asarray(eps, dtype=float)
        m_liq = t.density * np.pi * t.radius**2 * eps * t.height
        accel = self.thrust / (self.dry_mass + float(np.sum(m_liq)))
        return slosh_split(self.dry_mass, self.dry_cg, self.dry_inertia, t, eps, accel,
                           self.eps_floor, self.pendulum_override)

    def params(self, eps: F) -> SloshParams:
        d = self.parts(eps)
        m1, length, accel = d["m1"], d["length"], float(d["accel"])
        omega = np.sqrt(accel / np.asarray(length))
        cm = 2.0 * np.asarray(d["zeta"]) * omega * np.asarray(length) ** 2
        x0 = float(d["x0"])
        lever = x0 - self.jet_station
        if abs(lever) < 1e-9:
            raise ArithmeticError("the jets are at the CG: no control moment")
        return SloshParams(float(d["m0"]), float(d["i0"]),
                           self.thrust, np.asarray(m1), np.asarray(length),
                           x0 - np.asarray(d["x_hinge"]), cm, lever, self.k_theta, self.k_q,
                           self.tau, self.disturbance)


def simulate(vehicle: SloshVehicle, eps_of_t: Callable[[float], F], t_end: float,
             x0: F, n_out: int = 2000, rtol: float = 1e-9, atol: float = 1e-12,
             max_step: float = np.inf) -> tuple[F, F]:
    """Integrate the nonlinear model with fill levels changing in time (DOP853).

    The parameters follow ``eps_of_t`` quasi-statically: the mass-flow (variable-mass)
    terms of the draining liquid are neglected.
    """
    def f(t: float, x: F) -> F:
        return rhs(x, vehicle.params(eps_of_t(t)))

    t_eval = np.linspace(0.0, t_end, n_out)
    sol = solve_ivp(f, (0.0, t_end), np.asarray(x0, dtype=float), method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=atol, max_step=max_step)
    if not sol.success:
        raise ArithmeticError(f"the drain-out simulation failed at t = {sol.t[-1]:.3f} s: "
                              f"{sol.message}")
    return sol.t, sol.y.T
