"""The linear pitch loop of the vehicle at a frozen flight point.

One linear model serves ``margins`` and ``filter-opt``: rigid body with lateral drift,
bending modes, slosh pendulums, effector, actuator, sensors, the flight computer's filters
and gains, and the loop's pure delay.

Conventions (docs/conventions.md): stations x [m] from the nose tip, positive aft; z down;
theta nose up.  The reference flight is along the nominal velocity at speed V; z is the
lateral (+z, down) displacement of the non-sloshing body's CG from it, so the angle of
attack is ``alpha = theta + z'/V`` (no wind).  A force F along +z at station x gives the
pitch moment ``(x - x0) F`` about the body CG x0 (see :mod:`launcher_cli.physics.effectors`).

Equations (linearised, planar; derived by Newton-Euler like the slosh model of
:mod:`launcher_cli.physics.slosh`, whose body-frame equations these reproduce when qbar = 0).
Generalised coordinates: z, theta, pendulum angles phi_i (from the body axis, nose-up sense),
bending coordinates eta_j.  With the axial acceleration ``a = (T - D_A)/M``
(thrust less axial aerodynamic force, over the total mass), pendulum i (mass m_i, length l_i,
hinge a distance b_i forward of the body CG, ``c_i/(m_i l_i) = 2 zeta_i w_i l_i``,
``w_i^2 = a / l_i``) at lateral position ``z - b_i theta + l_i (theta + phi_i)``:

- lateral:  ``M z'' + sum m_i ((l_i - b_i) theta'' + l_i phi_i'') = -(T - D_A) theta
  - N_a alpha + f``
- body:     ``I0 theta'' - sum m_i b_i (z'' + (l_i - b_i) theta'' + l_i phi_i'')
  = N_a (x0 - x_cp) alpha + (x_e - x0) f + sum (m_i a b_i theta + c_i phi_i')``
- pendulum: ``z'' + (l_i - b_i) theta'' + l_i phi_i'' = -a (theta + phi_i)
  - c_i/(m_i l_i) phi_i'``
- bending:  ``eta_j'' + 2 zeta_j w_j eta_j' + w_j^2 eta_j
  = (Z_j(x_e) f - Z_j(x_cp) N_a alpha) / M_j``

with ``N_a = qbar S C_N_alpha`` and ``f`` the effector's lateral force at station x_e.  The
mode shapes Z_j are the free-free modes of the whole vehicle (liquids frozen), orthogonal to
the rigid modes, so bending couples to the rigid body only through the forces, including
the three "model terms" below (each with a switch on the flight point).  z itself is
cyclic (only z' and z'' appear), so the states are ``(z', theta, phi_i, eta_j, theta',
phi_i', eta_j')``.  With no drift, no slosh and no bending the model is
``theta/delta = mu_c / (s^2 - mu_alpha)``.

Model terms (derived in the frame above; a force F_z at station x enters the lateral row
as F_z, the body row as ``(x - x0) F_z`` and mode j as ``Z_j(x) F_z / M_j``, the
generalised force of a point load on the normalised shape):

- ``thrust_follower``: a solid motor's (or the engine's) thrust acts along the local axis
  of the structure at the nozzle station x_n.  Bending rotates that axis by
  ``sum_k Z_k'(x_n) eta_k`` (nose-up), so the thrust T, pointing forward, gains the lateral
  component ``F_z = -T sum_k Z_k'(x_n) eta_k`` (the rigid part of the same tilt is the
  ``-(T - D_A) theta`` of the lateral equation).  Mode j: ``eta_j'' + ... = ... -
  (T / M_j) Z_j(x_n) sum_k Z_k'(x_n) eta_k``; for one mode on a body that does not move
  the frequency becomes ``w^2 + T Z(x_n) Z'(x_n) / M``.  In the fin phase T is the
  stage's thrust.  Neglected: the axial inertia loads on the deformed beam (the geometric
  stiffness of the acceleration field), which partly offset the follower force in a
  beam model with the thrust distributed as inertia.
- ``bending_aerodynamics``: bending adds the local angle of attack
  ``d alpha(x) = sum_k (Z_k'(x) eta_k + Z_k(x) eta_k' / V)`` (rotation and plunge).  The
  body's normal-force slope N_alpha is lumped at its centre of pressure and the grid fins'
  force per rad at the fin station (the fin's incidence is measured from its root, which
  rotates and plunges with the structure): ``F_z = -N d alpha(x)`` at each.  A stiffness
  ``N Z_j(x) Z_k'(x) / M_j`` and a damping ``N Z_j(x) Z_k(x) / (V M_j)``.
- ``slosh_bending``: the hinge of pendulum i rides on the structure, so the pendulum's
  equation gains ``Z_j(x_h) eta_j''``, and the pendulum's reaction at the hinge, less that
  of the same mass frozen there (which the whole-vehicle mode already carries), is
  ``-m_i l_i (theta'' + phi_i'')``, acting on mode j through ``Z_j(x_h)``.

Sensors: the IMU reads ``theta + sum Z_j'(x_imu) eta_j`` (with x aft and Z along +z a
positive slope is a nose-up local rotation), the rate gyro ``theta' + sum Z_j'(x_g) eta_j'``,
each through a first-order lag where a bandwidth is given, then an anti-alias filter (a
second-order Butterworth, ``FlightPoint.imu_anti_alias`` / ``gyro_anti_alias``; in the
sampled loop it is part of the continuous plant, before the sampler).  A sensor may be a
blend of units: each unit's slope of each mode is kept (``Mode.imu_slopes``) and the blend
``sum_u w_u Z_j'(x_u)`` (``Mode.imu_slope``) is formed here, after each unit's slope is
dispersed on its own (:func:`disperse`, ``sensor_slope[unit,mode]``).

Sampling (:func:`discrete_loop`): the whole continuous plant (actuator, vehicle with every
mode, sensors and anti-alias filters) is discretised exactly by the zero-order hold, so a
mode above the Nyquist frequency appears at its alias ``|w - 2 pi k / T|`` as the sampled
flight computer sees it; the filters are realised by the prewarped bilinear transform as
flight code runs them.

Flight computer: ``u = -(K_a F_att(s) theta_m + K_r F_rate(s) q_m)``, F the products of
the Eq. 20 second-order sections normalised to unit DC gain.  The loop is broken at the
actuator command: ``L(s) = (K_a F_att theta_m + K_r F_rate q_m) / u_c`` in the
negative-feedback convention (closed loop ``1/(1 + L)``), and every pure delay of the loop
(actuator, computation, half a sample of the zero-order hold) is carried as one delay.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

__all__ = ["Pendulum", "Mode", "FlightPoint", "Section", "Autopilot", "LinearSystem",
           "rigid_plant", "plant", "filter_system", "loop", "discrete_loop", "series", "disperse",
           "sections_response", "open_plant", "controller", "discrete_controller", "unit_key",
           "effector_key",
           "member_keys", "dispersion_arrays", "PlantStack", "open_plants"]

F = NDArray[np.float64]


@dataclass(frozen=True)
class Pendulum:
    """An equivalent slosh pendulum at the current fill (SI, stations from the nose)."""

    name: str
    mass: float           # m_i [kg]
    length: float         # l_i [m]
    hinge_station: float  # [m]
    damping_ratio: float  # zeta_i [1]


@dataclass(frozen=True)
class Mode:
    """A free-free bending mode: its data where forces act and where sensors read.

    A sensor is one unit or a blend of units (``imu_weights``, ``gyro_weights``: the flight
    software's blending weights, summing to 1); each unit's slope of this mode is kept
    (``imu_slopes``, ``gyro_slopes``, one per unit, in the order of
    :attr:`FlightPoint.imu_units` / ``gyro_units``) so that a dispersion perturbs each unit's
    slope on its own and the blend is formed inside the loop (:attr:`imu_slope`).  A single
    float for a slope means one unit of weight 1.
    """

    name: str
    omega: float                 # [rad/s]
    damping_ratio: float         # [1]
    generalized_mass: float      # [kg] of the normalised shape
    effector_displacement: float  # Z(x_e) [1]
    cp_displacement: float       # Z(x_cp) [1]
    imu_slopes: tuple[float, ...]   # Z'(x_u) of each IMU unit [1/m]
    gyro_slopes: tuple[float, ...]  # Z'(x_u) of each rate-gyro unit [1/m]
    imu_weights: tuple[float, ...] = (1.0,)   # blending weight of each IMU unit [1]
    gyro_weights: tuple[float, ...] = (1.0,)  # of each rate-gyro unit [1]
    effector_slope: float = 0.0  # Z'(x_e) [1/m]
    cp_slope: float = 0.0        # Z'(x_cp) [1/m]
    nozzle_displacement: float = 0.0  # Z(x_n) at the thrust's point of action [1]
    nozzle_slope: float = 0.0    # Z'(x_n) [1/m]
    hinge_displacements: tuple[float, ...] = ()  # Z(x_h) at each pendulum's hinge [1]

    def __post_init__(self) -> None:
        for key in ("imu_slopes", "gyro_slopes", "imu_weights", "gyro_weights",
                    "hinge_displacements"):
            v = getattr(self, key)
            object.__setattr__(self, key, tuple(float(x) for x in np.atleast_1d(v)))
        for ch in ("imu", "gyro"):
            if len(getattr(self, f"{ch}_slopes")) != len(getattr(self, f"{ch}_weights")):
                raise ValueError(f"mode {self.name}: {ch}_slopes and {ch}_weights differ in "
                                 "length (one slope per sensor unit)")

    @property
    def imu_slope(self) -> float:
        """The blended IMU slope ``sum_u w_u Z'(x_u)`` [1/m]."""
        return float(np.dot(self.imu_weights, self.imu_slopes))

    @property
    def gyro_slope(self) -> float:
        """The blended rate-gyro slope ``sum_u w_u Z'(x_u)`` [1/m]."""
        return float(np.dot(self.gyro_weights, self.gyro_slopes))


@dataclass(frozen=True)
class FlightPoint:
    """The vehicle frozen at one flight time: everything the linear loop needs, in SI.

    ``mass``, ``cg``, ``pitch_inertia``: the whole vehicle with the liquids frozen; the
    non-sloshing body (``body_*``) is what remains when the pendulum masses are taken out.
    ``effector``: ``"fins"`` (input: deflection command [rad]) or ``"jets"`` (input:
    commanded pitch moment [N m], allocated to the jets with the nominal arm).
    """

    time: float                  # [s]
    velocity: float              # air-relative speed [m/s]
    dynamic_pressure: float      # [Pa]
    mach: float                  # [1]
    thrust: float                # [N]
    axial_force: float           # D_A = qbar S C_A [N]
    mass: float                  # [kg]
    cg: float                    # [m]
    pitch_inertia: float         # [kg m^2]
    body_mass: float             # [kg]
    body_cg: float               # [m]
    body_inertia: float          # [kg m^2]
    normal_force_slope: float    # N_alpha = qbar S C_N_alpha [N/rad]
    cp_station: float            # [m]
    effector: str                # "fins" or "jets"
    effector_station: float      # [m]
    effector_force: float        # fins: lateral force per rad [N/rad]; jets: T k [N]
    actuator_kind: str           # "second" (w_n, zeta) or "first" (tau)
    actuator_frequency: float | None  # [rad/s]; None: ideal
    actuator_damping: float      # [1]
    actuator_time_constants: tuple[float, ...]   # first-order lags in series [s]
    actuator_delay: float        # [s]
    imu_station: float           # [m]
    gyro_station: float          # [m]
    imu_bandwidth: float | None  # [rad/s]
    gyro_bandwidth: float | None  # [rad/s]
    pendulums: tuple[Pendulum, ...] = ()
    modes: tuple[Mode, ...] = ()
    phase: str = ""              # "fins", "jets", "upper_module": which law flies
    effectiveness: float = 1.0   # delivered / nominal effector force (a dispersion) [1]
    imu_units: tuple[str, ...] = ("imu",)         # names of the IMU's units (Mode.imu_slopes)
    gyro_units: tuple[str, ...] = ("rate_gyro",)  # of the rate gyro's units
    imu_anti_alias: float | None = None   # anti-alias cut-off [rad/s]; None: no filter
    gyro_anti_alias: float | None = None  # [rad/s]
    nozzle_station: float | None = None   # x_n where the thrust acts [m]; None: no follower
    thrust_follower: bool = True       # the thrust tilted by the nozzle's slope on the modes
    bending_aerodynamics: bool = True  # the local angle of attack bending adds
    slosh_bending: bool = True         # the pendulums' hinge reactions on the modes

    @property
    def accel(self) -> float:
        """Axial acceleration ``(T - D_A) / M`` [m/s^2]."""
        return (self.thrust - self.axial_force) / self.mass

    @property
    def mu_alpha(self) -> float:
        """``N_alpha (x_cg - x_cp) / I`` [s^-2] of the rigid vehicle (> 0: unstable)."""
        return self.normal_force_slope * (self.cg - self.cp_station) / self.pitch_inertia

    @property
    def mu_c(self) -> float:
        """Pitch acceleration per unit actuator input [s^-2 per rad, or per N m]."""
        if self.effector == "fins":
            return self.effector_force * (self.effector_station - self.cg) / self.pitch_inertia
        return 1.0 / self.pitch_inertia


@dataclass(frozen=True)
class Section:
    """Eq. 20 second-order section, unit DC gain."""

    wn: float
    zeta_n: float
    wd: float
    zeta_d: float


@dataclass(frozen=True)
class Autopilot:
    """The flight computer at one flight time."""

    attitude_gain: float         # K_a [rad/rad] (fins) or [N m/rad] (jets)
    rate_gain: float             # K_r [s] or [N m s/rad]
    attitude_filter: tuple[Section, ...] = ()
    rate_filter: tuple[Section, ...] = ()
    sample_rate: float = 0.0     # [Hz]; 0: continuous computer
    computation_delay: float = 0.0  # [s]
    integral_gain: float = 0.0   # K_i [1/s] on the filtered attitude (PI), 0: PD


@dataclass
class LinearSystem:
    """State space with named states, inputs and outputs, and a pure delay [s]."""

    A: F
    B: F
    C: F
    D: F
    states: list[str]
    inputs: list[str]
    outputs: list[str]
    delay: float = 0.0
    dt: float = 0.0              # 0: continuous; > 0: discrete, sample time [s]
    info: dict[str, float] = field(default_factory=dict)

    def to_control(self):
        """A python-control ``StateSpace`` (named signals); the delay is not included."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, self.dt if self.dt else 0,
                          states=list(self.states), inputs=list(self.inputs),
                          outputs=list(self.outputs))

    def response(self, omega: F) -> NDArray[np.complex128]:
        """Frequency response of output 0 to input 0 at ``omega`` [rad/s], delay included."""
        omega = np.asarray(omega, dtype=float)
        if not self.dt:
            from launcher_cli.physics.margins import frequency_response

            return np.asarray(frequency_response(self.A, self.B[:, :1], self.C[:1], self.D[:1, :1],
                                                 omega, self.delay), dtype=complex)
        s = np.exp(1j * omega * self.dt)
        n = self.A.shape[0]
        out = np.empty(omega.shape, dtype=complex)
        eye = np.eye(n)
        for k, sk in np.ndenumerate(s):
            out[k] = (self.C[0] @ np.linalg.solve(sk * eye - self.A, self.B[:, 0])
                      + self.D[0, 0]) if n else self.D[0, 0]
        return out * np.exp(-1j * omega * self.delay)


def series(first: LinearSystem, second: LinearSystem) -> LinearSystem:
    """``second`` after ``first`` (outputs of first feed inputs of second, in order)."""
    a1, b1, c1, d1 = first.A, first.B, first.C, first.D
    a2, b2, c2, d2 = second.A, second.B, second.C, second.D
    n1, n2 = a1.shape[0], a2.shape[0]
    a = np.zeros((n1 + n2, n1 + n2))
    a[:n1, :n1] = a1
    a[n1:, n1:] = a2
    a[n1:, :n1] = b2 @ c1
    b = np.vstack([b1, b2 @ d1])
    c = np.hstack([d2 @ c1, c2])
    d = d2 @ d1
    return LinearSystem(a, b, c, d, first.states + second.states, first.inputs,
                        second.outputs, first.delay + second.delay, first.dt,
                        {**first.info, **second.info})


def _sos(sections: tuple[Section, ...], name: str, signal: str) -> LinearSystem:
    """Unit-DC-gain second-order sections in series, controllable canonical form each."""
    sys = LinearSystem(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)),
                       [], [signal], [f"{signal}_filtered"])
    for k, s in enumerate(sections):
        g = s.wd**2 / s.wn**2
        # (b2 s^2 + b1 s + b0)/(s^2 + a1 s + a0) with b = g (1, 2 zn wn, wn^2)
        a1, a0 = 2 * s.zeta_d * s.wd, s.wd**2
        b2, b1, b0 = g, g * 2 * s.zeta_n * s.wn, g * s.wn**2
        sec = LinearSystem(np.array([[0.0, 1.0], [-a0, -a1]]), np.array([[0.0], [1.0]]),
                           np.array([[b0 - b2 * a0, b1 - b2 * a1]]), np.array([[b2]]),
                           [f"{name}_{k}_x1", f"{name}_{k}_x2"], [signal],
                           [f"{signal}_filtered"])
        sys = series(sys, sec)
    return sys


def sections_response(sections: tuple[Section, ...], omega: F) -> NDArray[np.complex128]:
    """Frequency response of a filter (product of unit-DC sections) at ``omega`` [rad/s]."""
    s = 1j * np.asarray(omega, dtype=float)
    out = np.ones(s.shape, dtype=complex)
    for sec in sections:
        out *= (sec.wd**2 / sec.wn**2) * (s * s + 2 * sec.zeta_n * sec.wn * s + sec.wn**2) / (
            s * s + 2 * sec.zeta_d * sec.wd * s + sec.wd**2)
    return out


def filter_system(sections: tuple[Section, ...], name: str, signal: str) -> LinearSystem:
    """State space of a filter; public for the filter design."""
    return _sos(sections, name, signal)


def _actuator(fp: FlightPoint) -> LinearSystem:
    if fp.effector == "fins":
        name_in, name_out = "delta_cmd", "delta"
    else:
        name_in, name_out = "moment_cmd", "moment"
    sys = LinearSystem(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)),
                       [], [name_in], [name_out], fp.actuator_delay)
    if fp.actuator_kind == "second" and fp.actuator_frequency is not None:
        w, z = fp.actuator_frequency, fp.actuator_damping
        sys = series(sys, LinearSystem(np.array([[0.0, 1.0], [-w * w, -2 * z * w]]),
                                       np.array([[0.0], [w * w]]), np.array([[1.0, 0.0]]),
                                       np.zeros((1, 1)), ["actuator", "actuator_rate"],
                                       [name_in], [name_out]))
    for k, tau in enumerate(fp.actuator_time_constants):
        if tau > 0:
            sys = series(sys, LinearSystem(np.array([[-1.0 / tau]]), np.array([[1.0 / tau]]),
                                           np.array([[1.0]]), np.zeros((1, 1)),
                                           [f"actuator_lag_{k}"], [name_in], [name_out]))
    return sys


def plant(fp: FlightPoint, drift: bool = True) -> LinearSystem:
    """Vehicle from the effector input to the sensed (theta_m, q_m), no actuator/sensor lag.

    Input: the deflection [rad] (fins) or the commanded moment [N m] (jets: the force
    ``moment / (x_e - x0)`` at the jet station, the allocation with the arm from the
    non-sloshing CG as in ``hopf``), times ``effectiveness``.  ``drift=False`` drops the
    lateral drift (z' = 0).
    """
    pend, modes = fp.pendulums, fp.modes
    npd, nm = len(pend), len(modes)
    a = fp.accel
    x0 = fp.body_cg
    big_m = fp.body_mass + sum(p.mass for p in pend)
    na = fp.normal_force_slope
    v = fp.velocity
    if fp.effector == "fins":
        f_per_u = fp.effector_force
    else:
        arm0 = fp.effector_station - fp.body_cg
        if abs(arm0) < 1e-9:
            raise ArithmeticError("the jets are at the CG: no control moment")
        f_per_u = 1.0 / arm0
    f_per_u *= fp.effectiveness
    l_e = fp.effector_station - x0
    # accelerations: [z'', theta'', phi''_i, eta''_j]; velocities the same order;
    # positions (z omitted): theta, phi_i, eta_j
    nv = 2 + npd + nm
    mm = np.zeros((nv, nv))
    cv = np.zeros((nv, nv))       # coefficients of velocities on the right-hand side
    kp = np.zeros((nv, 1 + npd + nm))  # of positions (theta, phi, eta) on the rhs
    bu = np.zeros(nv)
    iz, ith = 0, 1
    # alpha = theta + z'/V
    alpha_v = np.zeros(nv)
    alpha_p = np.zeros(1 + npd + nm)
    if drift and v > 0:
        alpha_v[iz] = 1.0 / v
    alpha_p[0] = 1.0
    # lateral
    mm[0, iz] = big_m
    for i, p in enumerate(pend):
        b = x0 - p.hinge_station
        mm[0, ith] += p.mass * (p.length - b)
        mm[0, 2 + i] = p.mass * p.length
    kp[0, 0] += -(fp.thrust - fp.axial_force)
    cv[0] += -na * alpha_v
    kp[0] += -na * alpha_p
    bu[0] = f_per_u
    # body rotation
    mm[1, ith] = fp.body_inertia
    cv[1] += na * (x0 - fp.cp_station) * alpha_v
    kp[1] += na * (x0 - fp.cp_station) * alpha_p
    bu[1] = l_e * f_per_u
    for i, p in enumerate(pend):
        b = x0 - p.hinge_station
        mm[1, iz] -= p.mass * b
        mm[1, ith] -= p.mass * b * (p.length - b)
        mm[1, 2 + i] -= p.mass * b * p.length
        w = np.sqrt(a / p.length) if a > 0 else 0.0
        c = 2 * p.damping_ratio * w * p.mass * p.length**2
        kp[1, 0] += p.mass * a * b
        cv[1, 2 + i] += c
        # pendulum i
        r = 2 + i
        mm[r, iz] = 1.0
        mm[r, ith] = p.length - b
        mm[r, r] = p.length
        kp[r, 0] = -a
        kp[r, 1 + i] = -a
        cv[r, r] = -2 * p.damping_ratio * w * p.length
    for j, md in enumerate(modes):
        r = 2 + npd + j
        mm[r, r] = 1.0
        cv[r, r] = -2 * md.damping_ratio * md.omega
        kp[r, 1 + npd + j] = -md.omega**2
        cv[r] += -md.cp_displacement * na * alpha_v / md.generalized_mass
        kp[r] += -md.cp_displacement * na * alpha_p / md.generalized_mass
        bu[r] = md.effector_displacement * f_per_u / md.generalized_mass
    _bending_terms(fp, mm, cv, kp, x0, f_per_u)
    if not drift:
        keep = [k for k in range(nv) if k != iz]
        mm, cv, kp, bu = mm[np.ix_(keep, keep)], cv[np.ix_(keep, keep)], kp[keep], bu[keep]
        nv -= 1
    minv = np.linalg.inv(mm)
    npos = 1 + npd + nm
    # state: positions (theta, phi, eta) then velocities (z'?, theta', phi', eta')
    off = 1 if drift else 0
    n = npos + nv
    am = np.zeros((n, n))
    # d(position)/dt = the matching velocity (theta' is velocity index off + 0)
    for k in range(npos):
        am[k, npos + off + k] = 1.0
    am[npos:, :npos] = minv @ kp
    am[npos:, npos:] = minv @ cv
    bm = np.zeros((n, 1))
    bm[npos:, 0] = minv @ bu
    names_p = ["theta"] + [f"slosh_{p.name}" for p in pend] + [f"eta_{m.name}" for m in modes]
    names_v = (["drift_velocity"] if drift else []) + ["q"] + [
        f"slosh_{p.name}_rate" for p in pend] + [f"eta_{m.name}_rate" for m in modes]
    cm = np.zeros((2, n))
    cm[0, 0] = 1.0
    cm[1, npos + off] = 1.0
    for j, md in enumerate(modes):
        cm[0, 1 + npd + j] = md.imu_slope
        cm[1, npos + off + 1 + npd + j] = md.gyro_slope
    inp = "delta" if fp.effector == "fins" else "moment"
    return LinearSystem(am, bm, cm, np.zeros((2, 1)), names_p + names_v, [inp],
                        ["theta_imu", "q_gyro"])


def _force_rows(fp: FlightPoint, x: float, disp: list[float], x0: float) -> F:
    """How a lateral force F at station ``x`` enters the rows (lateral, body, phi_i, eta_j)
    of :func:`plant` per newton: ``1``, ``x - x0``, ``0``, ``Z_j(x) / M_j``."""
    npd = len(fp.pendulums)
    row = np.zeros(2 + npd + len(fp.modes))
    row[0], row[1] = 1.0, x - x0
    for j, md in enumerate(fp.modes):
        row[2 + npd + j] = disp[j] / md.generalized_mass
    return row


def _bending_terms(fp: FlightPoint, mm: F, cv: F, kp: F, x0: float, f_per_u: float) -> None:
    """Add the thrust follower force, the aerodynamic force of the local angle of attack
    bending adds and the pendulums' hinge reactions on the modes (module docstring,
    "Model terms"), each where its switch is on, to the rows of :func:`plant` in place."""
    pend, modes = fp.pendulums, fp.modes
    npd, nm = len(pend), len(modes)
    if not nm:
        return
    ie = 1 + npd                                  # first eta in the positions
    ive = 2 + npd                                 # first eta' in the velocities
    if fp.thrust_follower and fp.nozzle_station is not None and fp.thrust:
        # F_z = -T sum_k Z_k'(x_n) eta_k at x_n
        rows = _force_rows(fp, fp.nozzle_station, [m.nozzle_displacement for m in modes], x0)
        for k, mk in enumerate(modes):
            kp[:, ie + k] += rows * (-fp.thrust * mk.nozzle_slope)
    if fp.bending_aerodynamics:
        # F_z = -N (sum_k Z_k'(x) eta_k + Z_k(x) eta_k' / V) at the centre of pressure (the
        # body's N_alpha) and at the fins (their force per rad of local incidence)
        places = [(fp.cp_station, fp.normal_force_slope,
                   [m.cp_displacement for m in modes], [m.cp_slope for m in modes])]
        if fp.effector == "fins":
            places.append((fp.effector_station, f_per_u,
                           [m.effector_displacement for m in modes],
                           [m.effector_slope for m in modes]))
        for x, n_a, disp, slope in places:
            if not n_a:
                continue
            rows = _force_rows(fp, x, disp, x0)
            for k in range(nm):
                kp[:, ie + k] += rows * (-n_a * slope[k])
                if fp.velocity > 0:
                    cv[:, ive + k] += rows * (-n_a * disp[k] / fp.velocity)
    if fp.slosh_bending and npd:
        for j, md in enumerate(modes):
            if len(md.hinge_displacements) != npd:
                continue
            r = 2 + npd + j
            for i, p in enumerate(pend):
                h = md.hinge_displacements[i]
                # the hinge moves with the structure: the pendulum sees Z_j(x_h) eta_j''
                mm[2 + i, r] += h
                # its reaction, less that of the same mass frozen at the hinge, on the mode
                mm[r, 1] += p.mass * p.length * h / md.generalized_mass
                mm[r, 2 + i] += p.mass * p.length * h / md.generalized_mass


def rigid_plant(fp: FlightPoint, drift: bool = True) -> LinearSystem:
    """:func:`plant` without slosh and bending: the liquids frozen in the rigid body."""
    return plant(replace(fp, pendulums=(), modes=(), body_mass=fp.mass, body_cg=fp.cg,
                         body_inertia=fp.pitch_inertia), drift)


def _channel(bandwidth: float | None, cutoff: float | None, name: str) -> LinearSystem:
    """One sensor channel: the sensor's first-order lag (``bandwidth`` [rad/s]) and the
    anti-alias filter, a second-order Butterworth ``w_c^2 / (s^2 + sqrt(2) w_c s + w_c^2)``
    of cut-off ``cutoff`` [rad/s] (None or 0: none)."""
    sys = LinearSystem(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)),
                       [], [name], [name])
    if bandwidth is not None:
        sys = series(sys, LinearSystem(np.array([[-bandwidth]]), np.array([[bandwidth]]),
                                       np.array([[1.0]]), np.zeros((1, 1)), [f"{name}_lag"],
                                       [name], [name]))
    if cutoff:
        w = float(cutoff)
        sys = series(sys, LinearSystem(np.array([[0.0, 1.0], [-w * w, -np.sqrt(2.0) * w]]),
                                       np.array([[0.0], [w * w]]), np.array([[1.0, 0.0]]),
                                       np.zeros((1, 1)), [f"{name}_aa_1", f"{name}_aa_2"],
                                       [name], [name]))
    return sys


def _sensors(fp: FlightPoint) -> LinearSystem:
    chans = [_channel(fp.imu_bandwidth, fp.imu_anti_alias, "imu"),
             _channel(fp.gyro_bandwidth, fp.gyro_anti_alias, "gyro")]
    n = [c.A.shape[0] for c in chans]
    am = np.zeros((sum(n), sum(n)))
    bm = np.zeros((sum(n), 2))
    cm = np.zeros((2, sum(n)))
    d = np.zeros((2, 2))
    off = 0
    for k, c in enumerate(chans):
        sl = slice(off, off + n[k])
        am[sl, sl], bm[sl, k], cm[k, sl], d[k, k] = c.A, c.B[:, 0], c.C[0], c.D[0, 0]
        off += n[k]
    return LinearSystem(am, bm, cm, d, chans[0].states + chans[1].states,
                        ["theta_imu", "q_gyro"], ["theta_meas", "q_meas"])


def _combine(fa: LinearSystem, fr: LinearSystem, ap: Autopilot, dt: float = 0.0
             ) -> LinearSystem:
    """``K_a F_att theta + K_r F_rate q (+ K_i integral of F_att theta)``, two inputs."""
    na, nr = fa.A.shape[0], fr.A.shape[0]
    ni = 1 if ap.integral_gain else 0
    n = na + nr + ni
    a = np.zeros((n, n))
    a[:na, :na], a[na:na + nr, na:na + nr] = fa.A, fr.A
    b = np.zeros((n, 2))
    b[:na, 0], b[na:na + nr, 1] = fa.B[:, 0], fr.B[:, 0]
    c = np.hstack([ap.attitude_gain * fa.C, ap.rate_gain * fr.C, np.zeros((1, ni))])
    d = np.array([[ap.attitude_gain * fa.D[0, 0], ap.rate_gain * fr.D[0, 0]]])
    names = fa.states + fr.states
    if ni:
        # integrator of the filtered attitude: x' = y_att (continuous) or x(k+1) = x(k) +
        # dt y_att(k) (forward Euler, as flight code accumulates), output K_i x
        gain = dt if dt else 1.0
        a[n - 1, :na] = gain * fa.C[0]
        b[n - 1, 0] = gain * fa.D[0, 0]
        if dt:
            a[n - 1, n - 1] = 1.0
        c[0, n - 1] = ap.integral_gain
        names = names + ["attitude_integral"]
    return LinearSystem(a, b, c, d, names, ["theta_meas", "q_meas"], ["command"], 0.0, dt)


def _controller(ap: Autopilot) -> LinearSystem:
    fa = _sos(ap.attitude_filter, "attitude_filter", "theta_meas")
    fr = _sos(ap.rate_filter, "rate_filter", "q_meas")
    sys = _combine(fa, fr, ap)
    sys.delay = ap.computation_delay + (0.5 / ap.sample_rate if ap.sample_rate > 0 else 0.0)
    return sys


def open_plant(fp: FlightPoint, drift: bool = True) -> LinearSystem:
    """Actuator, vehicle and sensors: the actuator command to (theta_meas, q_meas), with the
    actuator's delay (the part of :func:`loop` that does not depend on the autopilot)."""
    return series(series(_actuator(fp), plant(fp, drift)), _sensors(fp))


def controller(ap: Autopilot) -> LinearSystem:
    """The flight computer: (theta_meas, q_meas) to the command, with its delay (the
    computation delay plus half a sample); ``loop = series(open_plant, controller)``."""
    return _controller(ap)


def loop(fp: FlightPoint, ap: Autopilot, drift: bool = True) -> LinearSystem:
    """The open loop broken at the actuator command (negative feedback), with its delay.

    The delay is the actuator's plus the computation delay plus half a sample (the
    zero-order hold of the flight computer approximated as a delay).
    """
    sys = series(open_plant(fp, drift), _controller(ap))
    sys.info = {"mu_alpha": fp.mu_alpha, "mu_c": fp.mu_c}
    return sys


def _zoh_with_delay(a: F, b: F, dt: float, delay: float) -> tuple[F, F, list[F]]:
    """Zero-order-hold discretisation with an input delay ``delay`` [s] (Franklin, Powell
    and Workman, Digital Control, sec. 4.3.4): ``x(k+1) = Phi x(k) + sum_j Gamma_j u(k-j)``."""
    n, m = a.shape[0], b.shape[1]
    nd = int(np.floor(delay / dt + 1e-12))
    frac = delay - nd * dt

    def blocks(h: float) -> tuple[F, F]:
        mat = np.zeros((n + m, n + m))
        mat[:n, :n], mat[:n, n:] = a * h, b * h
        e = expm(mat)
        return e[:n, :n], e[:n, n:]

    phi, _ = blocks(dt)
    phi_rest, gam_rest = blocks(dt - frac)     # input u(k - nd) acts over [frac, dt)
    phi_frac, gam_frac = blocks(frac)          # input u(k - nd - 1) acts over [0, frac)
    gammas = [np.zeros((n, m)) for _ in range(nd + 2)]
    gammas[nd] = gam_rest
    gammas[nd + 1] = phi_rest @ gam_frac
    return phi, gammas[0], gammas


def discrete_loop(fp: FlightPoint, ap: Autopilot, drift: bool = True,
                  prewarp: bool = True) -> LinearSystem:
    """The sampled loop, exactly: actuator, vehicle and sensors discretised by zero-order
    hold at the autopilot rate with the actuator and computation delays; the filters by
    the bilinear (Tustin) transform prewarped at each section's numerator frequency, as
    flight code runs them; the gains applied to the samples.  ``L(z)`` broken at the
    command, negative feedback.
    """
    if ap.sample_rate <= 0:
        raise ValueError("the discrete loop needs a sample rate")
    dt = 1.0 / ap.sample_rate
    cont = series(series(_actuator(fp), plant(fp, drift)), _sensors(fp))
    a, b, c, d = cont.A, cont.B, cont.C, cont.D
    delay = cont.delay + ap.computation_delay
    phi, _, gammas = _zoh_with_delay(a, b, dt, delay)
    n = a.shape[0]
    nh = len(gammas) - 1                       # past inputs kept: u(k-1) .. u(k-nh)
    ad = np.zeros((n + nh, n + nh))
    bd = np.zeros((n + nh, 1))
    ad[:n, :n] = phi
    bd[:n] = gammas[0]
    for j in range(1, nh + 1):
        ad[:n, n + j - 1:n + j] = gammas[j]
    if nh:
        bd[n, 0] = 1.0
        for j in range(1, nh):
            ad[n + j, n + j - 1] = 1.0
    cd = np.hstack([c, np.zeros((2, nh))])
    if np.any(d):
        raise ValueError("the sampled plant must be strictly proper")
    plant_d = LinearSystem(ad, bd, cd, np.zeros((2, 1)), cont.states + [
        f"u_past_{j}" for j in range(1, nh + 1)], cont.inputs, cont.outputs, 0.0, dt)
    out = series(plant_d, discrete_controller(ap, dt, prewarp))
    out.dt = dt
    return out


def discrete_controller(ap: Autopilot, dt: float, prewarp: bool = True) -> LinearSystem:
    """The flight computer as it runs at the sample period ``dt`` [s]: each filter section
    by its own prewarped bilinear transform, the gains on the samples, the integral by
    forward Euler; (theta_meas, q_meas) samples to the command (the controller part of
    :func:`discrete_loop`, no delay)."""
    fa = _sos_discrete(ap.attitude_filter, "attitude_filter", "theta_meas", dt, prewarp)
    fr = _sos_discrete(ap.rate_filter, "rate_filter", "q_meas", dt, prewarp)
    return _combine(fa, fr, ap, dt)


def _tustin(sys: LinearSystem, dt: float, prewarp: float) -> LinearSystem:
    """Bilinear transform ``s = k (z - 1)/(z + 1)``, ``k = w / tan(w dt / 2)`` (prewarped at
    ``w`` [rad/s]) or ``2 / dt`` (``w`` = 0); the generalised-bilinear formulas of
    ``scipy.signal.cont2discrete`` with the effective step ``2 / k``."""
    n = sys.A.shape[0]
    if n == 0:
        return replace(sys, dt=dt)
    k = (prewarp / np.tan(prewarp * dt / 2)) if 0 < prewarp * dt < np.pi else 2.0 / dt
    h = 2.0 / k
    ima = np.eye(n) - 0.5 * h * sys.A
    ad = np.asarray(np.linalg.solve(ima, np.eye(n) + 0.5 * h * sys.A), dtype=float)
    bd = np.asarray(np.linalg.solve(ima, h * sys.B), dtype=float)
    cd = np.asarray(np.linalg.solve(ima.T, sys.C.T).T, dtype=float)
    dd = sys.D + 0.5 * sys.C @ bd
    return LinearSystem(ad, bd, cd, dd, sys.states, sys.inputs, sys.outputs, 0.0, dt)


def _sos_discrete(sections: tuple[Section, ...], name: str, signal: str, dt: float,
                  prewarp: bool) -> LinearSystem:
    """Each section by its own prewarped bilinear transform, then in series."""
    sys = LinearSystem(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)),
                       [], [signal], [f"{signal}_filtered"], 0.0, dt)
    for k, sec in enumerate(sections):
        one = _sos((sec,), f"{name}_{k}", signal)
        one.states = [f"{name}_{k}_x1", f"{name}_{k}_x2"]
        sys = series(sys, _tustin(one, dt, sec.wn if prewarp else 0.0))
    return sys


