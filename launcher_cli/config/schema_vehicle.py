"""The vehicle's part of the config schema: structure tables, stages and motors, the upper
module and its tanks, payload, fairing, aerodynamics, effectors, sensors, autopilot, model
terms and the dispersions (``vehicle:``).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from launcher_cli.config.schema_base import (
    MAX_SAMPLE_RATE_HZ,
    Fraction,
    NonNeg,
    Pos,
    Strict,
    increasing,
)

__all__ = [
    "StructureTable", "ThrustTable", "Motor", "Grain", "Stage", "PendulumTable", "Tank", "Engine",
    "UpperModule", "Payload", "Fairing", "PointMass", "Aerodynamics", "SecondOrderActuator",
    "GridFins", "LateralJets", "Effectors", "SensorBlend", "Sensor", "Sensors", "FilterSection",
    "Filters", "GainSchedule", "UpperModuleControl", "Autopilot", "ModelTerms", "DISPERSION_KEYS",
    "Dispersion", "Correlation", "check_correlations", "MISSION_DISPERSION_KEYS",
    "MEMBER_FAMILIES", "known_dispersions", "Vehicle",
]


class StructureTable(Strict):
    """Beam properties at stations; linear between stations."""

    station_m: list[float] = Field(min_length=2, description="x from the nose tip, aft [m]")
    mass_per_length_kg_m: list[NonNeg] = Field(description="inert distributed mass [kg/m]")
    EI_N_m2: list[Pos] = Field(description="bending stiffness [N m^2]")
    shear_stiffness_N: list[Pos] | None = Field(
        None, description="kGA, shear stiffness for Timoshenko theory [N]")
    rotary_inertia_per_length_kg_m: list[NonNeg] | None = Field(
        None, description="cross-section rotary inertia per length for Timoshenko [kg m]")

    @field_validator("station_m")
    @classmethod
    def _stations(cls, v: list[float]) -> list[float]:
        return increasing("station_m", v)

    @model_validator(mode="after")
    def _lengths(self) -> StructureTable:
        n = len(self.station_m)
        for name in ("mass_per_length_kg_m", "EI_N_m2", "shear_stiffness_N",
                     "rotary_inertia_per_length_kg_m"):
            v = getattr(self, name)
            if v is not None and len(v) != n:
                raise ValueError(f"{name} has {len(v)} values but station_m has {n}")
        return self


class ThrustTable(Strict):
    time_s: list[NonNeg] = Field(min_length=2, description="time from ignition [s]")
    thrust_N: list[NonNeg] = Field(description="vacuum thrust [N]")

    @field_validator("time_s")
    @classmethod
    def _t(cls, v: list[float]) -> list[float]:
        if v[0] != 0.0:
            raise ValueError("time_s must start at 0 (ignition)")
        return increasing("time_s (a thrust table must be monotonic in time)", v)

    @model_validator(mode="after")
    def _n(self) -> ThrustTable:
        if len(self.thrust_N) != len(self.time_s):
            raise ValueError(f"thrust_N has {len(self.thrust_N)} values, time_s "
                             f"{len(self.time_s)}")
        return self


class Motor(Strict):
    isp_vac_s: Pos = Field(description="vacuum specific impulse [s]")
    burn_time_s: Pos | None = Field(None, description="burn time [s]; default: thrust table end")
    thrust_vac_N: ThrustTable | Pos | None = Field(
        None, description="vacuum thrust: a table versus time or a constant [N]; default "
        "constant from propellant, Isp and burn time")
    nozzle_exit_area_m2: NonNeg = Field(0.0, description="for the back-pressure loss [m^2]")
    ignition_delay_s: NonNeg = Field(0.0, description="coast from previous separation [s]")
    separation_delay_s: NonNeg = Field(0.0, description="from burn-out to separation [s]")

    @model_validator(mode="after")
    def _burn(self) -> Motor:
        if isinstance(self.thrust_vac_N, ThrustTable):
            end = self.thrust_vac_N.time_s[-1]
            if self.burn_time_s is None:
                self.burn_time_s = end
            elif abs(self.burn_time_s - end) > 1e-9 * max(1.0, end):
                raise ValueError(f"burn_time_s = {self.burn_time_s} but the thrust table ends "
                                 f"at {end} s")
        elif self.burn_time_s is None:
            raise ValueError("give burn_time_s or a thrust_vac_N table")
        return self


class Grain(Strict):
    forward_station_m: float = Field(description=(
        "x of the grain's forward end, from the nose tip [m]"))
    aft_station_m: float = Field(description="x of the grain's aft end, from the nose tip [m]")


class Stage(Strict):
    name: str = Field(description="the stage's name, used by point_masses[i].part and in messages")
    forward_station_m: NonNeg = Field(description="x of the stage's forward end [m]")
    length_m: Pos = Field(description="length along the axis, from forward_station_m aft [m]")
    diameter_m: Pos = Field(description="outer diameter [m]")
    inert_mass_kg: Pos = Field(description="checked against structure + point masses (1 %) [kg]")
    propellant_mass_kg: Pos = Field(description="solid propellant at ignition [kg]")
    grain: Grain | None = Field(None, description="propellant extent; default the whole stage")
    motor: Motor = Field(description="the solid motor")
    structure: StructureTable = Field(description="beam properties of the stage's inert structure")

    @property
    def aft_station_m(self) -> float:
        return self.forward_station_m + self.length_m


class PendulumTable(Strict):
    """Equivalent-pendulum parameters given directly, versus fill fraction (interpolated)."""

    fill_fraction: list[Fraction] = Field(min_length=1,
        description="fill fractions epsilon of the table, increasing [1]")
    mass_kg: list[NonNeg] = Field(description="pendulum (sloshing) mass at each fill [kg]")
    length_m: list[Pos] = Field(description="pendulum length at each fill [m]")
    hinge_station_m: list[float] = Field(description=(
        "x of the hinge at each fill, from the nose tip [m]"))
    damping_ratio: list[NonNeg] = Field(description="slosh damping ratio at each fill [1]")

    @model_validator(mode="after")
    def _n(self) -> PendulumTable:
        increasing("fill_fraction", self.fill_fraction)
        for k in ("mass_kg", "length_m", "hinge_station_m", "damping_ratio"):
            if len(getattr(self, k)) != len(self.fill_fraction):
                raise ValueError(f"{k} must have one value per fill_fraction")
        return self


class Tank(Strict):
    """Upright cylindrical tank; liquid settles aft (towards +x) under thrust."""

    name: str = Field(description="the tank's name (slosh states and results are named after it)")
    radius_m: Pos = Field(description="radius [m]")
    height_m: Pos = Field(description="cylindrical length; fill fraction = depth / height [m]")
    bottom_station_m: float = Field(description="x of the aft (bottom) end [m]")
    density_kg_m3: Pos = Field(description="liquid density [kg/m^3]")
    kinematic_viscosity_m2_s: Pos = Field(
        description="liquid kinematic viscosity, for the smooth-wall damping [m^2/s]")
    fill_fraction: Fraction = Field(1.0, description="epsilon at lift-off [1]")
    baffle_damping_ratio: Annotated[float, Field(ge=0, lt=1)] | None = Field(
        None, description="replaces the smooth-wall (Stephens) damping when given [1]")
    pendulum: PendulumTable | None = Field(
        None, description=(
        "pendulum parameters given directly versus fill, instead of the SP-106 formulas"))


class Engine(Strict):
    thrust_N: Pos = Field(description="vacuum thrust of the upper module's engine [N]")
    isp_s: Pos = Field(description="vacuum specific impulse [s]")


class UpperModule(Strict):
    name: str = Field("AVUM", description="the module's name, used by point_masses[i].part")
    forward_station_m: NonNeg = Field(description=(
        "x of the module's forward end, from the nose tip [m]"))
    length_m: Pos = Field(description="length along the axis [m]")
    diameter_m: Pos = Field(description="outer diameter [m]")
    dry_mass_kg: Pos = Field(description="checked against structure + point masses (1 %) [kg]")
    engine: Engine = Field(description="the liquid engine")
    tanks: list[Tank] = Field(default_factory=list,
        description="the propellant tanks (tank 1 is the first entry)")
    structure: StructureTable = Field(description="beam properties of the module's dry structure")

    @property
    def aft_station_m(self) -> float:
        return self.forward_station_m + self.length_m


class Payload(Strict):
    mass_kg: Pos = Field(description="payload mass [kg]")
    cg_station_m: float = Field(description="x of the payload's CG, from the nose tip [m]")
    pitch_inertia_kg_m2: NonNeg = Field(0.0, description="about the payload's own CG [kg m^2]")
    roll_inertia_kg_m2: NonNeg = Field(0.0, description=(
        "roll inertia about the payload's own CG [kg m^2]"))


class Fairing(Strict):
    mass_kg: Pos = Field(description="checked against its structure table (1 %) [kg]")
    jettison_time_s: NonNeg = Field(description="flight time of the fairing jettison [s]")
    structure: StructureTable = Field(description=(
        "beam properties of the fairing (starts at the nose, x = 0)"))

    @property
    def aft_station_m(self) -> float:
        return self.structure.station_m[-1]


class PointMass(Strict):
    name: str = Field(description="the point mass's name")
    part: str = Field(description="stage name, the upper module's name, 'payload' or 'fairing'; "
                      "the mass goes when its part is jettisoned")
    station_m: float = Field(description="x of the point mass, from the nose tip [m]")
    mass_kg: Pos = Field(description="mass [kg]")
    rotary_inertia_kg_m2: NonNeg = Field(
        0.0, description="rotary (pitch) inertia about its own station [kg m^2]")


class Aerodynamics(Strict):
    reference_area_m2: Pos = Field(description="reference area of the coefficients [m^2]")
    reference_length_m: Pos | None = Field(None, description="[m]; read by no analysis (the "
                                           "centre of pressure carries the moment)")
    mach: list[NonNeg] = Field(min_length=2,
        description="Mach numbers of the table, increasing [1]")
    axial_coefficient: list[NonNeg] = Field(description=(
        "axial-force coefficient C_A at each Mach number [1]"))
    normal_force_slope_per_rad: list[NonNeg] = Field(
        description="normal-force slope C_N_alpha at each Mach number [1/rad]")
    centre_of_pressure_station_m: list[float] = Field(
        description="x of the centre of pressure at each Mach number, from the nose tip [m]")

    @model_validator(mode="after")
    def _n(self) -> Aerodynamics:
        increasing("mach", self.mach)
        for k in ("axial_coefficient", "normal_force_slope_per_rad",
                  "centre_of_pressure_station_m"):
            if len(getattr(self, k)) != len(self.mach):
                raise ValueError(f"{k} must have one value per mach entry")
        return self


class SecondOrderActuator(Strict):
    natural_frequency_rad_s: Pos = Field(description="natural frequency [rad/s]")
    damping_ratio: Pos = Field(description="damping ratio [1]")
    delay_s: NonNeg = Field(0.0, description="pure delay [s]")


class GridFins(Strict):
    station_m: float = Field(description="x of the fins, from the nose tip [m]")
    count: Annotated[int, Field(ge=2, le=16, multiple_of=2)] = Field(
        4, description="fins of the cruciform, an even number; count / 2 act in pitch [1]")
    area_m2: Pos = Field(description="planform area of one fin [m^2]")
    normal_force_slope_per_rad: Pos = Field(description="per fin, on its own area [1/rad]")
    max_deflection_deg: Pos = Field(20.0, description="deflection limit [deg]")
    max_rate_deg_s: Pos = Field(60.0, description="deflection-rate limit [deg/s]")
    actuator: SecondOrderActuator | None = Field(
        None, description="second-order actuator with delay; none: ideal")


class LateralJets(Strict):
    station_m: float = Field(description="x of the jets, from the nose tip [m]")
    thrust_N: Pos = Field(description="one jet's thrust [N]")
    interaction_factor: Pos = Field(1.0, description="k of Eq. 8 [1]")
    roll_arm_m: NonNeg = Field(0.0, description="roll moment arm of the roll jet pair [m]")
    time_constant_s: NonNeg = Field(0.0, description="first-order lag of the jets' valve [s]")
    delay_s: NonNeg = Field(0.0, description="pure delay of the jets' valve [s]")


class Effectors(Strict):
    grid_fins: GridFins | None = Field(None, description="the grid fins (stage 1)")
    lateral_jets: LateralJets | None = Field(None, description="the lateral jets")


class SensorBlend(Strict):
    """A second sensor of the same kind blended with the first: the measured attitude (or
    rate) is ``(1 - w(t)) m(x_sensor) + w(t) m(x_blend)``, ``w`` interpolated in ``time_s``
    (held beyond its ends), the flight software's blending schedule."""

    station_m: float = Field(description="the second sensor's station [m, from the nose]")
    time_s: list[NonNeg] = Field(min_length=1, description="schedule times [s]")
    weight: list[Fraction] = Field(min_length=1, description="w of the second sensor, "
                                   "0 .. 1 [1]")

    @field_validator("time_s")
    @classmethod
    def _times(cls, v: list[float]) -> list[float]:
        return increasing("time_s", v)

    @model_validator(mode="after")
    def _lengths(self) -> SensorBlend:
        if len(self.weight) != len(self.time_s):
            raise ValueError(f"weight has {len(self.weight)} values for {len(self.time_s)} "
                             "times")
        return self


