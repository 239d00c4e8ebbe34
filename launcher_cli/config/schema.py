"""Typed config schema (pydantic v2).  Units are in every key name or field description.

Axis convention (one for the whole tool): x is the station along the vehicle axis, measured
from the nose tip of the lift-off vehicle (x = 0), positive aft, in metres.  The pitch plane
is (x, z) with z down; pitch angle theta is positive nose up; a lateral displacement or
mode shape is positive in +z... (see docs/conventions.md).  Angles in config keys ending in
``_deg`` are degrees and are converted to radians on entry to the physics layer; every other
quantity is SI.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

__all__ = [
    "Strict", "StructureTable", "Motor", "ThrustTable", "Stage", "Tank", "PendulumTable",
    "UpperModule", "Payload", "Fairing", "PointMass", "Aerodynamics", "Effectors", "Sensors",
    "Autopilot", "Vehicle", "Mission", "ModesSettings", "Analyses", "Config",
    "MarginsSettings", "MarginRequirements", "FlightPointTable", "DISPERSION_KEYS",
    "MISSION_DISPERSION_KEYS", "Correlation", "Dispersion", "ModelTerms",
    "FilterOptSettings", "FilterOptWeights",
]

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(ge=0, le=1)]
#: a seed of numpy's SeedSequence (and of scipy's legacy RandomState): 0 .. 2**32 - 1
MAX_SEED = 2**32 - 1
Seed = Annotated[int, Field(ge=0, le=MAX_SEED)]
#: most time slices of an analysis: each is a full model (mesh, modes, loops) to build
MAX_SLICES = 500
#: the flight computer's fastest sample rate: the sampled loop's state and the frequency
#: grids up to its Nyquist frequency grow with it [Hz]
MAX_SAMPLE_RATE_HZ = 10_000.0
#: the speed of sound a flight-point table's velocity / Mach may imply: the US76
#: atmosphere's 275..340 m/s below 86 km, with margin for a warmer or colder day [m/s]
SPEED_OF_SOUND_RANGE_M_S = (200.0, 450.0)


class Strict(BaseModel):
    """Every config model: unknown keys are errors, numbers finite, and types strict (pydantic
    strict mode: ``true`` is not an integer, ``"0.05"`` is not a number; an integer is
    accepted where a float is expected)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True,
                              populate_by_name=True, strict=True)


def _ordered_bounds(name: str, b: list[float], strict: bool = True) -> list[float]:
    """A [lower, upper] pair: lower below upper (or equal, a fixed value, if not strict)."""
    if len(b) == 2 and ((b[0] >= b[1]) if strict else (b[0] > b[1])):
        raise ValueError(f"{name}: x_l = {b[0]} {'>=' if strict else '>'} x_u = {b[1]}: the "
                         "lower bound must be below the upper")
    return b


def _increasing(name: str, xs: list[float], strict: bool = True) -> list[float]:
    for a, b in zip(xs, xs[1:], strict=False):
        if (b <= a) if strict else (b < a):
            raise ValueError(f"{name} must be {'strictly ' if strict else ''}increasing "
                             f"({a} is followed by {b})")
    return xs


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
        return _increasing("station_m", v)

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
        return _increasing("time_s (a thrust table must be monotonic in time)", v)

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
        _increasing("fill_fraction", self.fill_fraction)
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
        _increasing("mach", self.mach)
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
        return _increasing("time_s", v)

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
        _increasing("time_s", self.time_s)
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


def _check_correlations(keys: list[str], corr: list[Correlation]) -> list[Correlation]:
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