def unit_key(unit: str, mode: str) -> str:
    """The dispersion name of one sensor unit's slope of one mode:
    ``sensor_slope[<unit>,<mode>]`` (a fraction: the slope x (1 + d))."""
    return f"sensor_slope[{unit},{mode}]"


def effector_key(mode: str) -> str:
    """The dispersion name of the effector's displacement (and slope) of one mode:
    ``effector_displacement[<mode>]``."""
    return f"effector_displacement[{mode}]"


def member_keys(fp: FlightPoint) -> dict[str, list[str]]:
    """The per-unit and per-mode dispersions the flight point has: ``{"sensor_slope":
    [unit_key(u, m) for each distinct unit u and mode m], "effector_displacement":
    [effector_key(m) for each mode m]}`` (a unit serving both channels is one unit)."""
    units = list(dict.fromkeys(fp.imu_units + fp.gyro_units))
    return {"sensor_slope": [unit_key(u, m.name) for m in fp.modes for u in units],
            "effector_displacement": [effector_key(m.name) for m in fp.modes]}


def disperse(fp: FlightPoint, d: dict[str, float], length: float) -> FlightPoint:
    """The flight point with dispersions ``d`` (name -> fraction, docs/margins.md) applied.

    Scale factors are ``1 + d``; ``cg`` and ``centre_of_pressure`` shift the station by
    ``d * length`` [m].  ``delay`` is applied to the loop, not here.  A mass change scales
    every mass and inertia of the vehicle alike (the mass distribution keeps its shape).

    Per unit and mode: ``sensor_slope[u,m]`` (:func:`unit_key`) scales unit u's slope of
    mode m, in every channel the unit serves, before the blend; ``effector_displacement[m]``
    (:func:`effector_key`) the effector's displacement and slope of mode m.  The bare names
    ``sensor_slope`` and ``effector_displacement`` scale every unit's (every mode's) alike,
    and so does ``mode_slope`` (all sensor slopes, kept for old configs): a blend cancelling
    a mode still cancels under them, not under the per-unit names.
    """
    g = {k: 1.0 + v for k, v in d.items()}
    mass = g.get("mass", 1.0)
    inertia = mass * g.get("pitch_inertia", 1.0)
    dx = d.get("cg", 0.0) * length
    pend = tuple(replace(p, mass=p.mass * mass * g.get("slosh_mass", 1.0),
                         length=p.length / g.get("slosh_frequency", 1.0) ** 2,
                         damping_ratio=p.damping_ratio * g.get("slosh_damping", 1.0),
                         hinge_station=p.hinge_station) for p in fp.pendulums)
    # slosh_mass moves liquid between the body and the pendulums (the total is kept): each
    # pendulum's extra mass leaves the body at the bob's frozen station x_h + l
    m0, x0b, i0 = fp.body_mass * mass, fp.body_cg + dx, fp.body_inertia * inertia
    for p_old, p_new in zip(fp.pendulums, pend, strict=True):
        dm = p_new.mass - p_old.mass * mass
        if dm:
            xp = p_old.hinge_station + p_old.length
            m1 = m0 - dm
            if m1 <= 0:
                raise ArithmeticError("slosh_mass: the pendulums would outweigh the body")
            x1 = (m0 * x0b - dm * xp) / m1
            i0 = i0 - dm * (xp - x0b) ** 2 - m1 * (x1 - x0b) ** 2
            m0, x0b = m1, x1
    all_slopes = g.get("mode_slope", 1.0) * g.get("sensor_slope", 1.0)
    all_eff = g.get("effector_displacement", 1.0)

    def unit_slopes(m: Mode, units: tuple[str, ...], slopes: tuple[float, ...]
                    ) -> tuple[float, ...]:
        if len(units) != len(slopes):
            return tuple(x * all_slopes for x in slopes)
        return tuple(x * all_slopes * g.get(unit_key(u, m.name), 1.0)
                     for u, x in zip(units, slopes, strict=True))

    modes = []
    for m in fp.modes:
        e = all_eff * g.get(effector_key(m.name), 1.0)
        modes.append(replace(
            m, omega=m.omega * g.get("bending_frequency", 1.0),
            damping_ratio=m.damping_ratio * g.get("structural_damping", 1.0),
            generalized_mass=m.generalized_mass * mass,
            imu_slopes=unit_slopes(m, fp.imu_units, m.imu_slopes),
            gyro_slopes=unit_slopes(m, fp.gyro_units, m.gyro_slopes),
            effector_displacement=m.effector_displacement * e,
            effector_slope=m.effector_slope * e))
    bw = g.get("actuator_bandwidth", 1.0)
    return replace(
        fp, mass=fp.mass * mass, cg=fp.cg + dx, pitch_inertia=fp.pitch_inertia * inertia,
        body_mass=m0, body_cg=x0b, body_inertia=i0,
        axial_force=fp.axial_force * g.get("axial_force", 1.0),
        normal_force_slope=fp.normal_force_slope * g.get("normal_force_slope", 1.0),
        cp_station=fp.cp_station + d.get("centre_of_pressure", 0.0) * length,
        effectiveness=fp.effectiveness * g.get("control_effectiveness", 1.0),
        actuator_frequency=None if fp.actuator_frequency is None else
        fp.actuator_frequency * bw,
        actuator_time_constants=tuple(t / bw for t in fp.actuator_time_constants),
        pendulums=pend, modes=tuple(modes))


