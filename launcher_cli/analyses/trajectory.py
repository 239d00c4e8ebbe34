"""``lvdyn trajectory``: 6-DOF ascent of the launcher and the flight conditions of the others.

Mission profile (the paper's introduction): the three solid stages put the upper composite
on an elliptic orbit whose apogee is the target altitude, it coasts to apogee, and the
upper module circularises there.  The flight is flown as phases, each a function returning
its segments and end state:

1. :func:`_fly_stage1`: release from the hold-down, vertical rise, pitch kick, gravity turn
   to stage-1 burn-out;
2. :func:`_solve_pitch_rate`: the pitch programme's rate (brentq) for the target apogee;
3. :func:`_fly_solid_upper`: the pitch programme to the last solid burn-out;
4. :func:`_fly_coast`: the upper composite coasts to apogee;
5. :func:`_fly_circularisation`: the upper module burns centred on apogee.

The guidance laws are :mod:`launcher_cli.physics.guidance`; the right-hand side is the
compiled :mod:`launcher_cli.physics.flight_fast` (``reference=True``: the readable
:func:`launcher_cli.physics.flight.rhs`, the same physics, kept for the tests and the
benchmark), flown by the compiled DOP853 loop of
:mod:`launcher_cli.physics.flight_integrator` (``integrator="scipy"``: scipy's
``solve_ivp``, the reference integrator).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from launcher_cli.analyses.common import AnalysisResult, require_vehicle
from launcher_cli.config import LoadedConfig
from launcher_cli.config.checks import vehicle_parts
from launcher_cli.config.schema import Config, ThrustTable, Vehicle
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.model.mass import beam_at, stage_times
from launcher_cli.model.vehicle import grid_fins, lateral_jets, thrust_of
from launcher_cli.physics.atmosphere import us76
from launcher_cli.physics.earth import MU, OMEGA_E, enu_basis, launch_state, orbit_elements
from launcher_cli.physics.flight import FlightModel, dcm_to_quat, derived, quat_to_dcm, rhs
from launcher_cli.physics.flight_fast import CompiledFlight, compile_flight
from launcher_cli.physics.flight_integrator import (
    EVENT_APOGEE,
    EVENT_CIRCULAR,
    EVENT_NONE,
    STATUS_TOO_SMALL,
    dop853,
)
from launcher_cli.physics.guidance import (
    AscentLaw,
    CircularisationLaw,
    CoastLaw,
    GuidanceLaw,
    PitchProgramme,
    target_plane_normal,
    v_go,
)
from launcher_cli.physics.massprops import mass_properties
from launcher_cli.physics.propulsion import G0

__all__ = ["TrajectoryResult", "TrajectoryHistory", "Segment", "fly", "flight_conditions",
           "history", "run", "build_mission", "target_plane_normal"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]
Model = FlightModel | CompiledFlight

# ----------------------------------------------------------------------------- constants
# Parts that are neither a stage nor the upper module (payload, fairing) have no diameter
# key in the config: the shipped fairing's outer diameter [m] (configs/vehicles/
# small_solid.yaml, Vega-class fairing), used only for their share of the roll inertia.
OTHER_PART_DIAMETER_M = 2.6
# Roll inertia of a point mass (equipment, payload adapter) about the vehicle axis per kg
# [m^2]: a radius of gyration of 0.5 m (project assumption; roll is a minor axis here).
POINT_MASS_ROLL_GYRATION_M2 = 0.25
# The ground-impact event fires 50 m below the ellipsoid (project choice: clear of the pad
# altitude and of the geodetic closed form's millimetre noise near the surface).
GROUND_MARGIN_M = 50.0
# Sea-level pressure of US76 [Pa] (101325), for the hold-down release test.
P_SEA_LEVEL = us76(0.0).pressure
# Hold-down release searched over the first 10 s in 2001 steps (project choice).
RELEASE_SEARCH_S, RELEASE_SEARCH_N = 10.0, 2001
# Mass-property nodes per phase: solid-stage phases, the coast, the upper-module burn.
NODES_SOLID, NODES_COAST, NODES_BURN = 25, 2, 15
# Circularisation cut-off: |v_go| below 0.5 m/s (README "Guidance").
CUTOFF_V_GO_M_S = 0.5
# max_step [s] of the coast and of the upper-module burn (project choice).
MAX_STEP_COAST_S, MAX_STEP_BURN_S = 30.0, 2.0
# The coast is searched for apogee over one period of an orbit at least this large [m].
MIN_COAST_SEMI_MAJOR_M = 6.4e6
# Absolute tolerance scales per state (rtol times): 1 km, 1 m/s, 1e-2 (quaternion),
# 1e-2 rad/s, 1e-2 rad (fins).  A scalar atol on this mix of metres and radians would cap
# the attitude at that atol.
ATOL_SCALE = np.array([1e3] * 3 + [1.0] * 3 + [1e-2] * 4 + [1e-2] * 3 + [1e-2] * 2)


@dataclass
class Segment:
    name: str
    t: F
    y: F
    sol: object
    model: Model | None = None

    def until(self, t_end: float) -> Segment:
        """This segment cut at ``t_end`` (its dense output kept)."""
        keep = self.t < t_end
        y_end = np.asarray(self.sol(t_end))  # type: ignore[operator]
        return Segment(self.name, np.append(self.t[keep], t_end),
                       np.vstack([self.y[keep], y_end]), self.sol, self.model)


@dataclass
class TrajectoryResult:
    segments: list[Segment]
    events: list[tuple[str, float]]
    pitch_rate_deg_s: float
    orbit: dict[str, float]
    target: dict[str, float]
    mission: Mission
    rhs_evaluations: int
    notes: list[str] = field(default_factory=list)

    def state_at(self, t: float) -> F:
        """The state at t; before release (hold-down) the state at release."""
        if t < self.segments[0].t[0]:
            return np.asarray(self.segments[0].y[0])
        for s in self.segments:
            if s.t[0] - 1e-9 <= t <= s.t[-1] + 1e-9:
                return np.asarray(s.sol(t))  # type: ignore[operator]
        raise ValueError(f"t = {t} s is outside the flight")

    @property
    def t_end(self) -> float:
        return float(self.segments[-1].t[-1])


# ----------------------------------------------------------------------------- vehicle tables

def _part_diameters(v: Vehicle) -> list[tuple[float, float, float]]:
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


def _props(v: Vehicle, t: float, fills: list[float] | None, diam) -> tuple[float, ...]:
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


def _table(v: Vehicle, t0: float, t1: float, n: int, diam, fills_of=None):
    ts = np.linspace(t0, t1, n)
    rows = np.array([_props(v, t if t < t1 else t1 - 1e-9 * max(1, t1), None if fills_of is
                            None else fills_of(t), diam) for t in ts])
    return ts, rows


def _aero_of(v: Vehicle):
    if v.aerodynamics is None:
        return None
    ae = v.aerodynamics
    m, ca, cn, cp = (np.asarray(ae.mach), np.asarray(ae.axial_coefficient),
                     np.asarray(ae.normal_force_slope_per_rad),
                     np.asarray(ae.centre_of_pressure_station_m))

    def aero(mach: float) -> tuple[float, float, float]:
        return (float(np.interp(mach, m, ca)), float(np.interp(mach, m, cn)),
                float(np.interp(mach, m, cp)))

    return aero


ThrustTableRows = list[tuple[float, float, float, F, F]]


# The solid phases' mass tables of the last few vehicles flown (key: the vehicle's JSON
# and the phase edges): repeated ascents of one vehicle (the shooting's, the benchmark's)
# build them once (250 beam models, ~0.1-0.2 s).  A campaign's dispersed vehicles differ in
# their JSON, so each sample builds its own.
_SOLID_TABLES: OrderedDict[tuple[str, tuple[float, ...]], list] = OrderedDict()
SOLID_TABLES_KEPT = 8


def _solid_tables(v: Vehicle, edges: list[float], diam) -> list:
    """(a, b, nodes, rows) of every solid phase [a, b) (read-only arrays; cached)."""
    key = (v.model_dump_json(), tuple(edges))
    if key in _SOLID_TABLES:
        _SOLID_TABLES.move_to_end(key)
        return list(_SOLID_TABLES[key])
    tables = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        ts, rows = _table(v, a, b, NODES_SOLID, diam)
        ts.flags.writeable = rows.flags.writeable = False
        tables.append((a, b, ts, rows))
    _SOLID_TABLES[key] = tables
    while len(_SOLID_TABLES) > SOLID_TABLES_KEPT:
        _SOLID_TABLES.popitem(last=False)
    return list(tables)


def _thrust_table(v: Vehicle, thrust: Callable[[float], tuple[float, float]]
                  ) -> ThrustTableRows:
    """``thrust_of(v)`` as per-stage node tables for the compiled path: the nodes of each
    stage's thrust table (or its burn), the values from ``thrust`` itself; checked against
    it on a fine grid."""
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


# ----------------------------------------------------------------------------- the mission

@dataclass
class Mission:
    cfg: Config
    vehicle: Vehicle
    r0: F
    v0: F
    q0: F
    y_plane: F                   # launch-plane normal (body y at lift-off), ECI
    breakpoints: list[tuple[float, str]]
    t_bo1: float
    t_last: float
    diam: list
    thrust: Callable[[float], tuple[float, float]]
    aero: object
    tables: list[tuple[float, float, F, F]]
    thrust_table: ThrustTableRows = field(default_factory=list)
    aero_table: tuple[F, F, F, F] | None = None
    wind_table: tuple[F, F, F] | None = None
    fin_gains: tuple[F, F, F] | None = None      # vehicle.autopilot.gains (time, K_a, K_r)


def build_mission(cfg: Config, where: Callable[..., str]) -> Mission:
    v = cfg.vehicle
    if v is None or not v.stages:
        raise ConfigError(f"{where()}: vehicle.stages: 'lvdyn trajectory' needs a vehicle "
                          "with its solid stages")
    site = cfg.mission.launch_site
    g = cfg.mission.guidance
    times = stage_times(v)
    lat, lon = np.radians(site.latitude_deg), np.radians(site.longitude_deg)
    r0, v0 = launch_state(lat, lon, site.altitude_m)
    east, north, up = enu_basis(lat, lon)
    az = np.radians(site.azimuth_deg)
    down = np.sin(az) * east + np.cos(az) * north
    y_plane = np.cross(down, up)
    c0 = np.column_stack([up, y_plane, np.cross(up, y_plane)])
    q0 = dcm_to_quat(c0)
    bps = [(0.0, f"{v.stages[0].name} ignition"), (g.vertical_rise_s, "pitch kick start"),
           (g.vertical_rise_s + g.kick_duration_s, "pitch kick end")]
    for s, st in zip(v.stages, times, strict=True):
        if st.ignition > 0:
            bps.append((st.ignition, f"{s.name} ignition"))
        bps.append((st.burnout, f"{s.name} burn-out"))
        if s is not v.stages[-1]:
            bps.append((st.separation, f"{s.name} separation"))
    if v.fairing is not None:
        bps.append((v.fairing.jettison_time_s, "fairing jettison"))
    bps.sort()
    t_last = times[-1].burnout
    if bps[1][0] >= times[0].burnout:
        raise ConfigError(f"{where('mission', 'guidance')}: mission.guidance: the pitch kick "
                          "must start before stage-1 burn-out")
    diam = _part_diameters(v)
    edges = sorted({t for t, _ in bps if t <= t_last} | {t_last})
    tables = _solid_tables(v, edges, diam)
    thrust = thrust_of(v)
    ae = v.aerodynamics
    aero_table = None if ae is None else tuple(np.asarray(x, float) for x in (
        ae.mach, ae.axial_coefficient, ae.normal_force_slope_per_rad,
        ae.centre_of_pressure_station_m))
    wind = cfg.mission.atmosphere.wind
    wind_table = None if wind is None else tuple(np.asarray(x, float) for x in (
        wind.altitude_m, wind.east_m_s, wind.north_m_s))
    return Mission(cfg, v, r0, v0, q0, y_plane, bps, times[0].burnout, t_last, diam,
                   thrust, _aero_of(v), tables, _thrust_table(v, thrust),
                   aero_table, wind_table, _fin_gains(v, where))  # type: ignore[arg-type]


def _fin_gains(v: Vehicle, where: Callable[..., str]) -> tuple[F, F, F] | None:
    """The fin loop's gain schedule, as margins flies it (``flight_point.autopilot_at``):
    while the fins are active the trajectory's fins fly the same law and gains."""
    if v.effectors.grid_fins is None:
        return None
    g = v.autopilot.gains
    if g is None:
        raise ConfigError(f"{where('vehicle', 'autopilot')}: vehicle.autopilot.gains: the "
                          "trajectory's stage 1 flies the grid fins on the gain schedule")
    if g.integral is not None and any(k != 0.0 for k in g.integral):
        raise ConfigError(f"{where('vehicle', 'autopilot', 'gains', 'integral')}: vehicle."
                          "autopilot.gains.integral: 'lvdyn trajectory' flies the fin loop "
                          "without an integrator state (attitude and rate gains only); "
                          "remove the integral gains or set them to 0")
    return tuple(np.asarray(x, float) for x in (g.time_s, g.attitude, g.rate))  # type: ignore