class Sensor(Strict):
    station_m: float = Field(description="x of the sensor, from the nose tip [m]")
    bandwidth_rad_s: Pos | None = Field(None, description=(
        "bandwidth of the sensor's lag; none: ideal [rad/s]"))
    blend: SensorBlend | None = Field(None, description="a second sensor blended with this "
                                      "one")
    anti_alias_hz: NonNeg | Literal["auto"] | None = Field("auto", description=(
        "cut-off of the sensor's anti-alias filter, a second-order Butterworth before the "
        "flight computer's sampler; 'auto': a quarter of autopilot.sample_rate_hz; 0 or "
        "null: none [Hz]"))


class Sensors(Strict):
    imu: Sensor | None = Field(None, description="the inertial unit (attitude)")
    rate_gyro: Sensor | None = Field(None, description="the rate gyro (rate)")


class FilterSection(Strict):
    wn_rad_s: Pos = Field(description="numerator natural frequency w_n [rad/s]")
    zeta_n: NonNeg = Field(description="numerator damping ratio zeta_n [1]")
    wd_rad_s: Pos = Field(description="denominator natural frequency w_d [rad/s]")
    zeta_d: Pos = Field(description="denominator damping ratio zeta_d [1]")


class Filters(Strict):
    attitude: list[FilterSection] = Field(default_factory=list,
        description="second-order sections of the attitude filter F_att (Eq. 20)")
    rate: list[FilterSection] = Field(default_factory=list,
        description="second-order sections of the rate filter F_rate (Eq. 20)")


