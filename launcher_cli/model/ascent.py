"""The 6-DOF ascent of the launcher, flown for ``trajectory`` and for the flight
conditions of the other analyses.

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

The guidance laws are :mod:`launcher_cli.physics.flight.guidance`; the right-hand side is
the compiled :mod:`launcher_cli.physics.flight.compiled` (``reference=True``: the readable
:func:`launcher_cli.physics.flight.reference.rhs`, the same physics, kept for the tests and the
benchmark), flown by the compiled DOP853 loop of
:mod:`launcher_cli.physics.flight.integrator` (``integrator="scipy"``: scipy's
``solve_ivp``, the reference integrator).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from launcher_cli.config import LoadedConfig
from launcher_cli.config.schema import Config
from launcher_cli.errors import AnalysisError
from launcher_cli.model.flexible import FlexRun, SampledSolution, fly_flexible
from launcher_cli.model.flight_model import (
    NO_THRUST,
    Flight,
    Mission,
    Segment,
    ThrustSchedule,
    TrajectoryResult,
    build_mission,
    terminal,
)
from launcher_cli.model.mass_tables import (
    NODES_BURN,
    NODES_COAST,
    mass_row,
    mass_table,
    props_from_tables,
)
from launcher_cli.model.vehicle import require_vehicle
from launcher_cli.physics.earth import MU, OMEGA_E, orbit_elements
from launcher_cli.physics.flight.atmosphere import us76
from launcher_cli.physics.flight.compiled import N_STATE, Y_VALVE, CompiledFlight
from launcher_cli.physics.flight.flexible import N_RIGID
from launcher_cli.physics.flight.guidance import (
    AscentLaw,
    CircularisationLaw,
    CoastLaw,
    PitchProgramme,
    target_plane_normal,
    v_go,
)
from launcher_cli.physics.flight.integrator import (
    EVENT_APOGEE,
    EVENT_CIRCULAR,
)
from launcher_cli.physics.flight.quaternion import dcm_to_quat, quat_to_dcm
from launcher_cli.physics.flight.reference import FlightModel
from launcher_cli.physics.propulsion import G0

__all__ = ["P_SEA_LEVEL", "RELEASE_SEARCH_S", "CUTOFF_V_GO_M_S", "MAX_STEP_COAST_S",
           "MIN_COAST_SEMI_MAJOR_M", "release", "fly"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]
Model = FlightModel | CompiledFlight


# Sea-level pressure of US76 [Pa] (101325), for the hold-down release test.
P_SEA_LEVEL = us76(0.0).pressure


# Hold-down release searched over the first 10 s in 2001 steps (project choice).
RELEASE_SEARCH_S, RELEASE_SEARCH_N = 10.0, 2001


# Circularisation cut-off: |v_go| below 0.5 m/s (docs/trajectory.md, "Guidance").
CUTOFF_V_GO_M_S = 0.5


# max_step [s] of the coast and of the upper-module burn (project choice).
MAX_STEP_COAST_S, MAX_STEP_BURN_S = 30.0, 2.0


# The coast is searched for apogee over one period of an orbit at least this large [m].
MIN_COAST_SEMI_MAJOR_M = 6.4e6


@dataclass
class _Phase:
    """What a phase returns: its segments, end state, events and notes."""

    segments: list[Segment]
    y: F
    events: list[tuple[str, float]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def release(ms: Mission) -> tuple[float, F]:
    """Hold-down release time (sea-level thrust first exceeds the weight) and the state of
    the pad then (at rest on the rotating Earth).

    Parameters
    ----------
    ms : Mission
        The mission (:func:`~launcher_cli.model.flight_model.build_mission`): the thrust
        schedule, the mass tables and the pad's state at t = 0 (ECI position ``r0`` [m],
        inertial velocity ``v0`` [m/s], attitude ``q0`` [1]).

    Returns
    -------
    t_rel : float
        Release time [s], flight time from stage-1 ignition: the first of
        ``RELEASE_SEARCH_N`` times evenly over [0, min(``RELEASE_SEARCH_S``, stage-1
        burn-out)] at which the sea-level thrust ``T_vac - p_0 A_e`` [N] exceeds the weight
        ``m g0`` [N].
    y0 : ndarray
        The state at release, shape (18,): ECI position [m], inertial velocity [m/s],
        attitude quaternion (body to ECI, scalar first) [1], body rates [rad/s] (the
        Earth's rotation seen in body axes), the pitch and yaw fin deflections [rad] and
        the jets' valve moments [N m] (zero); the layout of
        :mod:`launcher_cli.physics.flight.reference`.

    Raises
    ------
    AnalysisError
        When the thrust never exceeds the weight within the search window.
    """
    for tt in np.linspace(0.0, min(RELEASE_SEARCH_S, ms.t_bo1), RELEASE_SEARCH_N):
        tv, ae = ms.thrust(float(tt))
        m_now = props_from_tables(ms.tables, float(tt))[0]
        if tv - P_SEA_LEVEL * ae > m_now * G0:
            t_rel = float(tt)
            break
    else:
        raise AnalysisError("trajectory: the first stage's thrust never exceeds the lift-off "
                            f"weight in its first {RELEASE_SEARCH_S:.0f} s")
    c, s_ = np.cos(OMEGA_E * t_rel), np.sin(OMEGA_E * t_rel)
    rot = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    q_rel = dcm_to_quat(rot @ quat_to_dcm(ms.q0))
    y0 = np.concatenate([rot @ ms.r0, rot @ ms.v0, q_rel, [0.0, 0.0, OMEGA_E], np.zeros(5)])
    y0[10:13] = quat_to_dcm(q_rel).T @ np.array([0.0, 0.0, OMEGA_E])   # body rate of the pad
    return t_rel, y0


def _edges(ms: Mission, t_rel: float) -> list[float]:
    return sorted({t for t, _ in ms.breakpoints if t_rel < t <= ms.t_last} |
                  {t_rel, ms.t_last})


def _fly_stage1(fl: Flight, law: AscentLaw, t_rel: float, y0: F) -> _Phase:
    """Release to stage-1 burn-out, fins active, one segment per scheduled event."""
    ms = fl.ms
    fm = fl.model(law, ms.tables, ThrustSchedule(ms.thrust, ms.thrust_table))
    edges = _edges(ms, t_rel)
    segs, y = [], y0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if a >= ms.t_bo1:
            break
        sol, yy = fl.integrate(fm, a, b, y)
        segs.append(Segment(f"{a:.1f}-{b:.1f} s", sol.t, yy.T, sol.sol, fm))
        y = yy[:, -1]
    return _Phase(segs, y)


def _fly_stage1_flexible(fl: Flight, rigid: _Phase, t_rel: float, y0: F,
                         loaded: LoadedConfig) -> tuple[_Phase, FlexRun]:
    """Stage 1 again with the flexible model (:mod:`launcher_cli.model.flexible`), from the
    same release state, the modes and tanks at rest; the rigid stage 1 gives the flight
    conditions of its frozen flight points."""
    ms = fl.ms
    segs = rigid.segments
    fm = segs[0].model
    if not isinstance(fm, CompiledFlight):
        raise AnalysisError("trajectory: the flexible model runs on the compiled flight "
                            "model (not with reference=True)")

    def state_of(t: float) -> F:
        for s in segs:
            if s.t[0] - 1e-9 <= t <= s.t[-1] + 1e-9:
                return np.asarray(s.sol(t))  # type: ignore[operator]
        return np.asarray(segs[-1].y[-1])

    run = fly_flexible(ms.cfg, fm, state_of, t_rel, ms.t_bo1, y0[:N_RIGID], loaded.where)
    # the rigid state: the flexible run's rigid body, and the jets' valve moments it
    # delivered (roll: its valve's state where it has a lag; pitch and yaw: none, the
    # jets carry roll only in the fin phase, as the rigid model's valve commands there)
    yr = np.zeros((len(run.time), N_STATE))
    yr[:, :N_RIGID] = run.y[:, :N_RIGID]
    if run.params.valve_tau > 0:
        yr[:, Y_VALVE] = run.y[:, run.layout.valve]
    yr[:, 6:10] /= np.linalg.norm(yr[:, 6:10], axis=1)[:, None]
    seg = Segment(f"{t_rel:.1f}-{ms.t_bo1:.1f} s (flexible)", run.time, yr,
                  SampledSolution(run.time, yr), fm)
    return _Phase([seg], yr[-1]), run


def _fly_solid_upper(fl: Flight, law: AscentLaw, t_rel: float, y_bo1: F,
                     rtol: float | None = None, record: bool = True) -> _Phase:
    """Stage-1 burn-out to the last solid burn-out on the pitch programme; above the
    sensible atmosphere the jets alone control."""
    ms = fl.ms
    fm = fl.model(law, ms.tables, ThrustSchedule(ms.thrust, ms.thrust_table), fins=False)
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


def _solve_pitch_rate(fl: Flight, law: AscentLaw, t_rel: float, y_bo1: F,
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


def _coast_tables(fl: Flight) -> list:
    """Mass properties of the upper composite alone (after separation and jettison)."""
    ms, v = fl.ms, fl.ms.vehicle
    t_c = _t_upper_alone(ms)
    return ms.tables + [(ms.t_last, t_c + 1e6, *mass_table(v, t_c + 1.0, t_c + 2.0, NODES_COAST,
                                                       ms.diam))]


def _t_upper_alone(ms: Mission) -> float:
    v = ms.vehicle
    t_sep = ms.t_last + v.stages[-1].motor.separation_delay_s
    return max([t_sep] + ([v.fairing.jettison_time_s] if v.fairing else []))


def _fly_coast(fl: Flight, y: F) -> tuple[_Phase, float]:
    """The upper composite along its velocity to apogee (none if already past it)."""
    ms = fl.ms
    fm = fl.model(CoastLaw(), _coast_tables(fl), NO_THRUST, fins=False)
    el = orbit_elements(y[0:3], y[3:6])
    period = 2 * np.pi * np.sqrt(max(el.a, MIN_COAST_SEMI_MAJOR_M) ** 3 / MU)
    t_sep = ms.t_last + ms.vehicle.stages[-1].motor.separation_delay_s
    ev = [(f"{ms.vehicle.stages[-1].name} separation", t_sep)]
    if float(y[0:3] @ y[3:6]) <= 0:
        return _Phase([], y, ev + [("apogee", ms.t_last)], [
            "the last solid burn-out is past apogee: the upper module burns at once"]), \
            ms.t_last
    apogee = terminal(lambda t, yy: float(yy[0:3] @ yy[3:6]), EVENT_APOGEE)
    sol, yy = fl.integrate(fm, ms.t_last, ms.t_last + period, y, MAX_STEP_COAST_S, [apogee])
    t_apo = float(sol.t[-1])
    return _Phase([Segment("coast", sol.t, yy.T, sol.sol, fm)], yy[:, -1],
                  ev + [("apogee", t_apo)]), t_apo


def _circularisation_start(fl: Flight, y_apo: F, t_apo: float, normal: F) -> tuple[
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
    m_u = mass_row(v, _t_upper_alone(ms) + 1.0, None, ms.diam)[0]
    dv_need = float(np.linalg.norm(v_go(y_apo[0:3], y_apo[3:6], normal)))
    t_need = m_u * (1 - np.exp(-dv_need / (um.engine.isp_s * G0))) / mdot
    return max(t_apo - 0.5 * min(t_need, t_burn), ms.t_last), t_burn, dv_need


def _fly_circularisation(fl: Flight, t_start: float, t_burn: float, dv_need: float,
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

    tab = [(t_start, t_off + 1e6, *mass_table(v, t_start, t_off, NODES_BURN, ms.diam, fills_of))]
    thrust_n = um.engine.thrust_N

    def thrust_u(t: float) -> tuple[float, float]:
        return (thrust_n, 0.0) if t < t_off else (0.0, 0.0)

    thrust = ThrustSchedule(thrust_u, [(-np.inf, t_off, 0.0, np.array([0.0, 1.0]),
                                 np.array([thrust_n, thrust_n]))])
    fm = fl.model(CircularisationLaw(normal), tab, thrust, fins=False)
    circular = terminal(lambda t, yy: float(np.linalg.norm(v_go(yy[0:3], yy[3:6], normal)))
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
    ``integrator``: "compiled" (DOP853 in compiled code, :mod:`physics.flight.integrator`)
    or "scipy" (``solve_ivp``, the reference); ``method`` other than "DOP853" (an RK45,
    LSODA, ... name or an ``OdeSolver`` class) always goes to scipy.

    Parameters
    ----------
    loaded : LoadedConfig
        The config with its source locations (``mission``, ``vehicle`` and
        ``analyses.trajectory``; the locations name a bad key in the message).
    progress : callable, optional
        ``progress(done, total, message)``, called after each of the four phases (stage 1,
        pitch programme, coast, end).
    rtol : float, optional
        Relative tolerance [1] of the integration; None: ``analyses.trajectory.rtol``.  The
        shooting runs of the pitch rate use ``analyses.trajectory.shooting_rtol``.
    method : str or scipy.integrate.OdeSolver, default "DOP853"
        The integration method; anything but "DOP853" is flown by ``solve_ivp``.
    stop_at_last_burnout : bool, default False
        Stop at the last solid burn-out (no coast, no circularisation); the events are then
        in schedule order.
    atol : float or ndarray, optional
        Absolute tolerance, in the state's units (a scalar or one per state, shape (18,));
        None: ``rtol`` times :data:`~launcher_cli.model.flight_model.ATOL_SCALE`.
    reference : bool, default False
        Fly the readable Python right-hand side instead of the compiled one.
    integrator : {"compiled", "scipy"}, default "compiled"
        The integration loop for the compiled right-hand side.

    Returns
    -------
    TrajectoryResult
        The flown segments, the events (name, flight time [s]) in time order, the pitch
        programme's rate [deg/s], the orbit reached and the target (altitudes [m],
        inclination [rad], semi-major axis [m], eccentricity [1]), the mission, the count of
        right-hand-side evaluations, notes, and the flexible stage-1 run (or None).

    Raises
    ------
    ConfigError
        When the config has no vehicle or no solid stage, the pitch kick does not start
        before stage-1 burn-out, or the grid fins fly without a gain schedule or with
        non-zero integral gains.
    ValueError
        When ``integrator`` is neither "compiled" nor "scipy".
    AnalysisError
        When the flight fails: no lift-off, no pitch rate in the bounds reaching the target
        apogee, an integrator failure, a ground impact, or the flexible model asked for with
        ``reference=True``.
    """
    cfg = loaded.config
    require_vehicle(cfg, loaded.path, "trajectory")
    st = cfg.analyses.trajectory
    ms = build_mission(cfg, loaded.where)
    g = cfg.mission.guidance
    if integrator not in ("compiled", "scipy"):
        raise ValueError(f"integrator must be 'compiled' or 'scipy', not {integrator!r}")
    fl = Flight(ms, st.rtol if rtol is None else rtol, atol, method, st.max_step_s, reference,
                 integrator)
    law = AscentLaw(g.vertical_rise_s, g.vertical_rise_s + g.kick_duration_s,
                    float(np.radians(g.pitch_kick_deg)), ms.y_plane)
    t_rel, y0 = release(ms)
    events = [(n, t) for t, n in ms.breakpoints if t <= ms.t_last] + [
        ("lift-off (hold-down release)", t_rel)]
    stage1 = _fly_stage1(fl, law, t_rel, y0)
    flex = None
    if st.model == "flexible":
        stage1, flex = _fly_stage1_flexible(fl, stage1, t_rel, y0, loaded)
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
                                _target_dict(cfg), ms, fl.counter.n, notes, flex)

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