def _props_from_tables(tables, t: float) -> tuple[float, float, float, float]:
    """Mass, CG, roll and transverse inertia at t from per-phase tables (a phase holds
    [a, b); past the last phase its last row)."""
    k = 0
    for i, (a, b, _, _) in enumerate(tables):
        if a <= t:
            k = i
        if a <= t < b:
            break
    _, _, ts, rows = tables[k]
    return (float(np.interp(t, ts, rows[:, 0])), float(np.interp(t, ts, rows[:, 1])),
            float(np.interp(t, ts, rows[:, 2])), float(np.interp(t, ts, rows[:, 3])))


def _control(ms: Mission, fins_on: bool) -> dict[str, object]:
    """Attitude-control and effector parameters of the flight model (both paths)."""
    v = ms.vehicle
    ac = ms.cfg.mission.attitude_control
    fins, jets = grid_fins(v), lateral_jets(v)
    # the fins' second-order actuator and delay by the one first-order reduction
    # (physics/effectors.py); an ideal actuator keeps a 1 ms lag for the integrator
    tau = max(fins.actuator.equivalent_time_constant, 1e-3) if fins else 0.02
    return dict(
        s_ref=v.aerodynamics.reference_area_m2 if v.aerodynamics else 1.0,
        wn=ac.natural_frequency_rad_s, zeta=ac.damping_ratio,
        wn_roll=ac.roll_natural_frequency_rad_s,
        fin_k=fins.pitch_area if fins else 0.0,
        fin_station=fins.station if fins else 0.0,
        fin_max=fins.max_deflection if fins else 0.0,
        fin_rate=fins.max_rate if fins else 1.0, fin_tau=tau,
        jet_force=jets.force if jets else 0.0,
        jet_station=jets.station if jets else 0.0,
        jet_roll_moment=jets.roll_moment if jets else 0.0,
        fins_active=bool(fins) and fins_on, fin_gains=ms.fin_gains)


