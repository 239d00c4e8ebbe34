"""The vehicle's mass and thrust tables for the 6-DOF ascent: mass, CG, roll and pitch
inertia at the nodes of each flight phase (from the beam of :mod:`launcher_cli.model.mass`),
cached per vehicle, and the thrust of :func:`launcher_cli.model.vehicle.thrust_of` as node
tables for the compiled right-hand side."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from launcher_cli.config.checks import vehicle_parts
from launcher_cli.config.schema import ThrustTable, Vehicle
from launcher_cli.model.mass import beam_at, stage_times
from launcher_cli.physics.flight.compiled import CompiledFlight
from launcher_cli.physics.flight.reference import FlightModel
from launcher_cli.physics.massprops import mass_properties

__all__ = ["NODES_BURN", "NODES_COAST", "OTHER_PART_DIAMETER_M", "POINT_MASS_ROLL_GYRATION_M2",
           "NODES_SOLID", "part_diameters", "mass_row", "mass_table", "ThrustTableRows",
           "SOLID_TABLES_KEPT", "solid_tables", "thrust_table", "props_from_tables"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]
Model = FlightModel | CompiledFlight


# Parts that are neither a stage nor the upper module (payload, fairing) have no diameter
# key in the config: the shipped fairing's outer diameter [m] (configs/vehicles/
# small_solid.yaml, Vega-class fairing), used only for their share of the roll inertia.
OTHER_PART_DIAMETER_M = 2.6


# Roll inertia of a point mass (equipment, payload adapter) about the vehicle axis per kg
# [m^2]: a radius of gyration of 0.5 m (project assumption; roll is a minor axis here).
POINT_MASS_ROLL_GYRATION_M2 = 0.25


# Mass-property nodes per phase: solid-stage phases, the coast, the upper-module burn.
NODES_SOLID, NODES_COAST, NODES_BURN = 25, 2, 15


def part_diameters(v: Vehicle) -> list[tuple[float, float, float]]:
    """The outer diameter of each part, for the roll inertia of its beam segments.

    Parameters
    ----------
    v : Vehicle
        The vehicle config.

    Returns
    -------
    list of (float, float, float)
        Forward station [m], aft station [m] and diameter [m] of each part (a stage's or
        the upper module's diameter; ``OTHER_PART_DIAMETER_M`` for the others).
    """
    out = []
    for _, name, fwd, aft, _ in vehicle_parts(v):
        d = OTHER_PART_DIAMETER_M
        for s in v.stages:
            if s.name == name:
                d = s.diameter_m
        if v.upper_module is not None and name == v.upper_module.name:
            d = v.upper_module.diameter_m
        out.append((fwd, aft, d))
    return out


def mass_row(v: Vehicle, t: float, fills: list[float] | None,
             diam: list[tuple[float, float, float]]) -> tuple[float, ...]:
    """Mass properties of the whole vehicle at one flight time.

    Parameters
    ----------
    v : Vehicle
        The vehicle config.
    t : float
        Flight time [s].
    fills : list of float or None
        Fill fraction [1] of each upper-module tank (None: as loaded).
    diam : list of (float, float, float)
        :func:`part_diameters` of the vehicle (stations and diameters [m]).

    Returns
    -------
    tuple of float
        Mass [kg], centre-of-mass station [m], roll inertia [kg m^2] (solid discs of each
        segment at its part's radius, point masses at ``POINT_MASS_ROLL_GYRATION_M2``, the
        payload's own) and pitch inertia [kg m^2].
    """
    b = beam_at(v, t, tank_fill=fills)
    mp = mass_properties(b.segments, b.points)
    s = b.segments
    xm = 0.5 * (s.x0 + s.x1)
    ms = 0.5 * (s.m0 + s.m1) * (s.x1 - s.x0)
    rad = np.full(len(xm), 1.0)
    for fwd, aft, d in diam:
        rad[(xm >= fwd) & (xm <= aft)] = 0.5 * d
    i_roll = float(np.sum(0.5 * ms * rad**2) + np.sum(POINT_MASS_ROLL_GYRATION_M2 *
                                                      b.points.m) +
                   (v.payload.roll_inertia_kg_m2 if v.payload else 0.0))
    return mp.mass, mp.cg, i_roll, mp.pitch_inertia


def mass_table(v: Vehicle, t0: float, t1: float, n: int,
               diam: list[tuple[float, float, float]],
               fills_of: Callable[[float], list[float]] | None = None) -> tuple[F, F]:
    """:func:`mass_row` at ``n`` equally spaced times of one phase [t0, t1).

    Parameters
    ----------
    v : Vehicle
        The vehicle config.
    t0, t1 : float
        Start and end of the phase [s]; the row at ``t1`` is taken just before it (the
        phase's own configuration, not the next one's).
    n : int
        Number of nodes.
    diam : list of (float, float, float)
        :func:`part_diameters` of the vehicle.
    fills_of : callable, optional
        Tank fill fractions [1] at a time [s] (None: as loaded).

    Returns
    -------
    ts : ndarray
        The node times [s], shape (n,).
    rows : ndarray
        Mass [kg], CG station [m], roll and pitch inertia [kg m^2] at each node, (n, 4).
    """
    ts = np.linspace(t0, t1, n)
    rows = np.array([mass_row(v, t if t < t1 else t1 - 1e-9 * max(1, t1), None if fills_of is
                            None else fills_of(t), diam) for t in ts])
    return ts, rows
ThrustTableRows = list[tuple[float, float, float, F, F]]


# The solid phases' mass tables of the last few vehicles flown (key: the vehicle's JSON
# and the phase edges): repeated ascents of one vehicle (the shooting's, the benchmark's)
# build them once (250 beam models, ~0.1-0.2 s).  A campaign's dispersed vehicles differ in
# their JSON, so each sample builds its own.
_SOLID_TABLES: OrderedDict[tuple[str, tuple[float, ...]], list] = OrderedDict()
SOLID_TABLES_KEPT = 8


def solid_tables(v: Vehicle, edges: list[float], diam) -> list:
    """(a, b, nodes, rows) of every solid phase [a, b) (read-only arrays; cached).

    Parameters
    ----------
    v : Vehicle
        The vehicle config.
    edges : list of float
        The phases' edges [s], increasing (the scheduled events up to the last solid
        burn-out).
    diam : list of (float, float, float)
        :func:`part_diameters` of the vehicle [m].

    Returns
    -------
    list of (float, float, ndarray, ndarray)
        Per phase: its start and end [s], ``NODES_SOLID`` node times [s] and the rows of
        :func:`mass_table` (mass [kg], CG station [m], roll and pitch inertia [kg m^2]).
    """
    key = (v.model_dump_json(), tuple(edges))
    if key in _SOLID_TABLES:
        _SOLID_TABLES.move_to_end(key)
        return list(_SOLID_TABLES[key])
    tables = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        ts, rows = mass_table(v, a, b, NODES_SOLID, diam)
        ts.flags.writeable = rows.flags.writeable = False
        tables.append((a, b, ts, rows))
    _SOLID_TABLES[key] = tables
    while len(_SOLID_TABLES) > SOLID_TABLES_KEPT:
        _SOLID_TABLES.popitem(last=False)
    return list(tables)


def thrust_table(v: Vehicle, thrust: Callable[[float], tuple[float, float]]
                  ) -> ThrustTableRows:
    """``thrust_of(v)`` as per-stage node tables for the compiled path: the nodes of each
    stage's thrust table (or its burn), the values from ``thrust`` itself; checked against
    it on a fine grid (tests/unit/test_trajectory.py).

    Parameters
    ----------
    v : Vehicle
        The vehicle config (the stages' thrust tables and stage times).
    thrust : callable
        ``thrust(t)``: vacuum thrust [N] and nozzle exit area [m^2] at flight time ``t``
        [s] (:func:`launcher_cli.model.vehicle.thrust_of`).

    Returns
    -------
    list of (float, float, float, ndarray, ndarray)
        Per burning stage: ignition and burn-out [s], nozzle exit area [m^2], node times
        [s] from ignition and the vacuum thrust [N] at them.
    """
    out = []
    for s, st in zip(v.stages, stage_times(v), strict=True):
        tt = s.motor.thrust_vac_N
        burn = st.burnout - st.ignition
        if burn <= 0:
            continue
        nodes = np.asarray(tt.time_s, float) if isinstance(tt, ThrustTable) else np.array(
            [0.0, burn])
        vals = np.zeros(len(nodes))
        for k, x in enumerate(nodes):
            if x < burn or k == 0:
                vals[k] = thrust(st.ignition + float(x))[0]
                continue
            # a node at or after burn-out: on the line through the previous node and the
            # midpoint towards burn-out (the thrust is linear between nodes)
            x0 = nodes[k - 1]
            mid = 0.5 * (x0 + min(float(x), burn))
            vals[k] = vals[k - 1] if mid <= x0 else vals[k - 1] + (
                thrust(st.ignition + mid)[0] - vals[k - 1]) * (x - x0) / (mid - x0)
        out.append((st.ignition, st.burnout, thrust(st.ignition)[1], nodes, vals))
    return out


def props_from_tables(tables, t: float) -> tuple[float, float, float, float]:
    """Mass, CG, roll and transverse inertia at t from per-phase tables (a phase holds
    [a, b); past the last phase its last row).

    Parameters
    ----------
    tables : list of (float, float, ndarray, ndarray)
        Per phase [a, b) [s]: node times [s] and rows (mass [kg], CG station [m], roll and
        pitch inertia [kg m^2]), as :func:`solid_tables`.
    t : float
        Flight time [s].

    Returns
    -------
    mass : float
        Mass [kg].
    cg : float
        CG station [m].
    roll_inertia : float
        Roll inertia [kg m^2].
    pitch_inertia : float
        Transverse (pitch) inertia [kg m^2].
    """
    k = 0
    for i, (a, b, _, _) in enumerate(tables):
        if a <= t:
            k = i
        if a <= t < b:
            break
    _, _, ts, rows = tables[k]
    return (float(np.interp(t, ts, rows[:, 0])), float(np.interp(t, ts, rows[:, 1])),
            float(np.interp(t, ts, rows[:, 2])), float(np.interp(t, ts, rows[:, 3])))