class GainSchedule(Strict):
    time_s: list[NonNeg] = Field(min_length=1,
        description="flight times of the schedule points, increasing [s]")
    attitude: list[float] = Field(description="fin deflection per attitude error [rad/rad]")
    rate: list[float] = Field(description="[rad/(rad/s)] = [s]")
    integral: list[float] | None = Field(None, description="[1/s]")

    @model_validator(mode="after")
    def _n(self) -> GainSchedule:
        increasing("time_s", self.time_s)
        for k in ("attitude", "rate", "integral"):
            v = getattr(self, k)
            if v is not None and len(v) != len(self.time_s):
                raise ValueError(f"{k} must have one value per time_s entry")
        return self


class UpperModuleControl(Strict):
    """Attitude law of the upper module through the lateral jets.

    Commanded moment ``M_c = -(k_theta theta + k_q q)`` [N m]; the jets at
    ``effectors.lateral_jets.station_m`` deliver the lateral force ``F_c = M_c / L_c``
    (``L_c`` the jet station's distance forward of the CG), through a first-order lag.
    """

    attitude_gain_N_m_per_rad: NonNeg = Field(
        description="k_theta, commanded moment per attitude error [N m/rad]")
    rate_gain_N_m_s_per_rad: NonNeg = Field(description=(
        "k_q, commanded moment per rate error [N m s/rad]"))
    actuator_time_constant_s: NonNeg = Field(0.0, description="first-order lag of M_c [s]")
    disturbance_moment_N_m: float = Field(0.0, description="constant moment, e.g. from a "
                                          "thrust offset [N m]")