def _model(ms: Mission, command, tables, thrust, fins: bool = True) -> FlightModel:
    """The reference flight model (Python callables; :func:`physics.flight.rhs`)."""
    wind = ms.wind_table
    wind_fn = None
    if wind is not None:
        wa, we, wnn = wind

        def wind_fn(h: float) -> tuple[float, float]:
            return float(np.interp(h, wa, we)), float(np.interp(h, wa, wnn))

    return FlightModel(mass_props=lambda t: _props_from_tables(tables, t), thrust=thrust,
                       aero=ms.aero, command=command, wind=wind_fn,  # type: ignore[arg-type]
                       **_control(ms, fins))  # type: ignore[arg-type]


def _compiled_model(ms: Mission, law: GuidanceLaw, tables, thrust: ThrustTableRows,
                    fins: bool = True) -> CompiledFlight:
    """The same model pre-sampled for the compiled right-hand side."""
    return compile_flight(tables, thrust, ms.aero_table, ms.wind_table, law.packed(),
                          **_control(ms, fins))  # type: ignore[arg-type]


@dataclass(frozen=True)
class _Thrust:
    """One thrust schedule in both forms: the reference's callable, the compiled table."""

    of: Callable[[float], tuple[float, float]]
    table: ThrustTableRows


_NO_THRUST = _Thrust(lambda t: (0.0, 0.0), [])


# ----------------------------------------------------------------------------- integration

class _Counter:
    def __init__(self) -> None:
        self.n = 0


@dataclass
class _Flight:
    """What every phase needs: the mission and the integrator settings."""

    ms: Mission
    rtol: float
    atol: float | F | None
    method: str
    max_step: float
    reference: bool
    integrator: str = "compiled"
    counter: _Counter = field(default_factory=_Counter)

    def model(self, law: GuidanceLaw, tables, thrust: _Thrust, fins: bool = True) -> Model:
        if self.reference:
            return _model(self.ms, law.command, tables, thrust.of, fins)
        return _compiled_model(self.ms, law, tables, thrust.table, fins)

    def integrate(self, fm: Model, t0: float, t1: float, y0: F, max_step: float | None = None,
                  events=None, rtol: float | None = None, dense: bool = True):
        return _integrate(fm, t0, t1, y0, self.rtol if rtol is None else rtol, self.atol,
                          self.max_step if max_step is None else max_step, self.counter,
                          events, self.method, dense, self.integrator)


def _ground_event(fm: Model):
    if isinstance(fm, CompiledFlight):
        alt = fm.altitude

        def ev(t: float, y: F) -> float:
            return alt(t, y) + GROUND_MARGIN_M
    else:
        def ev(t: float, y: F) -> float:
            return float(derived(t, y, fm)["alt"]) + GROUND_MARGIN_M
    ev.terminal = True  # type: ignore[attr-defined]
    ev.direction = -1  # type: ignore[attr-defined]
    return ev


