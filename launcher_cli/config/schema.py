"""Typed config schema (pydantic v2).  Units are in every key name or field description.

Axis convention (one for the whole tool): x is the station along the vehicle axis, measured
from the nose tip of the lift-off vehicle (x = 0), positive aft, in metres.  The pitch plane
is (x, z) with z down; pitch angle theta is positive nose up; a lateral displacement or
mode shape is positive in +z... (see docs/conventions.md).  Angles in config keys ending in
``_deg`` are degrees and are converted to radians on entry to the physics layer; every other
quantity is SI.

The sections live in their own modules (:mod:`launcher_cli.config.schema_base`,
``schema_vehicle``, ``schema_mission``, ``schema_analyses``, ``schema_margins``); this
module re-exports every name and holds the top of the tree, :class:`Analyses` and
:class:`Config`, so ``from launcher_cli.config.schema import X`` finds any model.
"""

from __future__ import annotations

from pydantic import Field

from launcher_cli.config.schema_analyses import (  # noqa: F401  (re-exported)
    ActuatorSettings,
    BenchmarkPlant,
    CaseSettings,
    CommandProfile,
    DispersionCases,
    Excitation,
    ExpressionPlantConfig,
    FlexibleSettings,
    Gust,
    HopfSettings,
    LauncherPlant,
    LoopPerturbation,
    ModesSettings,
    PathPoint,
    SdreFosSettings,
    SensorErrors,
    SensorSettings,
    TrajectorySettings,
)
from launcher_cli.config.schema_base import (  # noqa: F401  (re-exported)
    MAX_SAMPLE_RATE_HZ,
    MAX_SEED,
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
from launcher_cli.config.schema_margins import (  # noqa: F401  (re-exported)
    FilterOptPareto,
    FilterOptSettings,
    FilterOptWeights,
    FlightPointTable,
    MarginRequirements,
    MarginsSettings,
)
from launcher_cli.config.schema_mission import (  # noqa: F401  (re-exported)
    AtmosphereSettings,
    AttitudeControl,
    Guidance,
    LaunchSite,
    Mission,
    TargetOrbit,
    Wind,
)
from launcher_cli.config.schema_vehicle import (  # noqa: F401  (re-exported)
    DISPERSION_KEYS,
    MEMBER_FAMILIES,
    MISSION_DISPERSION_KEYS,
    Aerodynamics,
    Autopilot,
    Correlation,
    Dispersion,
    Effectors,
    Engine,
    Fairing,
    Filters,
    FilterSection,
    GainSchedule,
    Grain,
    GridFins,
    LateralJets,
    ModelTerms,
    Motor,
    Payload,
    PendulumTable,
    PointMass,
    SecondOrderActuator,
    Sensor,
    SensorBlend,
    Sensors,
    Stage,
    StructureTable,
    Tank,
    ThrustTable,
    UpperModule,
    UpperModuleControl,
    Vehicle,
    check_correlations,
    known_dispersions,
)

__all__ = [
    "Strict", "StructureTable", "Motor", "ThrustTable", "Stage", "Tank", "PendulumTable",
    "UpperModule", "Payload", "Fairing", "PointMass", "Aerodynamics", "Effectors", "Sensors",
    "Autopilot", "Vehicle", "Mission", "ModesSettings", "Analyses", "Config",
    "MarginsSettings", "MarginRequirements", "FlightPointTable", "DISPERSION_KEYS",
    "MISSION_DISPERSION_KEYS", "Correlation", "Dispersion", "ModelTerms",
    "FilterOptSettings", "FilterOptWeights",
]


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
