"""The settings of ``margins`` (flight-point table, requirements, dispersions' cases,
verification) and ``filter-opt`` in the config schema (``analyses.margins:``,
``analyses.filter_opt:``).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from launcher_cli.config.schema_base import (
    MAX_SLICES,
    SPEED_OF_SOUND_RANGE_M_S,
    Fraction,
    NonNeg,
    Pos,
    Seed,
    Strict,
    increasing,
    ordered_bounds,
)
from launcher_cli.config.schema_vehicle import Filters

__all__ = [
    "FlightPointTable", "MarginRequirements", "MarginsSettings", "FilterOptWeights",
    "FilterOptPareto", "FilterOptSettings",
]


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
        increasing("time_s", self.time_s)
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
        return None if v is None else increasing("times_s", v)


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
    gain_points_s: list[NonNeg] = Field(
        default_factory=list, description="new vehicle.autopilot.gains points at these "
        "flight times [s], increasing, none at an existing point's time (e.g. below the "
        "schedule's first point, before which it holds that point's gains); each starts at "
        "the schedule's value there and is free with free_gains or by name in free, "
        "'gains.i.attitude' indexing the merged schedule. The design's gains.yaml holds the "
        "merged schedule")
    gain_points_start: dict[Literal["attitude", "rate", "integral"], list[float]] = Field(
        default_factory=dict, description="the start gains of the gain_points_s points, one "
        "per point, per kind (attitude [rad/rad], rate [s], integral [1/s]; a kind not given "
        "starts at the schedule's value there)")
    gain_bounds: dict[Literal["attitude", "rate", "integral"], list[NonNeg]] = Field(
        default_factory=dict, description="bounds [x_l, x_u] of every free gain of that kind "
        "without its own (attitude [rad/rad], rate [s], integral [1/s]), in place of "
        "gain_bounds_factor for that kind")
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
        return ordered_bounds(str(info.field_name), v, strict=False)

    @field_validator("bounds")
    @classmethod
    def _each_lo_hi(cls, v: dict[str, list[float]]) -> dict[str, list[float]]:
        for name, b in v.items():
            ordered_bounds(f"bounds.{name}", b, strict=False)
        return v

    @field_validator("gain_bounds")
    @classmethod
    def _gain_lo_hi(cls, v: dict[str, list[float]]) -> dict[str, list[float]]:
        for name, b in v.items():
            if len(b) != 2:
                raise ValueError(f"gain_bounds.{name}: give [x_l, x_u]")
            ordered_bounds(f"gain_bounds.{name}", b, strict=False)
        return v

    @field_validator("gain_points_s")
    @classmethod
    def _points_increasing(cls, v: list[float]) -> list[float]:
        increasing("gain_points_s", v)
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