def _integrate(fm: Model, t0: float, t1: float, y0: F, rtol: float,
               atol: float | F | None, max_step: float, counter: _Counter, events=None,
               method: str = "DOP853", dense: bool = True, integrator: str = "compiled"):
    """One span; ``atol`` None: rtol times :data:`ATOL_SCALE`; ``dense``: keep the dense
    output (not needed by the shooting runs).  A compiled model with ``method`` "DOP853"
    and ``integrator`` "compiled" is flown by :func:`physics.flight_integrator.dop853`
    (the loop compiled too); anything else by ``scipy.integrate.solve_ivp``, the
    reference."""
    atol = np.maximum(rtol * ATOL_SCALE, 1e-15) if atol is None else atol
    events = events or []
    if isinstance(fm, CompiledFlight) and method == "DOP853" and integrator == "compiled":
        if len(events) > 1:
            raise ValueError("the compiled integrator locates one phase event")
        ev = events[0] if events else None
        sol = dop853(fm, t0, t1, y0, rtol, np.broadcast_to(np.asarray(atol, float), (15,)),
                     max_step, EVENT_NONE if ev is None else ev.kind, GROUND_MARGIN_M,
                     getattr(ev, "normal", None), getattr(ev, "cutoff", 0.0), dense)
        counter.n += sol.nfev
        failed = sol.status == STATUS_TOO_SMALL
    else:
        if isinstance(fm, CompiledFlight):
            frhs = fm.rhs

            def f(t: float, y: F) -> F:
                counter.n += 1
                return frhs(t, y)
        else:
            def f(t: float, y: F) -> F:
                counter.n += 1
                return rhs(t, y, fm)

        sol = solve_ivp(f, (t0, t1), y0, method=method, rtol=rtol, atol=atol,
                        max_step=max_step, dense_output=dense,
                        events=[_ground_event(fm)] + events)
        failed = sol.status == -1
    if failed:
        raise AnalysisError(f"trajectory: the integrator failed at t = {sol.t[-1]:.3f} s "
                            f"({sol.message})")
    if len(sol.t_events[0]):
        raise AnalysisError(f"trajectory: the vehicle hit the ground at t = "
                            f"{sol.t_events[0][0]:.2f} s (guidance or thrust too low?)")
    y = sol.y.copy()
    y[6:10] /= np.linalg.norm(y[6:10], axis=0)
    return sol, y


def _terminal(fn, kind: int, direction: int = -1, **par):
    """A terminal event: ``fn`` for scipy, ``kind`` (and ``par``: ``normal``, ``cutoff``)
    for the compiled integrator (the same function, :mod:`physics.flight_integrator`)."""
    fn.terminal = True
    fn.direction = direction
    fn.kind = kind
    for k, v in par.items():
        setattr(fn, k, v)
    return fn


# ----------------------------------------------------------------------------- phases

