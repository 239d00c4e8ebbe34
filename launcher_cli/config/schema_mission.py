"""The mission's part of the config schema: launch site, target orbit, guidance, attitude
control, wind, atmosphere and the mission dispersions (``mission:``).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from launcher_cli.config.schema_base import NonNeg, Pos, Strict, increasing, ordered_bounds
from launcher_cli.config.schema_vehicle import (
    MISSION_DISPERSION_KEYS,
    Correlation,
    Dispersion,
    check_correlations,
    known_dispersions,
)

__all__ = [
    "LaunchSite", "TargetOrbit", "Guidance", "AttitudeControl", "Wind", "AtmosphereSettings",
    "Mission",
]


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

    vertical_rise_s: NonNeg = Field(8.0, description="end of the vertical rise, from stage-1 "
                                    "ignition (t = 0) [s]")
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
        return ordered_bounds("pitch_rate_bounds_deg_s", v)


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
        increasing("altitude_m", self.altitude_m)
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
        return known_dispersions(v, MISSION_DISPERSION_KEYS, "mission dispersion",
                                  "the ascent")

    @model_validator(mode="after")
    def _correlations(self) -> Mission:
        check_correlations(list(self.dispersions), self.dispersion_correlations)
        return self