# ------------------------------------------------------- batched assembly (many vehicles)

def dispersion_arrays(cases: list[dict[str, float]]) -> dict[str, F]:
    """Dispersion fractions of many vehicles by name: ``{name: (n,) array}`` (a name absent
    from a case is 0 there), the input of :func:`open_plants`."""
    keys = dict.fromkeys(k for c in cases for k in c)
    return {k: np.array([c.get(k, 0.0) for c in cases], dtype=float) for k in keys}


@dataclass
class PlantStack:
    """The open plants (:func:`open_plant`) of many dispersed vehicles at one flight point,
    stacked: ``A`` (n, ns, ns), ``B`` (n, ns, 1), ``C`` (n, 2, ns) (``D`` is zero),
    ``delay`` (n,) the actuator's delay [s], ``mu_alpha`` (n,) [s^-2], ``accel`` (n,)
    [m/s^2] and ``mode_omega`` the frequency of each bending mode and slosh pendulum by
    name (:func:`~launcher_cli.analyses.stability.evaluation.mode_frequencies`) (n,)
    [rad/s]."""

    A: F
    B: F
    C: F
    delay: F
    mu_alpha: F
    accel: F
    mode_omega: dict[str, F]


def _series_stack(s1: tuple[F, F, F, F], s2: tuple[F, F, F, F]) -> tuple[F, F, F, F]:
    """:func:`series` of stacked (or broadcast) state spaces ``(A, B, C, D)``."""
    a1, b1, c1, d1 = s1
    a2, b2, c2, d2 = s2
    nb = np.broadcast_shapes(a1.shape[:-2], a2.shape[:-2])
    n1, n2 = a1.shape[-1], a2.shape[-1]
    a = np.zeros(nb + (n1 + n2, n1 + n2))
    a[..., :n1, :n1] = a1
    a[..., n1:, n1:] = a2
    a[..., n1:, :n1] = b2 @ c1
    def bc(x: F) -> F:
        return np.broadcast_to(x, nb + x.shape[-2:])

    b = np.concatenate([bc(b1), bc(b2 @ d1)], axis=-2)
    c = np.concatenate([bc(d2 @ c1), bc(c2)], axis=-1)
    return a, b, c, d2 @ d1