@dataclass
class _Phase:
    """What a phase returns: its segments, end state, events and notes."""

    segments: list[Segment]
    y: F
    events: list[tuple[str, float]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _release(ms: Mission) -> tuple[float, F]:
    """Hold-down release time (sea-level thrust first exceeds the weight) and the state of
    the pad then (at rest on the rotating Earth)."""
    for tt in np.linspace(0.0, min(RELEASE_SEARCH_S, ms.t_bo1), RELEASE_SEARCH_N):
        tv, ae = ms.thrust(float(tt))
        m_now = _props_from_tables(ms.tables, float(tt))[0]
        if tv - P_SEA_LEVEL * ae > m_now * G0:
            t_rel = float(tt)
            break
    else:
        raise AnalysisError("trajectory: the first stage's thrust never exceeds the lift-off "
                            f"weight in its first {RELEASE_SEARCH_S:.0f} s")
    c, s_ = np.cos(OMEGA_E * t_rel), np.sin(OMEGA_E * t_rel)
    rot = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    q_rel = dcm_to_quat(rot @ quat_to_dcm(ms.q0))
    y0 = np.concatenate([rot @ ms.r0, rot @ ms.v0, q_rel, [0.0, 0.0, OMEGA_E], np.zeros(2)])
    y0[10:13] = quat_to_dcm(q_rel).T @ np.array([0.0, 0.0, OMEGA_E])   # body rate of the pad
    return t_rel, y0


def _edges(ms: Mission, t_rel: float) -> list[float]:
    return sorted({t for t, _ in ms.breakpoints if t_rel < t <= ms.t_last} |
                  {t_rel, ms.t_last})


def _fly_stage1(fl: _Flight, law: AscentLaw, t_rel: float, y0: F) -> _Phase:
    """Release to stage-1 burn-out, fins active, one segment per scheduled event."""
    ms = fl.ms
    fm = fl.model(law, ms.tables, _Thrust(ms.thrust, ms.thrust_table))
    edges = _edges(ms, t_rel)
    segs, y = [], y0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if a >= ms.t_bo1:
            break
        sol, yy = fl.integrate(fm, a, b, y)
        segs.append(Segment(f"{a:.1f}-{b:.1f} s", sol.t, yy.T, sol.sol, fm))
        y = yy[:, -1]
    return _Phase(segs, y)


def _fly_solid_upper(fl: _Flight, law: AscentLaw, t_rel: float, y_bo1: F,
                     rtol: float | None = None, record: bool = True) -> _Phase:
    """Stage-1 burn-out to the last solid burn-out on the pitch programme; above the
    sensible atmosphere the jets alone control."""
    ms = fl.ms
    fm = fl.model(law, ms.tables, _Thrust(ms.thrust, ms.thrust_table), fins=False)
    edges = _edges(ms, t_rel)
    segs, y = [], y_bo1
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b <= ms.t_bo1 + 1e-12:
            continue
        a = max(a, ms.t_bo1)
        sol, yy = fl.integrate(fm, a, b, y, rtol=rtol, dense=record)
        if record:
            segs.append(Segment(f"{a:.1f}-{b:.1f} s", sol.t, yy.T, sol.sol, fm))
        y = yy[:, -1]
    return _Phase(segs, y)


def _solve_pitch_rate(fl: _Flight, law: AscentLaw, t_rel: float, y_bo1: F,
                      normal: F) -> tuple[float, list[str]]:
    """The programme's rate [rad/s]: given, or solved (brentq) so that the apogee after the
    last solid burn-out is the target (a burn-out past apogee counts as too low)."""
    cfg, ms = fl.ms.cfg, fl.ms
    g, target = cfg.mission.guidance, cfg.mission.target_orbit
    if g.upper_pitch_rate_deg_s is not None:
        return float(np.radians(g.upper_pitch_rate_deg_s)), []
    r, v = y_bo1[0:3], y_bo1[3:6]
    th0 = float(np.arcsin(np.clip((r @ v) / (np.linalg.norm(r) * np.linalg.norm(v)), -1, 1)))

    def miss(rate_deg: float) -> float:
        prog = PitchProgramme(ms.t_bo1, th0, float(np.radians(rate_deg)), normal)
        try:
            yl = _fly_solid_upper(fl, replace(law, upper=prog), t_rel, y_bo1,
                                  cfg.analyses.trajectory.shooting_rtol, record=False).y
        except AnalysisError:          # pitched into the ground: far too low
            return -target.apogee_altitude_m - 1e7
        if float(yl[0:3] @ yl[3:6]) < 0:
            # descending at burn-out: the apogee is behind the vehicle, too low
            return -target.apogee_altitude_m - 1e6
        return orbit_elements(yl[0:3], yl[3:6]).apogee_altitude - target.apogee_altitude_m

    lo, hi = g.pitch_rate_bounds_deg_s
    f_lo, f_hi = miss(lo), miss(hi)
    if np.sign(f_lo) == np.sign(f_hi):
        raise AnalysisError(
            f"trajectory: no pitch rate in [{lo}, {hi}] deg/s gives the target apogee "
            f"{target.apogee_altitude_m / 1e3:.0f} km (apogee misses {f_lo / 1e3:.1f} and "
            f"{f_hi / 1e3:.1f} km): widen mission.guidance.pitch_rate_bounds_deg_s or "
            "check the vehicle's performance")
    rate = float(np.radians(brentq(miss, lo, hi, xtol=1e-6)))
    return rate, [f"pitch rate solved for the {target.apogee_altitude_m / 1e3:.0f} km apogee"]


def _coast_tables(fl: _Flight) -> list:
    """Mass properties of the upper composite alone (after separation and jettison)."""
    ms, v = fl.ms, fl.ms.vehicle
    t_c = _t_upper_alone(ms)
    return ms.tables + [(ms.t_last, t_c + 1e6, *_table(v, t_c + 1.0, t_c + 2.0, NODES_COAST,
                                                       ms.diam))]


def _t_upper_alone(ms: Mission) -> float:
    v = ms.vehicle
    t_sep = ms.t_last + v.stages[-1].motor.separation_delay_s
    return max([t_sep] + ([v.fairing.jettison_time_s] if v.fairing else []))


def _fly_coast(fl: _Flight, y: F) -> tuple[_Phase, float]:
    """The upper composite along its velocity to apogee (none if already past it)."""
    ms = fl.ms
    fm = fl.model(CoastLaw(), _coast_tables(fl), _NO_THRUST, fins=False)
    el = orbit_elements(y[0:3], y[3:6])
    period = 2 * np.pi * np.sqrt(max(el.a, MIN_COAST_SEMI_MAJOR_M) ** 3 / MU)
    t_sep = ms.t_last + ms.vehicle.stages[-1].motor.separation_delay_s
    ev = [(f"{ms.vehicle.stages[-1].name} separation", t_sep)]
    if float(y[0:3] @ y[3:6]) <= 0:
        return _Phase([], y, ev + [("apogee", ms.t_last)], [
            "the last solid burn-out is past apogee: the upper module burns at once"]), \
            ms.t_last
    apogee = _terminal(lambda t, yy: float(yy[0:3] @ yy[3:6]), EVENT_APOGEE)
    sol, yy = fl.integrate(fm, ms.t_last, ms.t_last + period, y, MAX_STEP_COAST_S, [apogee])
    t_apo = float(sol.t[-1])
    return _Phase([Segment("coast", sol.t, yy.T, sol.sol, fm)], yy[:, -1],
                  ev + [("apogee", t_apo)]), t_apo


def _circularisation_start(fl: _Flight, y_apo: F, t_apo: float, normal: F) -> tuple[
        float, float, float]:
    """(ignition, burn duration with all the propellant, dV needed): the burn is centred on
    apogee (not before the last solid burn-out)."""
    ms, v = fl.ms, fl.ms.vehicle
    um = v.upper_module
    assert um is not None
    mdot = um.engine.thrust_N / (um.engine.isp_s * G0)
    liquid = sum(tk.density_kg_m3 * np.pi * tk.radius_m**2 * tk.height_m * tk.fill_fraction
                 for tk in um.tanks)
    t_burn = liquid / mdot
    m_u = _props(v, _t_upper_alone(ms) + 1.0, None, ms.diam)[0]
    dv_need = float(np.linalg.norm(v_go(y_apo[0:3], y_apo[3:6], normal)))
    t_need = m_u * (1 - np.exp(-dv_need / (um.engine.isp_s * G0))) / mdot
    return max(t_apo - 0.5 * min(t_need, t_burn), ms.t_last), t_burn, dv_need


def _fly_circularisation(fl: _Flight, t_start: float, t_burn: float, dv_need: float,
                         y: F, normal: F) -> _Phase:
    """Upper-module burn along v_go = sqrt(mu/r) h - v (h horizontal in the target plane),
    cut off at |v_go| < CUTOFF_V_GO_M_S or when the propellant is gone."""
    ms, v = fl.ms, fl.ms.vehicle
    um = v.upper_module
    assert um is not None
    fills0 = [tk.fill_fraction for tk in um.tanks]
    t_off = t_start + t_burn

    def fills_of(t: float) -> list[float]:
        frac = float(np.clip(1 - (t - t_start) / t_burn, 0.0, 1.0))
        return [f * frac for f in fills0]

    tab = [(t_start, t_off + 1e6, *_table(v, t_start, t_off, NODES_BURN, ms.diam, fills_of))]
    thrust_n = um.engine.thrust_N

    def thrust_u(t: float) -> tuple[float, float]:
        return (thrust_n, 0.0) if t < t_off else (0.0, 0.0)

    thrust = _Thrust(thrust_u, [(-np.inf, t_off, 0.0, np.array([0.0, 1.0]),
                                 np.array([thrust_n, thrust_n]))])
    fm = fl.model(CircularisationLaw(normal), tab, thrust, fins=False)
    circular = _terminal(lambda t, yy: float(np.linalg.norm(v_go(yy[0:3], yy[3:6], normal)))
                         - CUTOFF_V_GO_M_S, EVENT_CIRCULAR, normal=np.asarray(normal, float),
                         cutoff=CUTOFF_V_GO_M_S)
    sol, yy = fl.integrate(fm, t_start, t_off, y, MAX_STEP_BURN_S, [circular])
    cut = "circular" if len(sol.t_events[1]) else "propellant depleted"
    t_cut = float(sol.t[-1])
    return _Phase([Segment("upper-module burn", sol.t, yy.T, sol.sol, fm)], yy[:, -1],
                  [("upper-module ignition", t_start), (f"upper-module cut-off ({cut})", t_cut)],
                  [f"upper module burned {t_cut - t_start:.1f} s of {t_burn:.1f} s "
                   f"({cut}; {dv_need:.0f} m/s needed at apogee)"])


def fly(loaded: LoadedConfig, progress: Progress | None = None,
        rtol: float | None = None, method: str = "DOP853", stop_at_last_burnout: bool = False,
        atol: float | None = None, reference: bool = False,
        integrator: str = "compiled") -> TrajectoryResult:
    """Fly the mission (module docstring: the phases).  ``reference``: with the readable
    Python right-hand side instead of the compiled one (same physics; slow).
    ``integrator``: "compiled" (DOP853 in compiled code, :mod:`physics.flight_integrator`)
    or "scipy" (``solve_ivp``, the reference); ``method`` other than "DOP853" (an RK45,
    LSODA, ... name or an ``OdeSolver`` class) always goes to scipy."""
    cfg = loaded.config
    require_vehicle(cfg, loaded.path, "trajectory")
    st = cfg.analyses.trajectory
    ms = build_mission(cfg, loaded.where)
    g = cfg.mission.guidance
    if integrator not in ("compiled", "scipy"):
        raise ValueError(f"integrator must be 'compiled' or 'scipy', not {integrator!r}")
    fl = _Flight(ms, st.rtol if rtol is None else rtol, atol, method, st.max_step_s, reference,
                 integrator)
    law = AscentLaw(g.vertical_rise_s, g.vertical_rise_s + g.kick_duration_s,
                    float(np.radians(g.pitch_kick_deg)), ms.y_plane)
    t_rel, y0 = _release(ms)
    events = [(n, t) for t, n in ms.breakpoints if t <= ms.t_last] + [
        ("lift-off (hold-down release)", t_rel)]
    stage1 = _fly_stage1(fl, law, t_rel, y0)
    if progress:
        progress(1, 4, "trajectory: stage 1 flown")
    y_bo1 = stage1.y
    r, v = y_bo1[0:3], y_bo1[3:6]
    normal = target_plane_normal(r, v, np.radians(cfg.mission.target_orbit.inclination_deg))
    rate, notes = _solve_pitch_rate(fl, law, t_rel, y_bo1, normal)
    if progress:
        progress(2, 4, "trajectory: pitch programme solved")
    th0 = float(np.arcsin(np.clip((r @ v) / (np.linalg.norm(r) * np.linalg.norm(v)), -1, 1)))
    upper = _fly_solid_upper(fl, replace(law, upper=PitchProgramme(ms.t_bo1, th0, rate,
                                                                   normal)), t_rel, y_bo1)
    segs = stage1.segments + upper.segments
    y = upper.y

    def result(y_end: F) -> TrajectoryResult:
        return TrajectoryResult(segs, sorted(events, key=lambda e: e[1]),
                                float(np.degrees(rate)),
                                _orbit_dict(orbit_elements(y_end[0:3], y_end[3:6])),
                                _target_dict(cfg), ms, fl.counter.n, notes)

    if stop_at_last_burnout:
        res = result(y)
        res.events = events        # in schedule order, as before
        return res
    coast, t_apo = _fly_coast(fl, y)
    segs += coast.segments
    events += coast.events
    notes += coast.notes
    y = coast.y
    if progress:
        progress(3, 4, "trajectory: coast to apogee")
    um = ms.vehicle.upper_module
    if um is not None and um.tanks:
        t_start, t_burn, dv_need = _circularisation_start(fl, y, t_apo, normal)
        if t_start < t_apo and segs[-1].name == "coast":
            segs[-1] = segs[-1].until(t_start)
            y = segs[-1].y[-1]
        burn = _fly_circularisation(fl, t_start, t_burn, dv_need, y, normal)
        segs += burn.segments
        events += burn.events
        notes += burn.notes
        y = burn.y
    if progress:
        progress(4, 4, "trajectory: done")
    return result(y)


def _orbit_dict(el) -> dict[str, float]:
    return {"perigee_altitude_m": el.perigee_altitude, "apogee_altitude_m": el.apogee_altitude,
            "inclination_rad": el.inclination, "semi_major_axis_m": el.a,
            "eccentricity": el.e}


def _target_dict(cfg: Config) -> dict[str, float]:
    t = cfg.mission.target_orbit
    return {"perigee_altitude_m": t.perigee_altitude_m, "apogee_altitude_m":
            t.apogee_altitude_m, "inclination_rad": float(np.radians(t.inclination_deg))}


# ----------------------------------------------------------------------------- outputs

@dataclass(frozen=True)
class TrajectoryHistory:
    """The sampled time history, one field per ``/trajectory/<name>`` dataset (units and
    meaning in :data:`HISTORY_UNITS`).

    Time stamps are strictly increasing: each segment is sampled at ``output_interval_s`` or
    finer, and where a segment starts at the time the previous one ends (a scheduled event,
    apogee, ignition) one sample is kept, the later segment's (the state is continuous; the
    mass, thrust and control there are those after the event, as the per-phase tables hold
    [a, b)).  ``numpy.gradient`` on any history is therefore well defined."""

    time: F
    position_eci: F
    velocity_eci: F
    quaternion: F
    omega_body: F
    altitude: F
    latitude: F
    longitude: F
    inertial_speed: F
    relative_speed: F
    flight_path_angle: F
    alpha: F
    beta: F
    mach: F
    dynamic_pressure: F
    axial_load_factor: F
    mass: F
    cg: F
    roll_inertia: F
    pitch_inertia: F
    thrust: F
    fin_pitch: F
    fin_yaw: F
    pitch_angle: F


HISTORY_UNITS = {
    "time": ("s", "flight time"),
    "position_eci": ("m", "position, ECI (aligned with ECEF at lift-off)"),
    "velocity_eci": ("m s-1", "inertial velocity, ECI"),
    "quaternion": ("1", "attitude, body to ECI, scalar first"),
    "omega_body": ("rad s-1", "body rates"),
    "altitude": ("m", "geodetic altitude"), "latitude": ("rad", "geodetic latitude"),
    "longitude": ("rad", "longitude"), "inertial_speed": ("m s-1", "inertial speed"),
    "relative_speed": ("m s-1", "Earth-relative (air) speed"),
    "flight_path_angle": ("rad", "Earth-relative flight-path angle"),
    "alpha": ("rad", "angle of attack"), "beta": ("rad", "sideslip angle"),
    "mach": ("1", "Mach number"), "dynamic_pressure": ("Pa", "dynamic pressure"),
    "axial_load_factor": ("1", "thrust acceleration / g0"), "mass": ("kg", "mass"),
    "cg": ("m", "CG station from the nose"), "roll_inertia": ("kg m2", "roll inertia"),
    "pitch_inertia": ("kg m2", "pitch inertia"), "thrust": ("N", "thrust"),
    "fin_pitch": ("rad", "grid-fin pitch deflection"),
    "fin_yaw": ("rad", "grid-fin yaw deflection"),
    "pitch_angle": ("rad", "body axis above the local (geocentric) horizontal")}


def _samples(res: TrajectoryResult, dt: float) -> tuple[F, F, list[tuple[Model, slice]]]:
    """Time samples of every segment (one per time stamp, see :class:`TrajectoryHistory`)
    with the model each was flown with."""
    ts, ys, models = [], [], []
    n_done = 0
    for s in res.segments:
        n = max(2, int(np.ceil((s.t[-1] - s.t[0]) / dt)) + 1)
        tt = np.linspace(s.t[0], s.t[-1], n)
        yy = np.asarray(s.sol(tt)).T  # type: ignore[operator]
        yy[:, 6:10] /= np.linalg.norm(yy[:, 6:10], axis=1)[:, None]
        if ts and ts[-1][-1] >= tt[0]:          # the event time: keep the later sample
            ts[-1], ys[-1] = ts[-1][:-1], ys[-1][:-1]
            n_done -= 1
            pm, sl = models[-1]
            models[-1] = (pm, slice(sl.start, sl.stop - 1))
        ts.append(tt)
        ys.append(yy)
        assert s.model is not None
        models.append((s.model, slice(n_done, n_done + n)))
        n_done += n
    return np.concatenate(ts), np.concatenate(ys), models


def _reference_outputs(fm: FlightModel, ts: F, ys: F) -> dict[str, F]:
    """:meth:`CompiledFlight.outputs` of a reference model (through ``derived``)."""
    cols: dict[str, list[float]] = {}
    for t, y in zip(ts, ys, strict=True):
        d = derived(float(t), y, fm)
        m, xcg, ix, it = fm.mass_props(float(t))
        c = np.asarray(d["c_bi"])
        vr = np.asarray(d["v_rel"])
        row = {"alt": d["alt"], "lat": d["lat"], "lon": d["lon"], "speed": d["speed"],
               "qbar": d["qbar"], "mach": d["mach"], "alpha": d["alpha"], "beta": d["beta"],
               "thrust": d["thrust"], "m": m, "xcg": xcg, "ix": ix, "it": it,
               "v_rel_x": vr[0], "v_rel_y": vr[1], "v_rel_z": vr[2], "x_body_x": c[0, 0],
               "x_body_y": c[1, 0], "x_body_z": c[2, 0], "rho": d["rho"], "p": d["p"]}
        for k, val in row.items():
            cols.setdefault(k, []).append(float(val))  # type: ignore[arg-type]
    return {k: np.asarray(val) for k, val in cols.items()}


def _outputs(fm: Model, ts: F, ys: F) -> dict[str, F]:
    if isinstance(fm, CompiledFlight):
        return fm.outputs(ts, ys)
    return _reference_outputs(fm, ts, ys)


def history(res: TrajectoryResult, dt: float) -> TrajectoryHistory:
    """The time history sampled at ``dt`` or finer (:class:`TrajectoryHistory`)."""
    ts, ys, models = _samples(res, dt)
    parts = [_outputs(fm, ts[sl], ys[sl]) for fm, sl in models]
    o = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    r, vv = ys[:, 0:3], ys[:, 3:6]
    rn = np.linalg.norm(r, axis=1)
    v_rel = np.column_stack([o["v_rel_x"], o["v_rel_y"], o["v_rel_z"]])
    x_body = np.column_stack([o["x_body_x"], o["x_body_y"], o["x_body_z"]])
    fpa = np.arcsin(np.clip(np.einsum("ij,ij->i", r, v_rel) / (rn * np.maximum(o["speed"],
                                                                              1e-9)), -1, 1))
    pitch = np.arcsin(np.clip(np.einsum("ij,ij->i", x_body, r) / rn, -1.0, 1.0))
    return TrajectoryHistory(
        time=ts, position_eci=ys[:, 0:3], velocity_eci=ys[:, 3:6], quaternion=ys[:, 6:10],
        omega_body=ys[:, 10:13], altitude=o["alt"], latitude=o["lat"], longitude=o["lon"],
        inertial_speed=np.linalg.norm(vv, axis=1), relative_speed=o["speed"],
        flight_path_angle=fpa, alpha=o["alpha"], beta=o["beta"], mach=o["mach"],
        dynamic_pressure=o["qbar"], axial_load_factor=o["thrust"] / o["m"] / G0,
        mass=o["m"], cg=o["xcg"], roll_inertia=o["ix"], pitch_inertia=o["it"],
        thrust=o["thrust"], fin_pitch=ys[:, 13], fin_yaw=ys[:, 14], pitch_angle=pitch)


def _ascent_outputs(ms: Mission, ts: F, ys: F) -> dict[str, F]:
    """Derived quantities of the solid-stage ascent model (no command needed)."""
    fm = _compiled_model(ms, CoastLaw(), ms.tables, ms.thrust_table)
    return fm.outputs(np.atleast_1d(np.asarray(ts, float)), np.atleast_2d(ys))


def flight_conditions(loaded: LoadedConfig, res: TrajectoryResult,
                      times: list[float] | None = None) -> dict[str, F]:
    """Frozen-time quantities for the pitch-plane linear model at the requested times
    (default: every flight_condition_interval_s to stage-1 burn-out and at max qbar)."""
    cfg = loaded.config
    ms = res.mission
    v = ms.vehicle
    st = cfg.analyses.trajectory
    ts_s, ys, _ = _samples(res, 0.5)
    q_all = np.where(ts_s <= ms.t_last, _ascent_outputs(ms, ts_s, ys)["qbar"], 0.0)
    t_maxq = float(ts_s[int(np.argmax(q_all))])
    if times is None and st.flight_condition_times_s is not None:
        times = list(st.flight_condition_times_s)
    if times is None:
        times = list(np.arange(0.0, ms.t_bo1, st.flight_condition_interval_s))
        times = sorted(set(times) | {t_maxq})
    fins, jets = grid_fins(v), lateral_jets(v)
    keys = ["time", "velocity", "dynamic_pressure", "mach", "mass", "cg", "pitch_inertia",
            "thrust", "mu_alpha", "mu_c_fins", "mu_c_jets", "altitude"]
    out: dict[str, list[float]] = {k: [] for k in keys}
    tanks = v.upper_module.tanks if v.upper_module else []
    prop = {tk.name: [] for tk in tanks}
    tt = np.array([float(np.clip(t, 0.0, min(res.t_end, ms.t_last))) for t in times])
    d = _ascent_outputs(ms, tt, np.array([res.state_at(t) for t in tt]).reshape(-1, 15))
    s_ref = v.aerodynamics.reference_area_m2 if v.aerodynamics else 0.0
    for k, t in enumerate(tt):
        m, xcg, _, it = _props_from_tables(ms.tables, float(t))
        qbar, mach = float(d["qbar"][k]), float(d["mach"][k])
        c_a, c_na, xcp = ms.aero(mach) if ms.aero else (0.0, 0.0, 0.0)  # type: ignore
        out["time"].append(float(t))
        out["velocity"].append(float(d["speed"][k]))
        out["dynamic_pressure"].append(qbar)
        out["mach"].append(mach)
        out["mass"].append(m)
        out["cg"].append(xcg)
        out["pitch_inertia"].append(it)
        out["thrust"].append(float(d["thrust"][k]))
        out["mu_alpha"].append(qbar * s_ref * c_na * (xcg - xcp) / it)
        out["mu_c_fins"].append(fins.pitch_moment_per_rad(qbar, xcg) / it if fins else 0.0)
        out["mu_c_jets"].append(abs(jets.pitch_moment(xcg)) / it if jets else 0.0)
        out["altitude"].append(float(d["alt"][k]))
        for tk in tanks:
            prop[tk.name].append(tk.density_kg_m3 * np.pi * tk.radius_m**2 * tk.height_m *
                                 tk.fill_fraction)
    res_out = {k: np.asarray(vv) for k, vv in out.items()}
    for k, vv in prop.items():
        res_out[f"propellant/{k}"] = np.asarray(vv)
    return res_out


_FC_UNITS = {"time": ("s", "flight time"), "velocity": ("m s-1", "air-relative speed"),
             "dynamic_pressure": ("Pa", "dynamic pressure"), "mach": ("1", "Mach number"),
             "mass": ("kg", "mass"), "cg": ("m", "CG station from the nose"),
             "pitch_inertia": ("kg m2", "pitch inertia about the CG"),
             "thrust": ("N", "thrust"),
             "mu_alpha": ("s-2", "aerodynamic moment coefficient qbar S C_Na l_alpha / I"),
             "mu_c_fins": ("s-2", "grid-fin moment per rad of deflection / I"),
             "mu_c_jets": ("s-2", "lateral-jet moment at full thrust / I"),
             "altitude": ("m", "geodetic altitude")}


def run(loaded: LoadedConfig, progress: Progress | None = None) -> AnalysisResult:
    res = fly(loaded, progress)
    st = loaded.config.analyses.trajectory
    h = history(res, st.output_interval_s)
    out = AnalysisResult("trajectory", payload=(res, h))
    for f in fields(h):
        u, ln = HISTORY_UNITS[f.name]
        out.add(f"/trajectory/{f.name}", getattr(h, f.name), u, ln)
    out.add("/trajectory/events/name", [e[0] for e in res.events], "1", "event")
    out.add("/trajectory/events/time", [e[1] for e in res.events], "s", "event time")
    for k, vv in res.orbit.items():
        unit = "m" if k.endswith("_m") else ("rad" if k.endswith("_rad") else "1")
        out.add(f"/trajectory/orbit/{k}", vv, unit, k.replace("_", " "))
    for k, vv in res.target.items():
        unit = "m" if k.endswith("_m") else "rad"
        out.add(f"/trajectory/orbit/target_{k}", vv, unit, "target " + k.replace("_", " "))
    fc = flight_conditions(loaded, res)
    for k, vv in fc.items():
        u, ln = _FC_UNITS.get(k, ("kg", f"propellant left in {k.split('/')[-1]}"))
        out.add(f"/trajectory/flight_conditions/{k}", vv, u, ln)
    out.attributes["/trajectory"] = {"pitch_rate_deg_s": res.pitch_rate_deg_s,
                                     "rhs_evaluations": res.rhs_evaluations,
                                     "notes": "; ".join(res.notes)}
    o, tg = res.orbit, res.target
    given = loaded.config.mission.guidance.upper_pitch_rate_deg_s is not None
    i_q = int(np.argmax(h.dynamic_pressure))
    out.summary += [
        f"pitch programme rate {res.pitch_rate_deg_s:.4f} deg/s "
        f"({'given' if given else 'solved for the apogee'})",
        f"orbit: perigee {o['perigee_altitude_m'] / 1e3:.1f} km (target "
        f"{tg['perigee_altitude_m'] / 1e3:.1f}), apogee {o['apogee_altitude_m'] / 1e3:.1f} km "
        f"(target {tg['apogee_altitude_m'] / 1e3:.1f}), inclination "
        f"{np.degrees(o['inclination_rad']):.2f} deg (target "
        f"{np.degrees(tg['inclination_rad']):.2f})",
        f"max qbar {h.dynamic_pressure[i_q] / 1e3:.1f} kPa at t = {h.time[i_q]:.1f} s; "
        f"{res.rhs_evaluations} right-hand-side evaluations"] + res.notes
    return out