class Autopilot(Strict):
    sample_rate_hz: Annotated[float, Field(gt=0, le=MAX_SAMPLE_RATE_HZ)] = Field(
        50.0, description="flight computer sample rate, at most 10 kHz [Hz]")
    computation_delay_s: NonNeg = Field(0.0, description=(
        "computation delay of the flight computer [s]"))
    gains: GainSchedule | None = Field(None, description="fin gain schedule versus flight time")
    filters: Filters = Field(default_factory=Filters,
        description="bending filters of the attitude and rate channels")
    upper_module: UpperModuleControl | None = Field(None, description=(
        "the upper module's jet attitude law"))


class ModelTerms(Strict):
    """Switches of the pitch loop's bending coupling terms (physics/pitch_loop.py, "Model
    terms"; docs/margins.md, "Model terms and uncertainty")."""

    thrust_follower: bool = Field(True, description=(
        "the thrust tilted by the nozzle's bending slope acts on the modes and the rigid "
        "body [1]"))
    bending_aerodynamics: bool = Field(True, description=(
        "the normal force of the local angle of attack bending adds, at the centre of "
        "pressure and at the grid fins [1]"))
    slosh_bending: bool = Field(True, description=(
        "the slosh pendulums' hinge reactions on the modes, and the hinge's bending motion "
        "on the pendulums [1]"))
    nozzle_station_m: float | None = Field(None, description=(
        "x where the thrust acts (the nozzle throat); null: the aft end of the parts "
        "attached at each time [m]"))


