"""The settings of ``modes``, ``hopf-locus``, ``sdre-fos-sim`` and ``trajectory`` (with its
flexible model, excitation and loop perturbation) in the config schema
(``analyses.<section>:``).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from launcher_cli.config.schema_base import MAX_SLICES, NonNeg, Pos, Seed, Strict, increasing
from launcher_cli.config.schema_margins import FlightPointTable

__all__ = [
    "ModesSettings", "PathPoint", "HopfSettings", "BenchmarkPlant", "LauncherPlant",
    "ExpressionPlantConfig", "CommandProfile", "ActuatorSettings", "SensorSettings",
    "CaseSettings", "DispersionCases", "SdreFosSettings", "Gust", "SensorErrors", "Excitation",
    "LoopPerturbation", "FlexibleSettings", "TrajectorySettings",
]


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
        return None if v is None else increasing("times_s", v)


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
        increasing("time_s", self.time_s)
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
                      "are rtol times 1 km, 1 m/s, 1e-2 (quaternion), 1e-2 rad/s, 1e-2 rad, "
                      "100 N m (the jets' valve) [1]")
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