def _known_dispersions(v: dict[str, Dispersion], keys: dict[str, str], what: str,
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
        return _known_dispersions(v, DISPERSION_KEYS, "dispersion", "the model")

    @model_validator(mode="after")
    def _correlations(self) -> Vehicle:
        _check_correlations(list(self.dispersions), self.dispersion_correlations)
        return self


class LaunchSite(Strict):
    latitude_deg: Annotated[float, Field(ge=-90, le=90)] = Field(
        5.236, description="geodetic latitude of the pad [deg]")
    longitude_deg: Annotated[float, Field(ge=-180, le=360)] = Field(
        -52.775, description="longitude of the pad, east positive [deg]")
    altitude_m: float = Field(0.0, description="altitude of the pad [m]")
    azimuth_deg: Annotated[float, Field(ge=0, le=360)] = Field(
        352.0, description="launch azimuth, Earth-relative, from north towards east [deg]")


class TargetOrbit(Strict):
    apogee_altitude_m: Pos = Field(700e3, description="apogee altitude [m]")
    perigee_altitude_m: Pos = Field(700e3, description="perigee altitude [m]")
    inclination_deg: Annotated[float, Field(ge=0, le=180)] = Field(98.2, description=(
        "inclination [deg]"))

    @model_validator(mode="after")
    def _apsides(self) -> TargetOrbit:
        if self.apogee_altitude_m < self.perigee_altitude_m:
            raise ValueError(f"apogee_altitude_m = {self.apogee_altitude_m} m is below "
                             f"perigee_altitude_m = {self.perigee_altitude_m} m (the apogee "
                             "is the orbit's highest point)")
        return self


class Guidance(Strict):
    """Vertical rise, pitch kick, gravity turn through stage 1, then a linear pitch
    programme (inertial, from the flight-path angle at stage-1 burn-out) to the last solid
    burn-out, whose rate is solved for the target apogee unless given."""

    vertical_rise_s: NonNeg = Field(8.0, description="from lift-off [s]")
    pitch_kick_deg: NonNeg = Field(3.0, description="pitch-over angle of the kick [deg]")
    kick_duration_s: Pos = Field(6.0, description="duration of the kick [s]")
    upper_pitch_rate_deg_s: float | None = Field(
        None, description="pitch rate of the programme [deg/s]; null: solved for apogee")
    pitch_rate_bounds_deg_s: list[float] = Field(default_factory=lambda: [-1.0, 0.3],
                                                 min_length=2, max_length=2,
        description="bracket of the solved programme pitch rate [deg/s]")

    @field_validator("pitch_rate_bounds_deg_s")
    @classmethod
    def _bracket(cls, v: list[float]) -> list[float]:
        return _ordered_bounds("pitch_rate_bounds_deg_s", v)


class AttitudeControl(Strict):
    natural_frequency_rad_s: Pos = Field(3.0, description="pitch and yaw attitude loop [rad/s]")
    damping_ratio: Pos = Field(0.8, description=(
        "damping ratio of the pitch and yaw attitude loop [1]"))
    roll_natural_frequency_rad_s: Pos = Field(2.0, description=(
        "natural frequency of the roll loop [rad/s]"))


class Wind(Strict):
    altitude_m: list[float] = Field(min_length=2,
        description="altitudes of the profile, increasing [m]")
    east_m_s: list[float] = Field(description=(
        "east component of the wind velocity at each altitude [m/s]"))
    north_m_s: list[float] = Field(description=(
        "north component of the wind velocity at each altitude [m/s]"))

    @model_validator(mode="after")
    def _n(self) -> Wind:
        _increasing("altitude_m", self.altitude_m)
        if len(self.east_m_s) != len(self.altitude_m) or \
                len(self.north_m_s) != len(self.altitude_m):
            raise ValueError("east_m_s and north_m_s need one value per altitude")
        return self


class AtmosphereSettings(Strict):
    model: Literal["us76"] = Field("us76", description="the atmosphere model (US76)")
    wind: Wind | None = Field(None, description="wind versus altitude; none: still air")


class Mission(Strict):
    launch_site: LaunchSite = Field(default_factory=LaunchSite,
        description="the pad and launch azimuth")
    target_orbit: TargetOrbit = Field(default_factory=TargetOrbit, description="the target orbit")
    guidance: Guidance = Field(default_factory=Guidance, description="the ascent guidance")
    attitude_control: AttitudeControl = Field(default_factory=AttitudeControl,
        description="the PD attitude law of the jet phases")
    atmosphere: AtmosphereSettings = Field(default_factory=AtmosphereSettings,
        description="atmosphere and wind")
    dispersions: dict[str, Dispersion] = Field(
        default_factory=dict, description="ascent dispersions (trajectory --monte-carlo); "
        "keys: " + ", ".join(MISSION_DISPERSION_KEYS))
    dispersion_correlations: list[Correlation] = Field(
        default_factory=list, description="correlated pairs of mission.dispersions")

    @field_validator("dispersions")
    @classmethod
    def _known(cls, v: dict[str, Dispersion]) -> dict[str, Dispersion]:
        return _known_dispersions(v, MISSION_DISPERSION_KEYS, "mission dispersion",
                                  "the ascent")

    @model_validator(mode="after")
    def _correlations(self) -> Mission:
        _check_correlations(list(self.dispersions), self.dispersion_correlations)
        return self


class ModesSettings(Strict):
    times_s: list[NonNeg] | None = Field(
        None, max_length=MAX_SLICES,
        description="flight times [s]; default lift-off and each stage's burn-out")
    times_from: Literal["trajectory"] | None = Field(
        None, description="'trajectory': fly the ascent and take the flight-condition times "
        "(analyses.trajectory) instead of times_s")
    n_modes: Annotated[int, Field(ge=1, le=50)] = Field(4, description=(
        "bending modes per time slice [1]"))
    element_length_m: Pos = Field(0.15, description="target element length [m]")
    theory: Literal["euler-bernoulli", "timoshenko"] = Field(
        "euler-bernoulli", description=(
        "beam theory: euler-bernoulli or timoshenko (needs shear_stiffness_N)"))

    @field_validator("times_s")
    @classmethod
    def _t(cls, v: list[float] | None) -> list[float] | None:
        return None if v is None else _increasing("times_s", v)


class PathPoint(Strict):
    eps: list[float] = Field(min_length=2, max_length=2,
                             description="fill fractions (epsilon_1, epsilon_2) [1]")
    duration_s: NonNeg = Field(0.0, description="time to reach this point from the previous [s]")

    @field_validator("eps")
    @classmethod
    def _in_square(cls, v: list[float]) -> list[float]:
        for e in v:
            if not 0.0 <= e <= 1.0:
                raise ValueError(f"epsilon {e}: a path must stay in the square [0, 1] x [0, 1]")
        return v


class HopfSettings(Strict):
    """Slosh-vehicle stability over the fill fractions of the two tanks."""

    grid: Annotated[int, Field(ge=5, le=401)] = Field(
        41, description="stability-map points per axis [1]")
    seed_grid: Annotated[int, Field(ge=3, le=201)] = Field(
        21, description="coarse scan (boundary and interior lines) for seeding branches [1]")
    step: Pos = Field(0.02, description="initial continuation step in epsilon [1]")
    max_step: Pos = Field(0.05, description="largest continuation step in epsilon [1]")
    min_step: Pos = Field(1e-5, description="smallest continuation step in epsilon [1]")
    tolerance: Pos = Field(1e-9, description="|Re lambda| < tolerance |lambda| at each point [1]")
    max_points: Annotated[int, Field(ge=10, le=100_000)] = Field(
        4000, description="most points per branch [1]")
    eps_floor: Annotated[float, Field(gt=0, lt=0.5)] = Field(
        0.01, description="below it the SP-106 pendulum geometry is frozen [1]")
    time_s: NonNeg | None = Field(None, description="flight time of the upper-module phase "
                                  "[s]; default after the last separation and jettison")
    path: list[PathPoint] = Field(default_factory=list, description="drain-out path")
    initial_slosh_rad: list[float] = Field(default_factory=lambda: [0.01, 0.01],
                                           description="slosh angles at t = 0 [rad]")
    simulation_points: Annotated[int, Field(ge=10, le=1_000_000)] = Field(
        4000, description="output points of the drain-out simulation [1]")

    @field_validator("path")
    @classmethod
    def _drains(cls, v: list[PathPoint]) -> list[PathPoint]:
        for i, (a, b) in enumerate(zip(v, v[1:], strict=False)):
            for k in (0, 1):
                if b.eps[k] > a.eps[k]:
                    raise ValueError(f"path[{i + 1}]: tank {k + 1} goes from epsilon "
                                     f"{a.eps[k]} to {b.eps[k]}: a drain-out path never "
                                     "refills a tank (each fill fraction non-increasing)")
        return v


class BenchmarkPlant(Strict):
    kind: Literal["benchmark"] = Field(description=(
        "'benchmark': the Mracek-Cloutier pitch-plane benchmark"))


class LauncherPlant(Strict):
    """The vehicle's rigid pitch plane with drift (states theta, drift_velocity, q) frozen at
    a flight point of the ascent; its physics from the shared flight-point model."""

    kind: Literal["launcher"] = Field(description="'launcher': the vehicle's rigid pitch plane")
    time_s: NonNeg | None = Field(None, description="flight time of the flight point [s]; "
                                  "give this or 'at'")
    at: Literal["max_qbar"] | None = Field(None, description="the flight point of maximum "
                                           "dynamic pressure (default when time_s is absent)")
    flight_points: FlightPointTable | None = Field(
        None, description="flight conditions given directly instead of the ascent flown by "
        "'trajectory' (or a --trajectory results file)")

    @model_validator(mode="after")
    def _one(self) -> LauncherPlant:
        if self.time_s is not None and self.at is not None:
            raise ValueError("give time_s or at, not both")
        return self


class ExpressionPlantConfig(Strict):
    """A user plant: drift f(x), input matrix B(x) and SDC A(x) as expressions."""

    kind: Literal["expressions"] = Field(description="'expressions': a user plant")
    states: list[str] = Field(min_length=1, description="state names")
    inputs: list[str] = Field(min_length=1, description="input names")
    constants: dict[str, float] = Field(default_factory=dict,
        description="named constants of the expressions (SI) [SI]")
    f: list[str] = Field(description="drift f(x), one expression per state")
    B: list[list[str]] = Field(description="input matrix B(x), expressions (states x inputs)")
    A: list[list[str]] = Field(description=(
        "SDC matrix A(x) with A(x) x = f(x), expressions (states x states)"))
    aero_constants: list[str] = Field(default_factory=list, description="constants that "
                                      "the cases' aero_scale multiplies in the truth plant")
    alpha_state: str | None = Field(None, description="state tracked by the command; none: "
                                    "regulation to the origin")


class CommandProfile(Strict):
    time_s: list[NonNeg] = Field(min_length=1,
        description="times of the command steps, increasing [s]")
    alpha_rad: list[float] | None = Field(None, description="commanded angle of attack "
                                          "(benchmark, expression plants) [rad]")
    theta_rad: list[float] | None = Field(None, description="commanded pitch attitude "
                                          "(launcher) [rad]")
    interpolation: Literal["previous", "linear"] = Field(
        "previous", description="between command times: 'previous' (steps) or 'linear'")

    @model_validator(mode="after")
    def _n(self) -> CommandProfile:
        _increasing("time_s", self.time_s)
        if (self.alpha_rad is None) == (self.theta_rad is None):
            raise ValueError("give alpha_rad or theta_rad (one of them)")
        if len(self.values) != len(self.time_s):
            raise ValueError("the command must have one value per time_s entry")
        return self

    @property
    def values(self) -> list[float]:
        v = self.alpha_rad if self.alpha_rad is not None else self.theta_rad
        assert v is not None
        return v


class ActuatorSettings(Strict):
    natural_frequency_rad_s: Pos | None = Field(150.0, description="null: ideal actuator [rad/s]")
    damping_ratio: Pos = Field(0.7, description="damping ratio [1]")
    max_deflection_deg: list[Pos] = Field(default_factory=lambda: [20.0],
                                          description="one per input [deg]")
    max_rate_deg_s: Pos = Field(300.0, description="rate limit [deg/s]")
    delay_s: NonNeg = Field(0.0, description="pure delay of the actuator [s]")
    max_input: list[Pos] | None = Field(None, description="input limits in SI (rad for "
                                        "fins, 1 for a jet throttle); replaces "
                                        "max_deflection_deg [rad or 1]")


class SensorSettings(Strict):
    noise_sigma: list[NonNeg] | None = Field(None, description="per output, SI units [SI unit "
                                             "of each output]")
    bias: list[float] | None = Field(None, description="bias per output [SI unit of each output]")
    quantum: list[NonNeg] | None = Field(
        None, description="quantisation step per output [SI unit of each output]")


class CaseSettings(Strict):
    aero_scale: Pos = Field(1.0, description="truth-plant aerodynamics / nominal [1]")
    noise: bool = Field(False, description="sensor noise on in this case")


class DispersionCases(Strict):
    n: Annotated[int, Field(ge=0, le=10000)] = Field(
        0, description="seeded cases drawn from vehicle.dispersions (launcher plant) [1]")


class SdreFosSettings(Strict):
    plant: BenchmarkPlant | LauncherPlant | ExpressionPlantConfig = Field(
        discriminator="kind", description="the plant: benchmark, launcher or expressions (by kind)")
    initial_state: list[float] = Field(description="initial state, SI per state [SI]")
    duration_s: Pos = Field(4.0, description="simulated time [s]")
    period_s: Pos = Field(0.02, description="control period T [s]")
    subintervals: Annotated[int, Field(ge=1, le=100)] = Field(
        4, description="FOS samples per period N [1]")
    integration_step_s: Pos | None = Field(None, description="RK4 step of the truth plant; "
                                           "default Delta / 5; Delta must be a multiple [s]")
    outputs: list[str] = Field(min_length=1, description="measured states")
    Q_diag: list[float] | None = Field(
        None, description="diagonal of the state weight Q [(SI unit of each state)^-2]")
    Q: list[list[float]] | None = Field(None, description=(
        "state weight matrix Q [(SI unit of each state)^-2]"))
    R: list[list[float]] | float = Field(
        6.0e3, description="input weight R, scalar or matrix [(SI unit of each input)^-2]")
    Q_diag_expr: list[str] | None = Field(None, description="state-dependent diagonal Q(x)")
    R_diag_expr: list[str] | None = Field(
        None, description="state-dependent diagonal R(x), one expression per input")
    command: CommandProfile | None = Field(None, description=(
        "the commanded profile; none: regulation"))
    actuator: ActuatorSettings = Field(default_factory=ActuatorSettings,
        description="the truth plant's actuator")
    sensors: SensorSettings = Field(default_factory=SensorSettings,
        description="the truth plant's sensor errors")
    seed: Seed = Field(0, description="seed of the sensor noise and dispersion cases "
                       "(0 .. 2^32 - 1) [1]")
    cases: dict[str, CaseSettings] = Field(default_factory=lambda: {
        "nominal": CaseSettings(), "aero_150": CaseSettings(aero_scale=1.5),
        "aero_50": CaseSettings(aero_scale=0.5)}, description="truth-plant cases by name")
    dispersion: DispersionCases = Field(default_factory=DispersionCases,
        description="dispersed cases drawn from vehicle.dispersions")
    settle_band_rad: Pos = Field(0.005, description="settling band of the tracked state [rad]")
    controller_actuator_model: bool | None = Field(
        None, description="the controller's SDC carries the truth's second-order actuator "
        "(position and rate per input, exactly), so FOS estimates them; default: on where "
        "the actuator is not ideal")
    fos_actuator_states: Literal["commands", "outputs"] = Field(
        "commands", description="with controller_actuator_model: where the estimate of the "
        "modelled actuator's states comes from: 'commands' (propagated by the actuator "
        "model from the commands sent; FOS rebuilds the plant's states from the outputs "
        "given them) or 'outputs' (FOS rebuilds them from the output samples too)")
    actuator_state_weight: NonNeg = Field(1.0, description="Q weight of the modelled "
                                          "actuator states (positions [rad^-2] and rates "
                                          "[(rad/s)^-2])")
    integral: bool | Pos = Field(False, description="integral action on the tracked state: "
                                 "true (weight: the tracked state's Q entry [s^-2]) or the "
                                 "Q weight of the integral [(unit s)^-2]; the plant's "
                                 "scheduling states (benchmark: mach, gamma) then leave the "
                                 "Riccati model; false: the paper's regulation about the "
                                 "trim point")


class Gust(Strict):
    """A discrete 1-cosine gust (and an optional linear shear) added to the mission wind in
    the flexible ascent."""

    time_s: NonNeg = Field(description="start of the gust [s] (flight time)")
    duration_s: Pos = Field(description="duration of the 1-cosine gust [s]")
    east_m_s: float = Field(0.0, description="peak east component of the gust [m/s]")
    north_m_s: float = Field(0.0, description="peak north component of the gust [m/s]")
    shear_per_m: float = Field(0.0, description="linear shear along the gust's direction "
                               "above shear_altitude_m, 0: none [m/s per m]")
    shear_altitude_m: float = Field(0.0, description="altitude where the shear starts [m]")


class SensorErrors(Strict):
    """Errors of the flexible ascent's sensed signals, added to what the flight computer
    reads at each sample (after the sensors' lags and anti-alias filters): a constant bias
    and a white Gaussian noise per channel (drawn from ``seed``, independent per sample,
    channel and plane)."""

    imu_bias_deg: list[float] = Field([0.0, 0.0], min_length=2, max_length=2, description=(
        "attitude reading's bias, [pitch, yaw] plane [deg]"))
    gyro_bias_deg_s: list[float] = Field([0.0, 0.0], min_length=2, max_length=2,
                                         description="rate reading's bias, [pitch, yaw] "
                                         "plane [deg/s]")
    imu_noise_deg: NonNeg = Field(0.0, description="standard deviation of the attitude "
                                  "reading's noise, each sample [deg]")
    gyro_noise_deg_s: NonNeg = Field(0.0, description="standard deviation of the rate "
                                     "reading's noise, each sample [deg/s]")
    seed: int = Field(0, ge=0, description="seed of the noise's random generator [1]")


class Excitation(Strict):
    """The frequency-response probe of the flexible ascent: a multi-sine added to the pitch
    actuator command (the sampled computer's output, before the actuator and its delays)
    over [start_s, end_s]; the broken-loop response there is identified from the flown
    signals (docs/trajectory.md)."""

    start_s: NonNeg = Field(description="start of the excitation (flight time) [s]")
    end_s: Pos = Field(description="end of the excitation (flight time) [s]")
    frequencies_rad_s: list[Pos] = Field(min_length=1, max_length=16, description=(
        "the multi-sine's frequencies, each with at least one whole period in the window "
        "after the settling period (one period of the lowest) [rad/s]"))
    amplitude_deg: Pos = Field(0.1, description="amplitude of each sinusoid [deg]")

    @model_validator(mode="after")
    def _window(self) -> Excitation:
        if self.end_s <= self.start_s:
            raise ValueError("end_s must be after start_s")
        return self


class LoopPerturbation(Strict):
    """The margin probe of the flexible ascent: over [start_s, end_s] the pitch actuator
    command is the computer's output times gain_scale, delayed by extra_delay_s more
    (docs/trajectory.md)."""

    start_s: NonNeg = Field(description="start of the perturbation (flight time) [s]")
    end_s: Pos = Field(description="end of the perturbation (flight time) [s]")
    gain_scale: Pos = Field(1.0, description="factor on the pitch command [1]")
    extra_delay_s: NonNeg = Field(0.0, description="delay added to the pitch command [s]")

    @model_validator(mode="after")
    def _window(self) -> LoopPerturbation:
        if self.end_s <= self.start_s:
            raise ValueError("end_s must be after start_s")
        return self


class FlexibleSettings(Strict):
    """The flexible ascent's model (``analyses.trajectory.model: flexible``): stage 1 flown
    with the bending modes, the slosh pendulums, the second-order fin actuators, the sensors
    at their stations and the sampled flight computer (docs/trajectory.md)."""

    n_modes: Annotated[int, Field(ge=0, le=20)] = Field(
        4, description="bending modes per lateral plane, at most 20 [1]")
    element_length_m: Annotated[float, Field(ge=0.01)] = Field(
        0.15, description="beam element length of the modes, at least 0.01 m [m]")
    mode_interval_s: Annotated[float, Field(ge=0.5)] = Field(
        5.0, description="interval, at least 0.5 s, of the flight times at which "
                                 "the modes and pendulums are computed (interpolated "
                                 "between) [s]")
    slosh: bool = Field(True, description="the tanks' slosh pendulums (SP-106) [1]")
    steps_per_sample: int | None = Field(None, ge=1, le=1000, description="RK4 steps "
                                         "(at most 1000) per flight "
                                         "computer sample; default: h w <= 0.5 on the "
                                         "fastest mode, actuator and anti-alias filter, h / "
                                         "tau <= 1 on the sensor lags [1]")
    prewarp: bool = Field(True, description="the filters' bilinear transforms prewarped at "
                          "each section's numerator frequency, as margins' sampled loop [1]")
    gust: Gust | None = Field(None, description="a discrete gust and shear; none: the "
                              "mission wind only")
    load_stations_m: list[float] = Field(default_factory=list, description="stations of "
                                         "the bending-moment output [m]")
    sensor_errors: SensorErrors | None = Field(None, description="bias and noise of the "
                                               "sensed signals; none: exact sensors")


class TrajectorySettings(Strict):
    rtol: Pos = Field(1e-9, description="DOP853 relative tolerance; the absolute tolerances "
                      "are rtol times 1 km, 1 m/s, 1e-2 (quaternion), 1e-2 rad/s, 1e-2 rad [1]")
    max_step_s: Annotated[float, Field(ge=1e-3)] = Field(
        2.0, description="largest integration step, at least 1 ms [s]")
    shooting_rtol: Pos = Field(1e-7, description="tolerance of the apogee-shooting runs [1]")
    flight_condition_times_s: list[NonNeg] | None = Field(
        None, max_length=MAX_SLICES,
        description="default: every flight_condition_interval_s to stage-1 burn-out, "
        "and max qbar [s]")
    flight_condition_interval_s: Annotated[float, Field(ge=0.5)] = Field(
        5.0, description="interval of the default flight-condition times [s]")
    output_interval_s: Annotated[float, Field(ge=0.01)] = Field(
        0.5, description="time-history sampling, at least 0.01 s [s]")
    model: Literal["rigid", "flexible"] = Field(
        "rigid", description="rigid: the 6-DOF with first-order fin lags and the continuous "
        "fin law (fast, for orbit campaigns); flexible: stage 1 with the bending modes, "
        "slosh, actuators, sensors and the sampled flight computer [1]")
    flexible: FlexibleSettings = Field(default_factory=FlexibleSettings,
                                       description="the flexible model's settings")
    excitation: Excitation | None = Field(
        None, description="frequency-response probe of the flexible ascent (model: "
        "flexible); none: no excitation")
    loop_perturbation: LoopPerturbation | None = Field(
        None, description="margin probe of the flexible ascent (model: flexible): gain "
        "and delay at the pitch actuator command over a window; none: the nominal loop")


class FlightPointTable(Strict):
    """Flight conditions given directly, for users without a trajectory."""

    time_s: list[NonNeg] = Field(min_length=1, max_length=MAX_SLICES,
                                 description="flight time [s]")
    velocity_m_s: list[Pos] = Field(description="air-relative speed [m/s]")
    dynamic_pressure_Pa: list[NonNeg] = Field(description="[Pa]")
    mach: list[NonNeg] = Field(description="[1]")
    thrust_N: list[NonNeg] | None = Field(None, description="[N]; default the vacuum thrust "
                                          "of the burning stage")

    @model_validator(mode="after")
    def _n(self) -> FlightPointTable:
        _increasing("time_s", self.time_s)
        for k in ("velocity_m_s", "dynamic_pressure_Pa", "mach", "thrust_N"):
            v = getattr(self, k)
            if v is not None and len(v) != len(self.time_s):
                raise ValueError(f"{k} must have one value per time_s entry")
        lo, hi = SPEED_OF_SOUND_RANGE_M_S
        for i, (v, m) in enumerate(zip(self.velocity_m_s, self.mach, strict=True)):
            if m > 0.05 and not lo <= v / m <= hi:
                raise ValueError(f"entry {i}: velocity_m_s {v} at mach {m} is a speed of "
                                 f"sound of {v / m:.1f} m/s, outside {lo:g}..{hi:g} m/s (the "
                                 "US76 atmosphere's, with margin): velocity and Mach disagree")
        return self


class MarginRequirements(Strict):
    """Stability-margin requirements (common practice: REFERENCES.md, D-CASES)."""

    aero_gain_margin_db: NonNeg = Field(6.0, description="low-frequency gain reduction, "
                                        "at least 0 [dB]")
    rigid_gain_margin_db: NonNeg = Field(6.0, description="rigid-body gain increase, at "
                                         "least 0 [dB]")
    phase_margin_deg: Annotated[float, Field(ge=0, le=180)] = Field(
        30.0, description="rigid-body phase margin, 0 .. 180 [deg]")
    delay_margin_s: NonNeg = Field(0.1, description="extra loop delay tolerated [s]")
    delay_margin_crossings: Literal["rigid", "all"] = Field(
        "rigid", description="which gain crossings the delay margin is judged at: 'rigid' "
        "the rigid-body and drift crossings (a phase-stabilised slosh or bending mode is "
        "judged by mode_phase_margin_deg), 'all' every crossing")
    mode_peak_gain_db: Annotated[float, Field(le=0)] = Field(
        -6.0, description="gain-stabilised mode peak |L| at most, at most 0 (a mode above "
        "0 dB is not gain-stabilised) [dB]")
    mode_phase_margin_deg: Annotated[float, Field(ge=0, le=180)] = Field(
        30.0, description="phase-stabilised mode phase margin at least, 0 .. 180 [deg]")


class MarginsSettings(Strict):
    """Frequency-domain stability of the pitch loop over flight time and dispersions."""

    times_s: list[NonNeg] | None = Field(
        None, max_length=MAX_SLICES,
        description="flight times [s]; default the whole fin phase (from the time the "
        "vehicle reaches start_speed_m_s to stage-1 burn-out) every slice_spacing_s or "
        "closer, refined near the limits; or flight_points.time_s")
    slice_spacing_s: Annotated[float, Field(ge=0.25, le=60)] = Field(
        2.0, description="largest spacing of the default slices over the fin phase, "
        "0.25 to 60 s (at most 500 slices) [s]")
    start_speed_m_s: Pos = Field(
        30.0, description="the default slices start when the vehicle's air-relative speed "
        "reaches this (the linear model's angle of attack theta + z'/V is undefined at "
        "lift-off) [m/s]")
    refine_levels: Annotated[int, Field(ge=0, le=4)] = Field(
        1, description="halvings of the slice spacing where a verdict changes between two "
        "slices or a worst-case margin lies within refine_fraction of its limit [1]")
    refine_fraction: Annotated[float, Field(ge=0, le=1)] = Field(
        0.05, description="a worst-case margin within this fraction of its limit (of "
        "|limit|) is near it [1]")
    flight_points: FlightPointTable | None = Field(
        None, description="conditions given directly instead of flying the ascent")
    n_modes: Annotated[int, Field(ge=0, le=20)] = Field(
        2, description="bending modes in the loop [1]")
    element_length_m: Pos = Field(0.15, description="beam element length for the modes [m]")
    slosh: bool = Field(True, description="slosh pendulums of the upper-module tanks")
    drift: bool = Field(True, description="lateral drift z' in the rigid body")
    vertices: bool = Field(True, description="the vertex cases of vehicle.dispersions: each "
                           "dispersion's extremes (or scan points) one at a time, and every "
                           "corner of vertex_corners")
    vertex_corners: list[str] = Field(
        ["mass", "normal_force_slope", "control_effectiveness", "bending_frequency"],
        max_length=10, description="dispersions whose 2^m corners are all judged (those that "
        "interact in the rigid-body margins; names of vehicle.dispersions, others ignored) [1]")
    max_vertices: Annotated[int, Field(ge=1, le=4096)] = Field(256, description=(
        "most dispersion vertex cases [1]"))
    normal_vertex_sigmas: Pos = Field(3.0, description="a normal dispersion's vertex at "
                                      "+-this many sigma [1]")
    monte_carlo: Annotated[int, Field(ge=0, le=100000)] = Field(
        0, description="dispersed Monte Carlo cases [1]")
    seed: Seed = Field(0, description="seed of the Monte Carlo cases (0 .. 2^32 - 1) [1]")
    campaign_engine: Literal["exact", "batched"] = Field(
        "exact", description="margins --monte-carlo: 'exact' evaluates each sample as a "
        "margins case; 'batched' each chunk's loops at once (batch_margins, stability from a "
        "Pade delay, no disk margin)")
    mode_band: Annotated[float, Field(gt=0, le=1)] = Field(
        0.25, description="a crossing within a factor (1 + band) of a mode's frequency "
        "belongs to that mode [1]")
    discrete: bool = Field(True, description="also the exact sampled-loop margins")
    verify: Annotated[int, Field(ge=0, le=1000000)] = Field(
        0, description="out-of-sample verification: vehicles drawn from the dispersions and "
        "judged at every slice on the batched sampled engine (0: none) [1]")
    verify_seed: Seed = Field(1, description="seed of the verification vehicles (their own "
                             "stream, disjoint from the Monte Carlo design cases) [1]")
    max_failure_probability: Annotated[float, Field(gt=0, lt=1)] = Field(
        0.0027, description="largest acceptable 95 % upper Clopper-Pearson bound on the "
        "probability that a vehicle fails a requirement at some slice [1]")
    plot_times_s: list[NonNeg] | None = Field(
        None, max_length=MAX_SLICES,
        description="flight times of the Bode/Nichols plots, each judged as a slice of its own "
        "(added where it is not one) [s]; default the max-qbar slice")
    requirements: MarginRequirements = Field(default_factory=MarginRequirements,
        description="the stability-margin requirements")

    @field_validator("times_s")
    @classmethod
    def _t(cls, v: list[float] | None) -> list[float] | None:
        return None if v is None else _increasing("times_s", v)


class FilterOptWeights(Strict):
    """Weights of the normalised requirement excesses in the scalarised objective [1]."""

    aero_gain_margin: NonNeg = Field(1.0, description=(
        "weight of the aerodynamic gain margin requirement [1]"))
    rigid_gain_margin: NonNeg = Field(1.0, description=(
        "weight of the rigid-body gain margin requirement [1]"))
    phase_margin: NonNeg = Field(1.0, description=(
        "weight of the rigid-body phase margin requirement [1]"))
    delay_margin: NonNeg = Field(1.0, description="the delay requirement, whichever margin "
                                 "it judges (rigid_delay_margin or delay_margin) [1]")
    modes: NonNeg = Field(1.0, description="every bending and slosh mode's requirement [1]")
    violation: Pos = Field(10.0, description="factor on a missed requirement over a surplus [1]")
    stability: Pos = Field(100.0, description="per unstable design case, as a fraction [1]")
    rigid_effect: Pos = Field(10.0, description="C2 (phase lag, gain change) excess [1]")


class FilterOptPareto(Strict):
    """The Pareto front of competing objectives by NSGA-II (pymoo)."""

    objectives: list[Literal["rigid_phase_margin", "bending_attenuation", "filter_lag"]] = \
        Field(["rigid_phase_margin", "bending_attenuation", "filter_lag"], min_length=2,
              description="objectives of the front (each minimised: minus the worst rigid "
              "phase margin [deg], the worst bending peak [dB], the worst filter lag at the "
              "rigid crossovers [deg])")
    pop_size: Annotated[int, Field(ge=4, le=1000)] = Field(
        24, description="NSGA-II population [1]")
    n_gen: Annotated[int, Field(ge=1, le=10000)] = Field(
        10, description="NSGA-II generations [1]")


class FilterOptSettings(Strict):
    """Bending-filter design by constrained optimisation (paper Sec. VI-A, Eqs. 20-21)."""

    times_s: list[NonNeg] | None = Field(
        None, description="the design slices' flight times [s] (kept apart from the "
        "slices that judge the design: margins' whole-phase grid); default "
        "analyses.margins.times_s, or margins' slices")
    n_sections: Annotated[int, Field(ge=0, le=6)] = Field(
        1, description="N: F_att has N sections, F_rate N + 1 [1]")
    initial: Filters | None = Field(None, description="start design; default "
                                    "vehicle.autopilot.filters (padded with unit sections)")
    free: list[str] | None = Field(None, description="free parameters, e.g. "
                                   "'attitude.0.wn_rad_s' or 'gains.3.rate'; default every "
                                   "filter coefficient")
    free_gains: bool = Field(False, description="also free the attitude, rate (and integral, "
                             "if scheduled) gains of every vehicle.autopilot.gains point a "
                             "design slice interpolates")
    gain_bounds_factor: list[Pos] = Field(
        [0.5, 2.0], min_length=2, max_length=2, description="bounds of a free gain without "
        "its own: [x_l, x_u] times its initial (shipped) value [1]")
    frequency_bounds_rad_s: list[Pos] = Field([5.0, 200.0], min_length=2, max_length=2,
                                              description="bounds of every w_n, w_d [rad/s]")
    zeta_n_bounds: list[Pos] = Field([0.005, 1.5], min_length=2, max_length=2,
                                     description="bounds of every numerator damping [1]")
    zeta_d_bounds: list[Pos] = Field([0.05, 1.5], min_length=2, max_length=2,
                                     description="bounds of every denominator damping [1]")
    bounds: dict[str, list[Pos]] = Field(
        default_factory=dict, description="per-parameter bounds [x_l, x_u] (SI) overriding "
        "the three above")

    @field_validator("gain_bounds_factor", "frequency_bounds_rad_s", "zeta_n_bounds",
                     "zeta_d_bounds")
    @classmethod
    def _lo_hi(cls, v: list[float], info: ValidationInfo) -> list[float]:
        return _ordered_bounds(str(info.field_name), v, strict=False)

    @field_validator("bounds")
    @classmethod
    def _each_lo_hi(cls, v: dict[str, list[float]]) -> dict[str, list[float]]:
        for name, b in v.items():
            _ordered_bounds(f"bounds.{name}", b, strict=False)
        return v
    max_phase_lag_deg: NonNeg = Field(10.0, description="C2: filter phase lag at every "
                                      "design case's rigid crossover at most [deg]")
    max_gain_change_db: NonNeg = Field(1.0, description="C2: |filter gain| there at most [dB]")
    bending_sweep_fraction: NonNeg | None = Field(
        None, description="every bending frequency swept over +-this fraction; default the "
        "bending_frequency dispersion's vertex (0.15 without one) [1]")
    bending_sweep_points: Annotated[int, Field(ge=1, le=21)] = Field(
        3, description="bending frequencies per design case over the sweep [1]")
    objective: Literal["weighted_sum", "closest"] = Field(
        "weighted_sum", description="weighted_sum: the paper's weighted sum of each "
        "requirement's worst normalised excess on the batched continuous loop; closest: the "
        "worst normalised shortfall [1] (a requirement's shortfall in its units over its "
        "limit: dB / 6 dB, deg / 30 deg, s / 0.1 s as shipped) over every design case and "
        "requirement, judged as margins judges a case (the sampled loop): the closest design "
        "to the verdict (docs/filter-opt.md)")
    weights: FilterOptWeights = Field(default_factory=FilterOptWeights,
        description="weights of the objective")
    surplus_cap: NonNeg = Field(0.5, description="a normalised surplus beyond this earns "
                                "nothing [1]")
    pareto_weights: list[Fraction] = Field(
        [0.2, 0.5, 0.8], description="weight on the rigid-body margins (1 - w on the modes) "
        "of each point of the Pareto sweep [1]")
    pareto: FilterOptPareto | None = Field(
        None, description="the Pareto front by NSGA-II (pymoo) over the same design "
        "variables and design cases; none: only the weighted-sum sweep")
    seed: Seed = Field(0, description="seed of differential_evolution (and NSGA-II) (0 .. "
                       "2^32 - 1) [1]")
    popsize: Annotated[int, Field(ge=2, le=100)] = Field(
        6, description="differential_evolution population per free parameter [1]")
    maxiter: Annotated[int, Field(ge=0, le=10000)] = Field(
        40, description="differential_evolution generations [1]")
    polish_maxiter: Annotated[int, Field(ge=0, le=10000)] = Field(
        30, description="SLSQP iterations of the polish (and of each Pareto point) [1]")
    tol: Pos = Field(1e-3, description="differential_evolution relative tolerance [1]")
    stop_when_feasible: bool = Field(
        False, description="end the global stage at the first generation whose best design "
        "meets every requirement and C2 (the polish still follows); the time to a feasible "
        "design, as the benchmark measures it")
    check_cases: list[dict[str, float]] = Field(
        [{"bending_frequency": -0.3}, {"bending_frequency": 0.3}],
        description="cases outside the design set (dispersion key -> fraction), evaluated on "
        "the final design at every slice [1]")


class Analyses(Strict):
    modes: ModesSettings = Field(default_factory=ModesSettings,
        description="settings of lvdyn modes")
    trajectory: TrajectorySettings = Field(default_factory=TrajectorySettings,
        description="settings of lvdyn trajectory")
    hopf: HopfSettings = Field(default_factory=HopfSettings,
        description="settings of lvdyn hopf-locus")
    sdre_fos: SdreFosSettings | None = Field(
        None, description="settings of lvdyn sdre-fos-sim (required by it)")
    margins: MarginsSettings = Field(default_factory=MarginsSettings,
        description="settings of lvdyn margins")
    filter_opt: FilterOptSettings = Field(default_factory=FilterOptSettings,
        description="settings of lvdyn filter-opt")


class Config(Strict):
    vehicle: Vehicle | None = Field(
        None, description="the vehicle (often an include: vehicle: vehicles/NAME.yaml)")
    mission: Mission = Field(default_factory=Mission,
        description="launch site, target orbit, guidance, atmosphere")
    analyses: Analyses = Field(default_factory=Analyses, description="one section per analysis")