#: Dispersion keys the linear model understands, with what each one scales or shifts.
DISPERSION_KEYS: dict[str, str] = {
    "mass": "vehicle mass (all parts) x (1 + d)",
    "cg": "CG station shifted by d x the vehicle's length",
    "pitch_inertia": "pitch inertia x (1 + d)",
    "normal_force_slope": "C_N_alpha x (1 + d)",
    "centre_of_pressure": "centre-of-pressure station shifted by d x the vehicle's length",
    "control_effectiveness": "delivered effector force x (1 + d) (allocation nominal)",
    "bending_frequency": "every bending frequency x (1 + d)",
    "mode_slope": "every sensor slope of every mode x (1 + d) alike (a blend's cancellation "
                  "survives it; use sensor_slope)",
    "sensor_slope": "each sensor unit's slope of each mode x (1 + d), one independent draw "
                    "(and vertex) per unit and mode: sensor_slope[<unit>,bending_<j>], "
                    "units named by their config key (imu, imu.blend, rate_gyro, "
                    "rate_gyro.blend; one station is one unit)",
    "effector_displacement": "the effector's displacement and slope of each mode x (1 + d), "
                             "one draw per mode: effector_displacement[bending_<j>]",
    "slosh_mass": "slosh pendulum masses x (1 + d), the liquid's total kept",
    "axial_force": "axial aerodynamic force C_A x (1 + d)",
    "structural_damping": "bending damping ratios x (1 + d)",
    "slosh_frequency": "slosh pendulum frequencies x (1 + d)",
    "slosh_damping": "slosh damping ratios x (1 + d)",
    "actuator_bandwidth": "actuator natural frequency (or 1/time constant) x (1 + d)",
    "delay": "the loop's pure delay x (1 + d)",
}


