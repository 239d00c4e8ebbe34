"""The ascent's flight model: the mission built from the config (launch state, schedule,
tables, gains), the flight model in both forms (the readable
:func:`launcher_cli.physics.flight.reference.rhs`, the compiled
:mod:`launcher_cli.physics.flight.compiled`)
and the integration of one span (the compiled DOP853 of
:mod:`launcher_cli.physics.flight.integrator`, or scipy's ``solve_ivp``, the reference)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from launcher_cli.config.schema import Config, Vehicle
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.model.mass import stage_times
from launcher_cli.model.mass_tables import (
    ThrustTableRows,
    part_diameters,
    props_from_tables,
    solid_tables,
    thrust_table,
)
from launcher_cli.model.vehicle import aero_of, grid_fins, lateral_jets, thrust_of
from launcher_cli.physics.earth import enu_basis, launch_state
from launcher_cli.physics.flight.compiled import N_STATE, CompiledFlight, compile_flight
from launcher_cli.physics.flight.guidance import (
    GuidanceLaw,
)
from launcher_cli.physics.flight.integrator import (
    EVENT_NONE,
    STATUS_TOO_SMALL,
    dop853,
)
from launcher_cli.physics.flight.quaternion import dcm_to_quat
from launcher_cli.physics.flight.reference import FlightModel, derived, rhs

__all__ = ["GROUND_MARGIN_M", "ATOL_SCALE", "Segment", "TrajectoryResult", "Mission",
           "build_mission", "reference_model", "compiled_model", "ThrustSchedule", "NO_THRUST",
           "Flight", "terminal"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]
Model = FlightModel | CompiledFlight


# The ground-impact event fires 50 m below the ellipsoid (project choice: clear of the pad
# altitude and of the geodetic closed form's millimetre noise near the surface).
GROUND_MARGIN_M = 50.0


# Absolute tolerance scales per state (rtol times): 1 km, 1 m/s, 1e-2 (quaternion),
# 1e-2 rad/s, 1e-2 rad (fins), 100 N m (the jets' valve moments: an error dM of the lag
# acts over its time constant tau_j, moving the body rate by dM tau_j / I, which is the
# rates' 1e-2 rad/s at dM = 1e-2 I / tau_j; 1e2 N m holds that for I >= 300 kg m^2 at
# tau_j = 0.03 s, the shipped vehicle's smallest inertia being 1.3e3 kg m^2).  A scalar
# atol on this mix of metres and radians would cap the attitude at that atol.
ATOL_SCALE = np.array([1e3] * 3 + [1.0] * 3 + [1e-2] * 4 + [1e-2] * 3 + [1e-2] * 2
                      + [1e2] * 3)


@dataclass
class Segment:
    """One integrated span of the flight with its dense output.

    Attributes
    ----------
    name : str
        What the span is (``"12.0-30.5 s"``, ``"coast"``, ``"upper-module burn"``).
    t : ndarray
        The integrator's time steps [s], shape (n,).
    y : ndarray
        The states at ``t``, shape (n, 18) (the layout of
        :mod:`launcher_cli.physics.flight.reference`: ECI position [m], inertial velocity
        [m/s], quaternion [1], body rates [rad/s], fin deflections [rad], the jets' valve
        moments [N m]).
    sol : callable
        The dense output: the state (18,) at a time [s] within the span.
    model : FlightModel or CompiledFlight, optional
        The flight model the span was flown with.
    """

    name: str
    t: F
    y: F
    sol: object
    model: Model | None = None

    def until(self, t_end: float) -> Segment:
        """This segment cut at ``t_end`` (its dense output kept).

        Parameters
        ----------
        t_end : float
            The new end [s], within the span.

        Returns
        -------
        Segment
            The steps before ``t_end`` and the state at ``t_end`` from the dense output.
        """
        keep = self.t < t_end
        y_end = np.asarray(self.sol(t_end))  # type: ignore[operator]
        return Segment(self.name, np.append(self.t[keep], t_end),
                       np.vstack([self.y[keep], y_end]), self.sol, self.model)


@dataclass
class TrajectoryResult:
    """A flown ascent (:func:`launcher_cli.model.ascent.fly`).

    Attributes
    ----------
    segments : list of Segment
        The flown spans in time order, from release.
    events : list of (str, float)
        Each event's name and flight time [s].
    pitch_rate_deg_s : float
        The pitch programme's rate [deg/s].
    orbit : dict of str to float
        The orbit at the end: ``perigee_altitude_m``, ``apogee_altitude_m``,
        ``semi_major_axis_m`` [m], ``inclination_rad`` [rad], ``eccentricity`` [1].
    target : dict of str to float
        The target orbit: ``perigee_altitude_m``, ``apogee_altitude_m`` [m],
        ``inclination_rad`` [rad].
    mission : Mission
        The mission flown.
    rhs_evaluations : int
        Right-hand-side evaluations of the whole flight, the shooting runs included.
    notes : list of str
        What the flight decided (the pitch rate solved, the burn's cut-off, ...).
    flex : FlexRun or None
        The flexible stage-1 run (:mod:`launcher_cli.model.flexible`), or None.
    """

    segments: list[Segment]
    events: list[tuple[str, float]]
    pitch_rate_deg_s: float
    orbit: dict[str, float]
    target: dict[str, float]
    mission: Mission
    rhs_evaluations: int
    notes: list[str] = field(default_factory=list)
    flex: Any = None             # model.flexible.FlexRun of a flexible stage 1, else None

    def state_at(self, t: float) -> F:
        """The state at t; before release (hold-down) the state at release.

        Parameters
        ----------
        t : float
            Flight time [s].

        Returns
        -------
        ndarray
            The state (18,): ECI position [m], inertial velocity [m/s], quaternion [1],
            body rates [rad/s], fin deflections [rad], the jets' valve moments [N m].

        Raises
        ------
        ValueError
            When ``t`` is after the end of the flight.
        """
        if t < self.segments[0].t[0]:
            return np.asarray(self.segments[0].y[0])
        for s in self.segments:
            if s.t[0] - 1e-9 <= t <= s.t[-1] + 1e-9:
                return np.asarray(s.sol(t))  # type: ignore[operator]
        raise ValueError(f"t = {t} s is outside the flight")

    @property
    def t_end(self) -> float:
        """The end of the flight [s]."""
        return float(self.segments[-1].t[-1])


@dataclass
class Mission:
    """The ascent's inputs built from the config (:func:`build_mission`).

    Attributes
    ----------
    cfg : Config
        The config.
    vehicle : Vehicle
        Its vehicle.
    r0, v0 : ndarray
        ECI position [m] and inertial velocity [m/s] of the pad at t = 0, shape (3,).
    q0 : ndarray
        Attitude at t = 0 (body to ECI, scalar first) [1], shape (4,): body x up, body y
        the launch-plane normal.
    y_plane : ndarray
        The launch-plane normal (body y at lift-off), ECI unit vector [1], shape (3,).
    breakpoints : list of (float, str)
        Scheduled events (flight time [s], name) in time order: ignitions, pitch kick,
        burn-outs, separations, fairing jettison.
    t_bo1, t_last : float
        Stage-1 and last solid-stage burn-out [s].
    diam : list of (float, float, float)
        :func:`~launcher_cli.model.mass_tables.part_diameters` of the vehicle [m].
    thrust : callable
        ``thrust(t)``: vacuum thrust [N] and nozzle exit area [m^2] at flight time t [s].
    aero : callable or None
        :func:`~launcher_cli.model.vehicle.aero_of` of the vehicle.
    tables : list of (float, float, ndarray, ndarray)
        :func:`~launcher_cli.model.mass_tables.solid_tables` of the solid phases.
    thrust_table : list
        :func:`~launcher_cli.model.mass_tables.thrust_table` of ``thrust``.
    aero_table : tuple of ndarray, optional
        Mach [1], ``C_A`` [1], ``C_N_alpha`` [1/rad], centre-of-pressure station [m].
    wind_table : tuple of ndarray, optional
        Altitude [m], east and north wind [m/s].
    fin_gains : tuple of ndarray, optional
        The fin loop's gain schedule: time [s], ``K_a`` [rad/rad], ``K_r`` [s].
    """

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
    """The mission of a config: launch state, event schedule, mass, thrust, aerodynamic
    and wind tables, and the fin gains.

    Parameters
    ----------
    cfg : Config
        The config (``vehicle``, ``mission.launch_site`` with its latitude, longitude and
        azimuth [deg] and altitude [m], ``mission.guidance`` [s, deg],
        ``mission.atmosphere.wind``).
    where : callable
        ``where(*key_path)``: the config location (``"file, line N"``) of a key, for the
        messages.

    Returns
    -------
    Mission
        The ascent's inputs, SI.

    Raises
    ------
    ConfigError
        When the vehicle has no solid stage, the pitch kick does not start before stage-1
        burn-out, or the grid fins lack a gain schedule or have non-zero integral gains.
    """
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
    diam = part_diameters(v)
    edges = sorted({t for t, _ in bps if t <= t_last} | {t_last})
    tables = solid_tables(v, edges, diam)
    thrust = thrust_of(v)
    ae = v.aerodynamics
    aero_table = None if ae is None else tuple(np.asarray(x, float) for x in (
        ae.mach, ae.axial_coefficient, ae.normal_force_slope_per_rad,
        ae.centre_of_pressure_station_m))
    wind = cfg.mission.atmosphere.wind
    wind_table = None if wind is None else tuple(np.asarray(x, float) for x in (
        wind.altitude_m, wind.east_m_s, wind.north_m_s))
    return Mission(cfg, v, r0, v0, q0, y_plane, bps, times[0].burnout, t_last, diam,
                   thrust, aero_of(v), tables, thrust_table(v, thrust),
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


def _control(ms: Mission, fins_on: bool) -> dict[str, object]:
    """Attitude-control and effector parameters of the flight model (both paths)."""
    v = ms.vehicle
    ac = ms.cfg.mission.attitude_control
    fins, jets = grid_fins(v), lateral_jets(v)
    # the fins' second-order actuator and delay by the one first-order reduction
    # (physics/effectors.py); an ideal actuator keeps a 1 ms lag for the integrator
    tau = max(fins.actuator.equivalent_time_constant, 1e-3) if fins else 0.02
    # the jets' valve (delay, then a first-order lag) by the same reduction, tau + delay:
    # the actuator margins' jet phase and the flexible flight's roll jets read (lateral_jets)
    jet_tau = jets.actuator.equivalent_time_constant if jets else 0.0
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
        jet_roll_moment=jets.roll_moment if jets else 0.0, jet_tau=jet_tau,
        fins_active=bool(fins) and fins_on, fin_gains=ms.fin_gains)


def reference_model(ms: Mission, command, tables, thrust, fins: bool = True) -> FlightModel:
    """The reference flight model (Python callables; :func:`physics.flight.reference.rhs`).

    Parameters
    ----------
    ms : Mission
        The mission (aerodynamics, wind, effectors, attitude control, fin gains).
    command : callable
        ``command(t, r, v)``: the commanded frame ``C_ci`` (3, 3) at flight time ``t`` [s],
        ECI position ``r`` [m] and velocity ``v`` [m/s] (a guidance law's ``command``).
    tables : list of (float, float, ndarray, ndarray)
        Mass tables per phase [a, b) [s]: node times [s] (n,) and rows (n, 4) of mass
        [kg], CG station [m], roll and pitch inertia [kg m^2].
    thrust : callable
        ``thrust(t)``: vacuum thrust [N] and nozzle exit area [m^2] at ``t`` [s].
    fins : bool, default True
        Whether the grid fins are active (False: the jets alone control).

    Returns
    -------
    FlightModel
        The model :func:`launcher_cli.physics.flight.reference.rhs` flies.
    """
    wind = ms.wind_table
    wind_fn = None
    if wind is not None:
        wa, we, wnn = wind

        def wind_fn(h: float) -> tuple[float, float]:
            return float(np.interp(h, wa, we)), float(np.interp(h, wa, wnn))

    return FlightModel(mass_props=lambda t: props_from_tables(tables, t), thrust=thrust,
                       aero=ms.aero, command=command, wind=wind_fn,  # type: ignore[arg-type]
                       **_control(ms, fins))  # type: ignore[arg-type]


def compiled_model(ms: Mission, law: GuidanceLaw, tables, thrust: ThrustTableRows,
                    fins: bool = True) -> CompiledFlight:
    """The same model pre-sampled for the compiled right-hand side.

    Parameters
    ----------
    ms : Mission
        The mission (aerodynamic and wind tables, effectors, attitude control, fin gains).
    law : GuidanceLaw
        The guidance law (its ``packed()`` parameters).
    tables : list of (float, float, ndarray, ndarray)
        Mass tables per phase [a, b) [s], as in :func:`reference_model`.
    thrust : list
        Thrust node tables (:func:`~launcher_cli.model.mass_tables.thrust_table`).
    fins : bool, default True
        Whether the grid fins are active.

    Returns
    -------
    CompiledFlight
        The compiled model.
    """
    return compile_flight(tables, thrust, ms.aero_table, ms.wind_table, law.packed(),
                          **_control(ms, fins))  # type: ignore[arg-type]


@dataclass(frozen=True)
class ThrustSchedule:
    """One thrust schedule in both forms: the reference's callable, the compiled table.

    Attributes
    ----------
    of : callable
        ``of(t)``: vacuum thrust [N] and nozzle exit area [m^2] at flight time t [s].
    table : list
        The same as node tables (:func:`~launcher_cli.model.mass_tables.thrust_table`).
    """

    of: Callable[[float], tuple[float, float]]
    table: ThrustTableRows
NO_THRUST = ThrustSchedule(lambda t: (0.0, 0.0), [])


class _Counter:
    def __init__(self) -> None:
        self.n = 0


@dataclass
class Flight:
    """What every phase needs: the mission and the integrator settings.

    Attributes
    ----------
    ms : Mission
        The mission.
    rtol : float
        Relative tolerance [1].
    atol : float or ndarray or None
        Absolute tolerance in the state's units; None: ``rtol`` times :data:`ATOL_SCALE`.
    method : str
        The integration method ("DOP853", or a ``solve_ivp`` method).
    max_step : float
        Largest step [s].
    reference : bool
        Fly the readable reference right-hand side.
    integrator : {"compiled", "scipy"}
        The integration loop of the compiled right-hand side.
    counter : object
        Counts the right-hand-side evaluations (``counter.n``).
    """

    ms: Mission
    rtol: float
    atol: float | F | None
    method: str
    max_step: float
    reference: bool
    integrator: str = "compiled"
    counter: _Counter = field(default_factory=_Counter)

    def model(self, law: GuidanceLaw, tables, thrust: ThrustSchedule, fins: bool = True) -> Model:
        """The flight model of a phase, reference or compiled as :attr:`reference` says.

        Parameters
        ----------
        law : GuidanceLaw
            The phase's guidance law.
        tables : list of (float, float, ndarray, ndarray)
            Mass tables per phase [a, b) [s], as in :func:`reference_model`.
        thrust : ThrustSchedule
            The phase's thrust (vacuum thrust [N], exit area [m^2] versus time [s]).
        fins : bool, default True
            Whether the grid fins are active.

        Returns
        -------
        FlightModel or CompiledFlight
            The model.
        """
        if self.reference:
            return reference_model(self.ms, law.command, tables, thrust.of, fins)
        return compiled_model(self.ms, law, tables, thrust.table, fins)

    def integrate(self, fm: Model, t0: float, t1: float, y0: F, max_step: float | None = None,
                  events=None, rtol: float | None = None, dense: bool = True):
        """Integrate one span with this flight's settings (the compiled DOP853 or
        ``solve_ivp``), counting the right-hand-side evaluations.

        Parameters
        ----------
        fm : FlightModel or CompiledFlight
            The flight model.
        t0, t1 : float
            Start and end of the span [s].
        y0 : ndarray
            The state at ``t0``, shape (18,).
        max_step : float, optional
            Largest step [s]; None: :attr:`max_step`.
        events : list of callable, optional
            Terminal events (:func:`terminal`); the compiled integrator takes one.
        rtol : float, optional
            Relative tolerance [1]; None: :attr:`rtol`.
        dense : bool, default True
            Keep the dense output.

        Returns
        -------
        sol : object
            The integrator's solution (``t`` [s], ``sol``, ``t_events`` [s], ``nfev``,
            ...).
        y : ndarray
            The states at ``sol.t``, shape (18, n), quaternions renormalised.

        Raises
        ------
        ValueError
            When the compiled integrator is given more than one event.
        AnalysisError
            When the integrator fails or the vehicle hits the ground
            (``GROUND_MARGIN_M`` below the ellipsoid).
        """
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
    and ``integrator`` "compiled" is flown by :func:`physics.flight.integrator.dop853`
    (the loop compiled too); anything else by ``scipy.integrate.solve_ivp``, the
    reference."""
    atol = np.maximum(rtol * ATOL_SCALE, 1e-15) if atol is None else atol
    events = events or []
    if isinstance(fm, CompiledFlight) and method == "DOP853" and integrator == "compiled":
        if len(events) > 1:
            raise ValueError("the compiled integrator locates one phase event")
        ev = events[0] if events else None
        sol = dop853(fm, t0, t1, y0, rtol, np.broadcast_to(np.asarray(atol, float), (N_STATE,)),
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


def terminal(fn, kind: int, direction: int = -1, **par):
    """A terminal event: ``fn`` for scipy, ``kind`` (and ``par``: ``normal``, ``cutoff``)
    for the compiled integrator (the same function, :mod:`physics.flight.integrator`).

    Parameters
    ----------
    fn : callable
        ``fn(t, y)``: zero at the event (flight time ``t`` [s], state ``y``).
    kind : int
        The compiled integrator's event (``EVENT_APOGEE``, ``EVENT_CIRCULAR``).
    direction : int, default -1
        scipy's event direction (-1: ``fn`` falling through zero; the compiled integrator
        always takes -1).
    **par
        ``normal``: the target-plane normal, ECI unit vector [1] (3,); ``cutoff``: the
        ``v_go`` cut-off [m/s].

    Returns
    -------
    callable
        ``fn`` itself, with ``terminal``, ``direction``, ``kind`` and ``par`` set as
        attributes.
    """
    fn.terminal = True
    fn.direction = direction
    fn.kind = kind
    for k, v in par.items():
        setattr(fn, k, v)
    return fn