def open_plants(fp: FlightPoint, d: dict[str, F], n: int, length: float,
                drift: bool = True, modes: bool = True) -> PlantStack:
    """:func:`open_plant` of :func:`disperse` ``(fp, case, length)`` for ``n`` cases at once.

    Parameters
    ----------
    fp : FlightPoint
        The nominal flight point (SI).
    d : dict[str, numpy.ndarray]
        Dispersion fractions by name, each (n,) [1] (:func:`dispersion_arrays`; an absent
        name is 0); as :func:`disperse` reads them.
    n : int
        Number of vehicles.
    length : float
        Vehicle length [m] (the ``cg`` and ``centre_of_pressure`` shifts).
    drift : bool
        Keep the lateral drift (as :func:`plant`).
    modes : bool
        False: the bending modes removed (slosh kept), as ``replace(fp, modes=())``.

    Returns
    -------
    PlantStack
        The plants, equal to the per-vehicle assembly to rounding (the same operations in
        the same order, on arrays).
    """
    one = np.ones(n)

    def g(k: str) -> F:
        return 1.0 + d[k] if k in d else one

    def dd(k: str) -> F:
        return d[k] if k in d else 0.0 * one

    mass = g("mass")
    inertia = mass * g("pitch_inertia")
    dx = dd("cg") * length
    pend = fp.pendulums
    p_mass = [p.mass * mass * g("slosh_mass") for p in pend]
    p_len = [p.length / g("slosh_frequency") ** 2 for p in pend]
    p_zeta = [p.damping_ratio * g("slosh_damping") for p in pend]
    m0, x0b, i0 = fp.body_mass * mass, fp.body_cg + dx, fp.body_inertia * inertia
    for p_old, pm in zip(pend, p_mass, strict=True):
        dm = pm - p_old.mass * mass
        moved = dm != 0
        if np.any(moved):
            xp = p_old.hinge_station + p_old.length
            m1 = m0 - dm
            if np.any(moved & (m1 <= 0)):
                raise ArithmeticError("slosh_mass: the pendulums would outweigh the body")
            with np.errstate(divide="ignore", invalid="ignore"):
                x1 = (m0 * x0b - dm * xp) / m1
                i1 = i0 - dm * (xp - x0b) ** 2 - m1 * (x1 - x0b) ** 2
            i0 = np.where(moved, i1, i0)
            m0, x0b = np.where(moved, m1, m0), np.where(moved, x1, x0b)
    all_slopes = g("mode_slope") * g("sensor_slope")
    all_eff = g("effector_displacement")
    md = fp.modes if modes else ()

    def blend(m: Mode, units: tuple[str, ...], slopes: tuple[float, ...],
              weights: tuple[float, ...]) -> F:
        if len(units) != len(slopes):
            us = [x * all_slopes for x in slopes]
        else:
            us = [x * all_slopes * g(unit_key(u, m.name))
                  for u, x in zip(units, slopes, strict=True)]
        return np.einsum("u,un->n", np.asarray(weights), np.array(us))

    m_omega = [m.omega * g("bending_frequency") for m in md]
    m_zeta = [m.damping_ratio * g("structural_damping") for m in md]
    m_gm = [m.generalized_mass * mass for m in md]
    m_imu = [blend(m, fp.imu_units, m.imu_slopes, m.imu_weights) for m in md]
    m_gyro = [blend(m, fp.gyro_units, m.gyro_slopes, m.gyro_weights) for m in md]
    e = [all_eff * g(effector_key(m.name)) for m in md]
    m_edisp = [m.effector_displacement * ek for m, ek in zip(md, e, strict=True)]
    m_eslope = [m.effector_slope * ek for m, ek in zip(md, e, strict=True)]
    bw = g("actuator_bandwidth")
    tot_mass = fp.mass * mass
    cg = fp.cg + dx
    p_inertia = fp.pitch_inertia * inertia
    axial = fp.axial_force * g("axial_force")
    nfs = fp.normal_force_slope * g("normal_force_slope")
    cp = fp.cp_station + dd("centre_of_pressure") * length
    eff = fp.effectiveness * g("control_effectiveness")
    accel = (fp.thrust - axial) / tot_mass
    mu_alpha = nfs * (cg - cp) / p_inertia

    # ---- the vehicle (plant), as :func:`plant` and :func:`_bending_terms`
    npd, nm = len(pend), len(md)
    a = accel
    x0 = x0b
    big_m = m0 + sum(p_mass, 0.0 * one)      # as fp.body_mass + sum(...) in plant()
    na = nfs
    v = fp.velocity
    if fp.effector == "fins":
        f_per_u = fp.effector_force * one
    else:
        arm0 = fp.effector_station - x0b
        if np.any(np.abs(arm0) < 1e-9):
            raise ArithmeticError("the jets are at the CG: no control moment")
        f_per_u = 1.0 / arm0
    f_per_u = f_per_u * eff
    l_e = fp.effector_station - x0
    nv = 2 + npd + nm
    npos = 1 + npd + nm
    mm = np.zeros((n, nv, nv))
    cv = np.zeros((n, nv, nv))
    kp = np.zeros((n, nv, npos))
    bu = np.zeros((n, nv))
    iz, ith = 0, 1
    alpha_v = np.zeros(nv)
    alpha_p = np.zeros(npos)
    if drift and v > 0:
        alpha_v[iz] = 1.0 / v
    alpha_p[0] = 1.0
    mm[:, 0, iz] = big_m
    for i, p in enumerate(pend):
        b = x0 - p.hinge_station
        mm[:, 0, ith] += p_mass[i] * (p_len[i] - b)
        mm[:, 0, 2 + i] = p_mass[i] * p_len[i]
    kp[:, 0, 0] += -(fp.thrust - axial)
    cv[:, 0] += -na[:, None] * alpha_v
    kp[:, 0] += -na[:, None] * alpha_p
    bu[:, 0] = f_per_u
    mm[:, 1, ith] = i0
    arm_cp = (na * (x0 - cp))[:, None]
    cv[:, 1] += arm_cp * alpha_v
    kp[:, 1] += arm_cp * alpha_p
    bu[:, 1] = l_e * f_per_u
    for i, p in enumerate(pend):
        b = x0 - p.hinge_station
        pm_, pl_ = p_mass[i], p_len[i]
        mm[:, 1, iz] -= pm_ * b
        mm[:, 1, ith] -= pm_ * b * (pl_ - b)
        mm[:, 1, 2 + i] -= pm_ * b * pl_
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.where(a > 0, np.sqrt(np.where(a > 0, a / pl_, 0.0)), 0.0)
        c = 2 * p_zeta[i] * w * pm_ * pl_**2
        kp[:, 1, 0] += pm_ * a * b
        cv[:, 1, 2 + i] += c
        r = 2 + i
        mm[:, r, iz] = 1.0
        mm[:, r, ith] = pl_ - b
        mm[:, r, r] = pl_
        kp[:, r, 0] = -a
        kp[:, r, 1 + i] = -a
        cv[:, r, r] = -2 * p_zeta[i] * w * pl_
    for j, m in enumerate(md):
        r = 2 + npd + j
        mm[:, r, r] = 1.0
        cv[:, r, r] = -2 * m_zeta[j] * m_omega[j]
        kp[:, r, 1 + npd + j] = -m_omega[j] ** 2
        cv[:, r] += (-m.cp_displacement * na / m_gm[j])[:, None] * alpha_v
        kp[:, r] += (-m.cp_displacement * na / m_gm[j])[:, None] * alpha_p
        bu[:, r] = m_edisp[j] * f_per_u / m_gm[j]
    if nm:
        ie, ive = 1 + npd, 2 + npd

        def rows_at(x: float, disp: list[F]) -> F:
            row = np.zeros((n, nv))
            row[:, 0], row[:, 1] = 1.0, x - x0
            for j in range(nm):
                row[:, 2 + npd + j] = disp[j] / m_gm[j]
            return row

        if fp.thrust_follower and fp.nozzle_station is not None and fp.thrust:
            rows = rows_at(fp.nozzle_station, [m.nozzle_displacement * one for m in md])
            for k, mk in enumerate(md):
                kp[:, :, ie + k] += rows * (-fp.thrust * mk.nozzle_slope)
        if fp.bending_aerodynamics:
            places = [(nfs, cp, [m.cp_displacement * one for m in md],
                       [m.cp_slope * one for m in md])]
            if fp.effector == "fins":
                places.append((f_per_u, fp.effector_station + 0.0 * one, m_edisp, m_eslope))
            for n_a, xs, disp, slope in places:
                if not np.any(n_a):
                    continue
                row = np.zeros((n, nv))
                row[:, 0], row[:, 1] = 1.0, xs - x0
                for j in range(nm):
                    row[:, 2 + npd + j] = disp[j] / m_gm[j]
                for k in range(nm):
                    kp[:, :, ie + k] += row * (-n_a * slope[k])[:, None]
                    if v > 0:
                        cv[:, :, ive + k] += row * (-n_a * disp[k] / v)[:, None]
        if fp.slosh_bending and npd:
            for j, m in enumerate(md):
                if len(m.hinge_displacements) != npd:
                    continue
                r = 2 + npd + j
                for i in range(npd):
                    h = m.hinge_displacements[i]
                    mm[:, 2 + i, r] += h
                    mm[:, r, 1] += p_mass[i] * p_len[i] * h / m_gm[j]
                    mm[:, r, 2 + i] += p_mass[i] * p_len[i] * h / m_gm[j]
    if not drift:
        keep = [k for k in range(nv) if k != iz]
        mm, cv = mm[:, keep][:, :, keep], cv[:, keep][:, :, keep]
        kp, bu = kp[:, keep], bu[:, keep]
        nv -= 1
    minv = np.linalg.inv(mm)
    off = 1 if drift else 0
    ns = npos + nv
    am = np.zeros((n, ns, ns))
    for k in range(npos):
        am[:, k, npos + off + k] = 1.0
    am[:, npos:, :npos] = minv @ kp
    am[:, npos:, npos:] = minv @ cv
    bm = np.zeros((n, ns, 1))
    bm[:, npos:, 0] = (minv @ bu[:, :, None])[:, :, 0]
    cm = np.zeros((n, 2, ns))
    cm[:, 0, 0] = 1.0
    cm[:, 1, npos + off] = 1.0
    for j in range(nm):
        cm[:, 0, 1 + npd + j] = m_imu[j]
        cm[:, 1, npos + off + 1 + npd + j] = m_gyro[j]
    veh = (am, bm, cm, np.zeros((1, 2, 1)))

    # ---- the actuator, as :func:`_actuator`
    act: tuple[F, F, F, F] = (np.zeros((1, 0, 0)), np.zeros((1, 0, 1)), np.zeros((1, 1, 0)),
                              np.ones((1, 1, 1)))
    if fp.actuator_kind == "second" and fp.actuator_frequency is not None:
        w, z = fp.actuator_frequency * bw, fp.actuator_damping
        sec = np.zeros((n, 2, 2))
        sec[:, 0, 1] = 1.0
        sec[:, 1, 0], sec[:, 1, 1] = -w * w, -2 * z * w
        bsec = np.zeros((n, 2, 1))
        bsec[:, 1, 0] = w * w
        act = _series_stack(act, (sec, bsec, np.array([[[1.0, 0.0]]]), np.zeros((1, 1, 1))))
    for tau in fp.actuator_time_constants:
        if tau > 0:
            t = tau / bw
            act = _series_stack(act, ((-1.0 / t)[:, None, None], (1.0 / t)[:, None, None],
                                      np.ones((1, 1, 1)), np.zeros((1, 1, 1))))
    sens = _sensors(fp)
    full = _series_stack(_series_stack(act, veh), (sens.A[None], sens.B[None], sens.C[None],
                                                   sens.D[None]))
    ab, bb, cb, _ = (np.broadcast_to(x, (n,) + x.shape[1:]) for x in full)
    freqs: dict[str, F] = {m.name: w_ for m, w_ in zip(md, m_omega, strict=True)}
    for p, pl_ in zip(pend, p_len, strict=True):
        with np.errstate(invalid="ignore", divide="ignore"):
            freqs[f"slosh_{p.name}"] = np.where(accel > 0, np.sqrt(
                np.where(accel > 0, accel / pl_, 0.0)), np.nan)
    return PlantStack(np.ascontiguousarray(ab), np.ascontiguousarray(bb),
                      np.ascontiguousarray(cb), fp.actuator_delay + 0.0 * one, mu_alpha,
                      accel, freqs)