class Dispersion(Strict):
    """One dispersed parameter, as a fraction: d ~ N(0, sigma), U(-range, range), or N(0,
    sigma) truncated at +-truncation_sigmas sigma."""

    kind: Literal["normal", "uniform", "truncated_normal", "search"] = Field(
        description="distribution of the fraction d: normal, uniform, truncated_normal, or "
        "search (uniform over +-range_fraction, and the verdict scans search_points values "
        "of it for the worst instead of taking its two ends)")
    sigma_fraction: Annotated[float, Field(ge=0, lt=1)] | None = Field(
        None, description="normal, truncated_normal, below 1 [1]")
    range_fraction: Annotated[float, Field(ge=0, lt=1)] | None = Field(
        None, description="uniform half-width, below 1 (at 1 the dispersed quantity "
        "reaches zero) [1]")
    truncation_sigmas: Pos | None = Field(None, description="truncated_normal: |d| at most "
                                          "this many sigma [1]")
    search_points: Annotated[int, Field(ge=2, le=1001)] = Field(
        21, description="search: values scanned over [-range, +range], ends included [1]")

    @model_validator(mode="after")
    def _spread(self) -> Dispersion:
        if self.kind in ("normal", "truncated_normal") and self.sigma_fraction is None:
            raise ValueError(f"a {self.kind} dispersion needs sigma_fraction")
        if self.kind in ("uniform", "search") and self.range_fraction is None:
            raise ValueError(f"a {self.kind} dispersion needs range_fraction")
        if self.kind == "truncated_normal" and self.truncation_sigmas is None:
            raise ValueError("a truncated_normal dispersion needs truncation_sigmas")
        if self.kind == "truncated_normal" and self.sigma_fraction is not None and \
                self.truncation_sigmas is not None and \
                self.sigma_fraction * self.truncation_sigmas >= 1:
            raise ValueError(f"sigma_fraction x truncation_sigmas = "
                             f"{self.sigma_fraction * self.truncation_sigmas:g}: the "
                             "truncated fraction must stay below 1 (at 1 the dispersed "
                             "quantity reaches zero)")
        return self


class Correlation(Strict):
    """Correlation coefficient of the standard normals behind two dispersions (a Gaussian
    copula: each dispersion keeps its own distribution)."""

    a: str = Field(description="a dispersion key")
    b: str = Field(description="another dispersion key")
    rho: Annotated[float, Field(gt=-1, lt=1)] = Field(description="correlation [1]")


def check_correlations(keys: list[str], corr: list[Correlation]) -> list[Correlation]:
    """Every pair names two different dispersions once, and the correlation matrix is
    positive definite."""
    import numpy as np

    idx = {k: i for i, k in enumerate(keys)}
    m = np.eye(len(keys))
    seen = set()
    for c in corr:
        for k in (c.a, c.b):
            if k not in idx:
                raise ValueError(f"correlation {c.a}-{c.b}: '{k}' is not a dispersion here "
                                 f"(dispersions: {', '.join(keys) or 'none'})")
        pair = frozenset((c.a, c.b))
        if c.a == c.b or pair in seen:
            raise ValueError(f"correlation {c.a}-{c.b}: a pair of two different dispersions, "
                             "given once")
        seen.add(pair)
        m[idx[c.a], idx[c.b]] = m[idx[c.b], idx[c.a]] = c.rho
    if len(keys) and float(np.linalg.eigvalsh(m).min()) <= 1e-12:
        raise ValueError("the correlation matrix of the dispersions is not positive definite "
                         f"(smallest eigenvalue {float(np.linalg.eigvalsh(m).min()):.3g}); "
                         "lower some |rho|")
    return corr


