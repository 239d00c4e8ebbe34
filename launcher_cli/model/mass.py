"""Turn a vehicle config and a flight time into the physics layer's beam and mass arrays.

The mass distribution at time t: the structure tables of the parts still attached (stages
not yet separated, the fairing before jettison, the upper module), the solid propellant left
in each stage spread uniformly over its grain, the liquid in each upper-module tank as a
point mass at the liquid's CG (rotary inertia of the frozen slug), the payload and the
configured point masses of attached parts.  Stages separate at burn-out plus their
separation delay (see :func:`launcher_cli.physics.propulsion.stage_sequence`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from launcher_cli.config.checks import vehicle_parts
from launcher_cli.config.schema import Stage, StructureTable, Tank, ThrustTable, Vehicle
from launcher_cli.errors import ConfigError
from launcher_cli.physics.beam import PointMasses, Segments
from launcher_cli.physics.propulsion import StageTimes, burned_fraction, stage_sequence

if TYPE_CHECKING:
    from launcher_cli.config import LoadedConfig

__all__ = ["BeamModel", "stage_times", "beam_at", "default_mode_times", "tank_liquid",
           "time_domains", "TimeDomains", "check_times"]


@dataclass(frozen=True)
class BeamModel:
    """The vehicle's beam at one flight time (:func:`beam_at`).

    Attributes
    ----------
    time : float
        Flight time [s].
    segments : Segments
        The beam segments of the attached parts: stations [m], line mass [kg/m], bending
        stiffness [N m^2], and the shear stiffness [N] where every table gives one.

    points : PointMasses
        The point masses: station [m], mass [kg], rotary inertia [kg m^2].
    point_names : list of str
        Each point mass's name (``payload``, ``liquid:<tank>``, configured names).
    parts : list of str
        The attached parts, nose first.
    """

    time: float
    segments: Segments
    points: PointMasses
    point_names: list[str]
    parts: list[str]

    @property
    def x_range(self) -> tuple[float, float]:
        """Forward and aft station [m] of the attached beam."""
        return self.segments.start, self.segments.end


def stage_times(v: Vehicle) -> list[StageTimes]:
    """Ignition, burn-out and separation times of each solid stage.

    Parameters
    ----------
    v : Vehicle
        The vehicle config: each stage's burn time, ignition delay and separation delay [s].

    Returns
    -------
    list of StageTimes
        One per stage, in flight order, times [s] from stage-1 ignition (t = 0).
    """
    return stage_sequence([float(s.motor.burn_time_s or 0.0) for s in v.stages],
                          [s.motor.ignition_delay_s for s in v.stages],
                          [s.motor.separation_delay_s for s in v.stages])


def default_mode_times(v: Vehicle) -> list[float]:
    """Lift-off and each stage's burn-out.

    Parameters
    ----------
    v : Vehicle
        The vehicle config.

    Returns
    -------
    list of float
        ``0`` and each solid stage's burn-out time [s].
    """
    return [0.0] + [st.burnout for st in stage_times(v)]


@dataclass(frozen=True)
class TimeDomains:
    """The flight times [s] each model of the vehicle covers, known from the config alone
    (the stage timeline), so that ``validate`` and every run apply one rule.

    ``conditions_end``: the last solid burn-out.  The pitch-plane flight conditions (speed,
    dynamic pressure, Mach, thrust, mass properties of the ascent tables) end there: after it
    the upper composite coasts and burns outside the fin and jet phases.  ``mass_end``: the
    last event of the mass model, the last solid separation or the fairing jettison, later of
    the two; after it the modes model's vehicle no longer changes (the upper-module tanks are
    held at their loaded fill, the circularisation burn is not modelled there).

    Attributes
    ----------
    conditions_end : float
        End of the flight conditions [s], the last solid burn-out.
    mass_end : float
        End of the mass model's changes [s].
    """

    conditions_end: float
    mass_end: float


def time_domains(v: Vehicle) -> TimeDomains | None:
    """The time domains of the vehicle's models (None for a vehicle without solid stages,
    whose models do not change with flight time).

    Parameters
    ----------
    v : Vehicle
        The vehicle config: each stage's burn time, ignition and separation delays [s], the
        fairing's jettison time [s].

    Returns
    -------
    TimeDomains or None
        The last solid burn-out and the last mass event [s] from stage-1 ignition (t = 0).
    """
    times = stage_times(v)
    if not times:
        return None
    last = [times[-1].separation] + ([v.fairing.jettison_time_s] if v.fairing else [])
    return TimeDomains(times[-1].burnout, max(last))


def check_times(loaded: LoadedConfig, times: list[float] | None, *key: str,
                model: str = "conditions") -> None:
    """Refuse a flight time beyond the part of the flight a model covers (the one rule of
    ``validate`` and every run, from the stage timeline alone:
    :func:`launcher_cli.model.mass.time_domains`).

    Parameters
    ----------
    loaded : LoadedConfig
        The config (its vehicle; a vehicle without solid stages has no timeline and any time
        is accepted).
    times : list of float or None
        The times [s] (None: the defaults, inside by construction).
    *key : str
        The config path of the times, named in the error.
    model : {"conditions", "mass"}
        "conditions": the pitch-plane flight conditions, which end at the last solid
        burn-out; "mass": the modes model's mass timeline, which ends at the last separation.

    Raises
    ------
    ConfigError
        Naming the file, the key and line (or the ``--set``), the time and the domain.
    """
    v = loaded.config.vehicle
    dom = None if v is None or not times else time_domains(v)
    if dom is None:
        return
    if model == "conditions":
        end = dom.conditions_end
        what = (f"the last solid burn-out ({end:g} s), where the flight conditions of the "
                "pitch-plane model end")
    else:
        end = dom.mass_end
        what = (f"the last separation ({end:g} s), after which the modes model's vehicle "
                "does not change (its upper-module tanks stay at their loaded fill)")
    for x in times or []:
        if x > end + 1e-9:
            raise ConfigError(f"{loaded.where(*key)}: {'.'.join(key)}: t = {x:g} s is after "
                              f"{what}; give times from 0 to {end:g} s")


def _table_segments(t: StructureTable) -> list[list[float]]:
    x = t.station_m
    m = t.mass_per_length_kg_m
    ei = t.EI_N_m2
    ga = t.shear_stiffness_N or [np.inf] * len(x)
    ri = t.rotary_inertia_per_length_kg_m or [0.0] * len(x)
    return [[x[i], x[i + 1], m[i], m[i + 1], ei[i], ei[i + 1], ga[i], ga[i + 1], ri[i],
             ri[i + 1]] for i in range(len(x) - 1)]


def _split(rows: list[list[float]], at: float) -> list[list[float]]:
    out = []
    for r in rows:
        x0, x1 = r[0], r[1]
        if x0 < at < x1:
            s = (at - x0) / (x1 - x0)
            mid = [a + s * (b - a) if np.isfinite(a) else a for a, b in zip(r[2::2], r[3::2],
                                                                             strict=True)]
            left = [x0, at]
            right = [at, x1]
            for k, val in enumerate(mid):
                left += [r[2 + 2 * k], val]
                right += [val, r[3 + 2 * k]]
            out += [left, right]
        else:
            out.append(r)
    return out


def _add_line_mass(rows: list[list[float]], a: float, b: float, q: float) -> list[list[float]]:
    rows = _split(_split(rows, a), b)
    for r in rows:
        if r[0] >= a - 1e-12 and r[1] <= b + 1e-12:
            r[2] += q
            r[3] += q
    return rows


def tank_liquid(t: Tank, fill: float) -> tuple[float, float, float]:
    """Liquid mass [kg], CG station [m] and frozen transverse inertia [kg m^2] at a fill.

    Parameters
    ----------
    t : Tank
        The tank config (radius, height and bottom station [m], density [kg/m^3]).
    fill : float
        Fill fraction of the tank's height [1].

    Returns
    -------
    mass : float
        Liquid mass [kg] of the cylinder of liquid.
    cg : float
        Its centre-of-mass station [m] (stations grow aft).
    inertia : float
        Its transverse inertia about its own centre of mass [kg m^2], the liquid frozen
        (solid cylinder).
    """
    h = fill * t.height_m
    mass = t.density_kg_m3 * np.pi * t.radius_m**2 * h
    cg = t.bottom_station_m - 0.5 * h
    inertia = mass * (3 * t.radius_m**2 + h**2) / 12.0
    return float(mass), float(cg), float(inertia)


def _stage_propellant_left(s: Stage, st: StageTimes, t: float) -> float:
    tt = s.motor.thrust_vac_N
    if isinstance(tt, ThrustTable):
        f = burned_fraction(t - st.ignition, float(s.motor.burn_time_s or 0.0),
                            np.asarray(tt.time_s), np.asarray(tt.thrust_N))
    else:
        f = burned_fraction(t - st.ignition, float(s.motor.burn_time_s or 0.0))
    return s.propellant_mass_kg * (1.0 - f)


def beam_at(v: Vehicle, t: float, tank_fill: list[float] | None = None) -> BeamModel:
    """The beam (segments and point masses) of the vehicle at flight time ``t`` [s].

    ``tank_fill`` overrides the upper-module tanks' fill fractions (default: as loaded).

    Parameters
    ----------
    v : Vehicle
        The vehicle config (structure tables, grains and propellant [kg], point masses,
        payload, tanks, stage times).
    t : float
        Flight time [s].
    tank_fill : list of float, optional
        Fill fraction [1] of each upper-module tank, in config order; None or empty: as
        loaded.

    Returns
    -------
    BeamModel
        The parts attached at ``t`` with the solid propellant left spread over each grain,
        the liquids, payload and point masses.

    Raises
    ------
    ValueError
        When no part is attached at ``t``, or ``tank_fill`` does not give one fill per
        tank.
    """
    times = stage_times(v)
    attached = set()
    for _, name, _, _, _ in vehicle_parts(v):
        attached.add(name)
    if v.fairing is not None and t >= v.fairing.jettison_time_s:
        attached.discard("fairing")
    for s, st in zip(v.stages, times, strict=True):
        if t >= st.separation:
            attached.discard(s.name)
    rows: list[list[float]] = []
    parts = []
    for _, name, _, _, table in vehicle_parts(v):
        if name not in attached:
            continue
        parts.append(name)
        part_rows = _table_segments(table)
        for s, st in zip(v.stages, times, strict=True):
            if s.name == name:
                left = _stage_propellant_left(s, st, t)
                if left > 0:
                    g0 = s.grain.forward_station_m if s.grain else s.forward_station_m
                    g1 = s.grain.aft_station_m if s.grain else s.aft_station_m
                    part_rows = _add_line_mass(part_rows, g0, g1, left / (g1 - g0))
        rows += part_rows
    if not rows:
        raise ValueError(f"no part of the vehicle is attached at t = {t} s")
    a = np.array(rows, dtype=float)
    timo = bool(np.all(np.isfinite(a[:, 6:8])))
    seg = Segments(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5],
                   a[:, 6] if timo else None, a[:, 7] if timo else None,
                   a[:, 8] if np.any(a[:, 8:10]) else None,
                   a[:, 9] if np.any(a[:, 8:10]) else None)
    px, pm, pi, names = [], [], [], []
    for p in v.point_masses:
        if p.part in attached or p.part == "payload":
            px.append(p.station_m)
            pm.append(p.mass_kg)
            pi.append(p.rotary_inertia_kg_m2)
            names.append(p.name)
    if v.payload is not None:
        px.append(v.payload.cg_station_m)
        pm.append(v.payload.mass_kg)
        pi.append(v.payload.pitch_inertia_kg_m2)
        names.append("payload")
    if v.upper_module is not None:
        fills = tank_fill or [tk.fill_fraction for tk in v.upper_module.tanks]
        for tk, fill in zip(v.upper_module.tanks, fills, strict=True):
            mass, cg, inertia = tank_liquid(tk, fill)
            if mass > 0:
                px.append(cg)
                pm.append(mass)
                pi.append(inertia)
                names.append(f"liquid:{tk.name}")
    pts = PointMasses(np.array(px, dtype=float), np.array(pm, dtype=float),
                      np.array(pi, dtype=float))
    return BeamModel(float(t), seg, pts, names, parts)