#: Mission dispersions for the ascent (``trajectory``), with what each one scales.
MISSION_DISPERSION_KEYS: dict[str, str] = {
    "wind": "wind profile (east and north) x (1 + d)",
    "thrust": "every solid stage's vacuum thrust x (1 + d); propellant and burn time as "
              "given (the burnt mass follows the burn time): a total-impulse scatter",
    "isp": "every solid stage's and the upper module's vacuum Isp x (1 + d) (a solid "
           "thrust computed from the Isp scales with it; a thrust table does not)",
    "gust": "the flexible ascent's gust (analyses.trajectory.flexible.gust): its peak east "
            "and north components x (1 + d)",
    "gust_time": "the flexible ascent's gust: its start time_s x (1 + d)",
}


#: Dispersion keys that stand for one dispersion per member (``family[member]`` keys may be
#: given on their own to narrow one member: model/dispersions.py, expand_members).
MEMBER_FAMILIES = ("sensor_slope", "effector_displacement")


def known_dispersions(v: dict[str, Dispersion], keys: dict[str, str], what: str,
                       who: str) -> dict[str, Dispersion]:
    """``v`` unless it names a dispersion ``keys`` does not list (then a ValueError that
    lists the keys ``who`` understands)."""
    bad = [k for k in v if k not in keys and not (
        "[" in k and k.endswith("]") and k.split("[")[0] in MEMBER_FAMILIES
        and k.split("[")[0] in keys)]
    if bad:
        raise ValueError(f"unknown {what} {', '.join(map(repr, bad))}; {who} understands "
                         f"{', '.join(keys)}")
    return v


class Vehicle(Strict):
    name: str = Field(description="the vehicle's name")
    stages: list[Stage] = Field(default_factory=list, description="first entry burns first "
                                "(bottom stage); stations still from the nose")
    upper_module: UpperModule | None = Field(None, description="the liquid upper module")
    payload: Payload | None = Field(None, description="the payload")
    fairing: Fairing | None = Field(None, description="the fairing")
    point_masses: list[PointMass] = Field(default_factory=list,
        description="concentrated masses, each removed with its part")
    aerodynamics: Aerodynamics | None = Field(None, description=(
        "aerodynamic coefficients versus Mach number"))
    effectors: Effectors = Field(default_factory=Effectors,
        description="grid fins and lateral jets")
    sensors: Sensors = Field(default_factory=Sensors, description="inertial unit and rate gyro")
    autopilot: Autopilot = Field(default_factory=Autopilot,
        description="flight computer, gains and filters")
    dispersions: dict[str, Dispersion] = Field(
        default_factory=dict, description="keys: " + ", ".join(DISPERSION_KEYS))
    dispersion_correlations: list[Correlation] = Field(
        default_factory=list, description="correlated pairs of vehicle.dispersions")
    structural_damping_ratio: Annotated[float, Field(ge=0, lt=1)] = Field(
        0.005, description="bending modes, below 1 (a structure is underdamped) [1]")
    model_terms: ModelTerms = Field(default_factory=ModelTerms, description=(
        "switches of the bending coupling terms of the pitch loop"))


    @field_validator("dispersions")
    @classmethod
    def _known(cls, v: dict[str, Dispersion]) -> dict[str, Dispersion]:
        return known_dispersions(v, DISPERSION_KEYS, "dispersion", "the model")

    @model_validator(mode="after")
    def _correlations(self) -> Vehicle:
        check_correlations(list(self.dispersions), self.dispersion_correlations)
        return self
