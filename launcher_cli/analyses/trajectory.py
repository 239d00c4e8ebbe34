"""``lvdyn trajectory``: 6-DOF ascent of the launcher and the flight conditions of the others.

Mission profile (the paper's introduction): the three solid stages put the upper composite
on an elliptic orbit whose apogee is the target altitude, it coasts to apogee, and the
upper module circularises there.  Guidance: vertical rise, pitch kick, gravity turn
(zero angle of attack on the air-relative velocity) through stage 1; then a linear pitch
programme in the instantaneous orbit plane from the flight-path angle at stage-1 burn-out,
its rate solved (brentq) so that the apogee after the last solid burn-out is the target;
coast along the velocity to apogee; the upper module burns horizontally until the perigee
reaches the target or its propellant runs out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from launcher_cli.analyses.common import AnalysisResult, require_vehicle
from launcher_cli.analyses.flight_point import grid_fins, lateral_jets, thrust_of
from launcher_cli.analyses.vehicle_model import beam_at, stage_times
from launcher_cli.config import LoadedConfig
from launcher_cli.config.checks import vehicle_parts
from launcher_cli.config.schema import Config, Vehicle
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.physics.earth import enu_basis, launch_state, orbit_elements
from launcher_cli.physics.flight import FlightModel, dcm_to_quat, derived, quat_to_dcm, rhs
from launcher_cli.physics.massprops import mass_properties
from launcher_cli.physics.propulsion import G0

__all__ = ["TrajectoryResult", "Segment", "fly", "flight_conditions", "run",
           "build_mission"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]


@dataclass
class Segment:
    name: str
    t: F
    y: F
    sol: object
    model: FlightModel | None = None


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
        d = 2.6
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
    i_roll = float(np.sum(0.5 * ms * rad**2) + np.sum(0.25 * b.points.m) +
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


# ----------------------------------------------------------------------------- guidance

def _frame(x: F, y_hint: F) -> F:
    x = x / np.linalg.norm(x)
    y = y_hint - (y_hint @ x) * x
    y = y / np.linalg.norm(y)
    return np.column_stack([x, y, np.cross(x, y)])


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
    tables = []
    edges = sorted({t for t, _ in bps if t <= t_last} | {t_last})
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        ts, rows = _table(v, a, b, 25, diam)
        tables.append((a, b, ts, rows))
    return Mission(cfg, v, r0, v0, q0, y_plane, bps, times[0].burnout, t_last, diam,
                   thrust_of(v), _aero_of(v), tables)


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


def _model(ms: Mission, command, tables, thrust, fins: bool = True) -> FlightModel:
    v = ms.vehicle
    ac = ms.cfg.mission.attitude_control
    wind = ms.cfg.mission.atmosphere.wind
    wind_fn = None
    if wind is not None:
        wa, we, wnn = (np.asarray(wind.altitude_m), np.asarray(wind.east_m_s),
                       np.asarray(wind.north_m_s))

        def wind_fn(h: float) -> tuple[float, float]:
            return float(np.interp(h, wa, we)), float(np.interp(h, wa, wnn))

    fins, jets = grid_fins(v), lateral_jets(v)
    # the fins' second-order actuator and delay by the one first-order reduction
    # (physics/effectors.py); an ideal actuator keeps a 1 ms lag for the integrator
    tau = max(fins.actuator.equivalent_time_constant, 1e-3) if fins else 0.02
    return FlightModel(
        mass_props=lambda t: _props_from_tables(tables, t), thrust=thrust,
        aero=ms.aero,  # type: ignore[arg-type]
        s_ref=v.aerodynamics.reference_area_m2 if v.aerodynamics else 1.0, command=command,
        wn=ac.natural_frequency_rad_s, zeta=ac.damping_ratio,
        wn_roll=ac.roll_natural_frequency_rad_s,
        fin_k=fins.pitch_area if fins else 0.0,
        fin_station=fins.station if fins else 0.0,
        fin_max=fins.max_deflection if fins else 0.0,
        fin_rate=fins.max_rate if fins else 1.0, fin_tau=tau,
        jet_force=jets.force if jets else 0.0,
        jet_station=jets.station if jets else 0.0,
        jet_roll_moment=jets.roll_moment if jets else 0.0,
        wind=wind_fn, fins_active=fins)


def _in_plane(r: F, v: F, theta: float, normal: F | None = None) -> F:
    """Frame with x at pitch ``theta`` above the local horizontal, in the plane of r and v
    (or the plane with unit ``normal`` through r)."""
    up = r / np.linalg.norm(r)
    if normal is None:
        h = v - (v @ up) * up
        h = h / np.linalg.norm(h)
        x = np.cos(theta) * h + np.sin(theta) * up
    else:
        h = np.cross(normal, up)
        h = h / np.linalg.norm(h)
        # yaw steering: spread the out-of-plane velocity over the velocity still to be
        # gained (a plane change then costs about (v.n)^2 / (2 dV) instead of |v.n|)
        to_gain = max(_V_ORBIT - float(np.linalg.norm(v)), _TO_GAIN_MIN)
        yaw = float(np.clip(-(v @ normal) / to_gain, -_YAW_MAX, _YAW_MAX))
        x = np.cos(theta) * h + np.sin(theta) * up + yaw * normal
    return _frame(x, np.cross(h, up))


_V_ORBIT = 7.5e3        # [m/s] the order of the orbital speed to be reached
_TO_GAIN_MIN = 300.0    # [m/s]
_YAW_MAX = 0.3


def _v_go(r: F, v: F, normal: F) -> F:
    """Velocity still to be gained for a circular orbit at the current radius, in the plane
    with unit ``normal``."""
    up = r / np.linalg.norm(r)
    h = np.cross(normal, up)
    h = h / np.linalg.norm(h)
    return np.sqrt(3.986004418e14 / np.linalg.norm(r)) * h - v


def target_plane_normal(r: F, v: F, inclination: float) -> F:
    """Unit normal of the plane of inclination ``inclination`` through r, the one nearer the
    current angular momentum: n = (sin i sin W, -sin i cos W, cos i), n . r = 0."""
    x, y, z = r / np.linalg.norm(r)
    rxy = np.hypot(x, y)
    arg = float(np.clip(-z / np.tan(inclination) / rxy, -1.0, 1.0)) if abs(
        np.tan(inclination)) > 1e-12 else 0.0
    phi = np.arctan2(y, x)
    h = np.cross(r, v)
    h = h / np.linalg.norm(h)
    best = None
    for om in (phi + np.arcsin(arg), phi + np.pi - np.arcsin(arg)):
        n = np.array([np.sin(inclination) * np.sin(om), -np.sin(inclination) * np.cos(om),
                      np.cos(inclination)])
        if best is None or n @ h > best @ h:
            best = n
    assert best is not None
    return best


def _ground_event(fm: FlightModel):
    def ev(t: float, y: F) -> float:
        return float(derived(t, y, fm)["alt"]) + 50.0
    ev.terminal = True  # type: ignore[attr-defined]
    ev.direction = -1  # type: ignore[attr-defined]
    return ev


class _Counter:
    def __init__(self) -> None:
        self.n = 0


_ATOL_SCALE = np.array([1e3] * 3 + [1.0] * 3 + [1e-2] * 4 + [1e-2] * 3 + [1e-2] * 2)


def _integrate(fm: FlightModel, t0: float, t1: float, y0: F, rtol: float,
               atol: float | F | None, max_step: float, counter: _Counter, events=None,
               method: str = "DOP853"):
    """One event-free span; ``atol`` None: rtol times the per-state scales (a scalar atol
    on a 15-state mix of metres and radians would cap the attitude at that atol)."""
    atol = np.maximum(rtol * _ATOL_SCALE, 1e-15) if atol is None else atol
    def f(t: float, y: F) -> F:
        counter.n += 1
        return rhs(t, y, fm)

    evs = [_ground_event(fm)] + (events or [])
    sol = solve_ivp(f, (t0, t1), y0, method=method, rtol=rtol, atol=atol, max_step=max_step,
                    dense_output=True, events=evs)
    if sol.status == -1:
        raise AnalysisError(f"trajectory: the integrator failed at t = {sol.t[-1]:.3f} s "
                            f"({sol.message})")
    if len(sol.t_events[0]):
        raise AnalysisError(f"trajectory: the vehicle hit the ground at t = "
                            f"{sol.t_events[0][0]:.2f} s (guidance or thrust too low?)")
    y = sol.y.copy()
    y[6:10] /= np.linalg.norm(y[6:10], axis=0)
    return sol, y


def _ascent_command(ms: Mission, t_kick: float, t_kick_end: float, kick: float,
                    upper: tuple[float, float, float, F] | None):
    """Commanded frame C_ci(t, r, v) for the solid-stage ascent.

    Vertical rise; pitch-over by ``kick`` in the launch plane; the kicked attitude held until
    the air-relative flight-path angle has come down to it; then zero angle of attack
    (gravity turn); after stage-1 burn-out (``upper = (t0, theta0, rate, normal)``) a linear
    pitch programme in the target orbit plane.
    """
    from launcher_cli.physics.earth import OMEGA_E

    y0 = ms.y_plane
    th_hold = np.pi / 2 - kick

    def cmd(t: float, r: F, v: F) -> F:
        up = r / np.linalg.norm(r)
        if upper is not None and t >= upper[0]:
            t0, th0, rate, normal = upper
            th = float(np.clip(th0 + rate * (t - t0), np.radians(-30), np.radians(89)))
            return _in_plane(r, v, th, normal)
        if t < t_kick:
            return _frame(up, y0)
        h = np.cross(up, y0)                 # downrange: up x (down x up) = down
        if t < t_kick_end:
            th = np.pi / 2 - kick * (t - t_kick) / (t_kick_end - t_kick)
            return _frame(np.cos(th) * h + np.sin(th) * up, y0)
        vrel = v - np.array([-OMEGA_E * r[1], OMEGA_E * r[0], 0.0])
        fpa = np.arcsin(np.clip(vrel @ up / np.linalg.norm(vrel), -1.0, 1.0))
        if fpa > th_hold:
            return _frame(np.cos(th_hold) * h + np.sin(th_hold) * up, y0)
        return _frame(vrel, y0)

    return cmd


def fly(loaded: LoadedConfig, progress: Progress | None = None,
        rtol: float | None = None, method: str = "DOP853", stop_at_last_burnout: bool = False,
        atol: float | None = None) -> TrajectoryResult:
    cfg = loaded.config
    require_vehicle(cfg, loaded.path, "trajectory")
    st = cfg.analyses.trajectory
    rtol = st.rtol if rtol is None else rtol
    ms = build_mission(cfg, loaded.where)
    g = cfg.mission.guidance
    counter = _Counter()
    kick = np.radians(g.pitch_kick_deg)
    t_kick, t_kick_end = g.vertical_rise_s, g.vertical_rise_s + g.kick_duration_s
    # hold-down: the vehicle leaves the pad when sea-level thrust first exceeds its weight
    t_rel = 0.0
    for tt in np.linspace(0.0, min(10.0, ms.t_bo1), 2001):
        tv, ae = ms.thrust(float(tt))
        m_now = _props_from_tables(ms.tables, float(tt))[0]
        if tv - 101325.0 * ae > m_now * G0:
            t_rel = float(tt)
            break
    else:
        raise AnalysisError("trajectory: the first stage's thrust never exceeds the lift-off "
                            "weight in its first 10 s")
    from launcher_cli.physics.earth import OMEGA_E
    c, s_ = np.cos(OMEGA_E * t_rel), np.sin(OMEGA_E * t_rel)
    rot = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    q_rel = dcm_to_quat(rot @ quat_to_dcm(ms.q0))
    y0 = np.concatenate([rot @ ms.r0, rot @ ms.v0, q_rel, [0.0, 0.0, OMEGA_E], np.zeros(2)])
    y0[10:13] = quat_to_dcm(q_rel).T @ np.array([0.0, 0.0, OMEGA_E])   # body rate of the pad
    edges = sorted({t for t, _ in ms.breakpoints if t_rel < t <= ms.t_last} |
                   {t_rel, ms.t_last})
    events = [(t, n) for t, n in ms.breakpoints if t <= ms.t_last] + [
        (t_rel, "lift-off (hold-down release)")]
    segs: list[Segment] = []

    def run_span(t_from: float, y_from: F, upper: tuple[float, float, float, F], tol: float,
                 record: bool) -> F:
        # above the sensible atmosphere (after stage-1 burn-out) the jets alone control
        fm = _model(ms, _ascent_command(ms, t_kick, t_kick_end, kick, upper), ms.tables,
                    ms.thrust, fins=False)
        y = y_from
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            if b <= t_from + 1e-12:
                continue
            a = max(a, t_from)
            sol, yy = _integrate(fm, a, b, y, tol, atol, st.max_step_s, counter,
                                 method=method)
            if record:
                segs.append(Segment(f"{a:.1f}-{b:.1f} s", sol.t, yy.T, sol.sol, fm))
            y = yy[:, -1]
        return y

    # stage 1 up to its burn-out, then the programme
    fm1 = _model(ms, _ascent_command(ms, t_kick, t_kick_end, kick, None), ms.tables,
                 ms.thrust)
    y = y0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if a >= ms.t_bo1:
            break
        sol, yy = _integrate(fm1, a, b, y, rtol, atol, st.max_step_s, counter,
                             method=method)
        segs.append(Segment(f"{a:.1f}-{b:.1f} s", sol.t, yy.T, sol.sol, fm1))
        y = yy[:, -1]
    if progress:
        progress(1, 4, "trajectory: stage 1 flown")
    y_bo1 = y
    r, v = y_bo1[0:3], y_bo1[3:6]
    th0 = float(np.arcsin(np.clip((r @ v) / (np.linalg.norm(r) * np.linalg.norm(v)), -1, 1)))
    target = cfg.mission.target_orbit
    normal = target_plane_normal(r, v, np.radians(target.inclination_deg))
    notes = []
    if g.upper_pitch_rate_deg_s is not None:
        rate = np.radians(g.upper_pitch_rate_deg_s)
    else:
        def miss(rate_deg: float) -> float:
            try:
                yl = run_span(ms.t_bo1, y_bo1, (ms.t_bo1, th0, np.radians(rate_deg), normal),
                              st.shooting_rtol, False)
            except AnalysisError:          # pitched into the ground: far too low
                return -target.apogee_altitude_m - 1e7
            if float(yl[0:3] @ yl[3:6]) < 0:
                # descending at burn-out: the apogee is behind the vehicle, too low
                return -target.apogee_altitude_m - 1e6
            el = orbit_elements(yl[0:3], yl[3:6])
            return el.apogee_altitude - target.apogee_altitude_m

        lo, hi = g.pitch_rate_bounds_deg_s
        f_lo, f_hi = miss(lo), miss(hi)
        if np.sign(f_lo) == np.sign(f_hi):
            raise AnalysisError(
                f"trajectory: no pitch rate in [{lo}, {hi}] deg/s gives the target apogee "
                f"{target.apogee_altitude_m / 1e3:.0f} km (apogee misses {f_lo / 1e3:.1f} and "
                f"{f_hi / 1e3:.1f} km): widen mission.guidance.pitch_rate_bounds_deg_s or "
                "check the vehicle's performance")
        rate = np.radians(brentq(miss, lo, hi, xtol=1e-6))
        notes.append(f"pitch rate solved for the {target.apogee_altitude_m / 1e3:.0f} km "
                     "apogee")
    if progress:
        progress(2, 4, "trajectory: pitch programme solved")
    y = run_span(ms.t_bo1, y_bo1, (ms.t_bo1, th0, rate, normal), rtol, True)
    ev_list = [(n, t) for t, n in events]
    el = orbit_elements(y[0:3], y[3:6])
    if stop_at_last_burnout:
        return TrajectoryResult(segs, ev_list, float(np.degrees(rate)), _orbit_dict(el),
                                _target_dict(cfg), ms, counter.n, notes)
    # coast to apogee, upper composite only
    v_ = ms.vehicle
    t_sep = ms.t_last + v_.stages[-1].motor.separation_delay_s
    ends = [t_sep] + ([v_.fairing.jettison_time_s] if v_.fairing else [])
    t_c = max(ends)
    um = v_.upper_module
    coast_tab = [(ms.t_last, t_c + 1e6, *_table(v_, t_c + 1.0, t_c + 2.0, 2, ms.diam))]

    def coast_cmd(t: float, r: F, v: F) -> F:
        return _frame(v, np.cross(v, r))

    fmc = _model(ms, coast_cmd, ms.tables + coast_tab, lambda t: (0.0, 0.0), fins=False)

    def apogee(t: float, yy: F) -> float:
        return float(yy[0:3] @ yy[3:6])
    apogee.terminal = True  # type: ignore[attr-defined]
    apogee.direction = -1  # type: ignore[attr-defined]
    period = 2 * np.pi * np.sqrt(max(el.a, 6.4e6) ** 3 / 3.986004418e14)
    if float(y[0:3] @ y[3:6]) > 0:
        sol, yy = _integrate(fmc, ms.t_last, ms.t_last + period, y, rtol, atol, 30.0,
                             counter, events=[apogee], method=method)
        segs.append(Segment("coast", sol.t, yy.T, sol.sol, fmc))
        y = yy[:, -1]
        t_apo = float(sol.t[-1])
    else:
        t_apo = ms.t_last
        notes.append("the last solid burn-out is past apogee: the upper module burns at once")
    ev_list += [(f"{v_.stages[-1].name} separation", t_sep), ("apogee", t_apo)]
    if progress:
        progress(3, 4, "trajectory: coast to apogee")
    # upper-module circularisation burn, centred on apogee: thrust along the velocity to
    # be gained v_go = sqrt(mu/r) h - v (h horizontal in the target plane), cut-off at
    # |v_go| < 0.5 m/s or when the propellant is gone
    if um is not None and um.tanks:
        mdot = um.engine.thrust_N / (um.engine.isp_s * G0)
        fills0 = [tk.fill_fraction for tk in um.tanks]
        liquid = sum(tk.density_kg_m3 * np.pi * tk.radius_m**2 * tk.height_m * f
                     for tk, f in zip(um.tanks, fills0, strict=True))
        t_burn = liquid / mdot
        m_u = _props(v_, t_c + 1.0, None, ms.diam)[0]
        dv_need = float(np.linalg.norm(_v_go(y[0:3], y[3:6], normal)))
        t_need = m_u * (1 - np.exp(-dv_need / (um.engine.isp_s * G0))) / mdot
        t_start = max(t_apo - 0.5 * min(t_need, t_burn), ms.t_last)
        if t_start < t_apo and segs[-1].name == "coast":
            seg = segs[-1]
            keep = seg.t < t_start
            y = np.asarray(seg.sol(t_start))  # type: ignore[operator]
            segs[-1] = Segment("coast", np.append(seg.t[keep], t_start),
                               np.vstack([seg.y[keep], y]), seg.sol, seg.model)
        t_off = t_start + t_burn

        def fills_of(t: float) -> list[float]:
            frac = float(np.clip(1 - (t - t_start) / t_burn, 0.0, 1.0))
            return [f * frac for f in fills0]

        tab = [(t_start, t_off + 1e6, *_table(v_, t_start, t_off, 15, ms.diam, fills_of))]

        def burn_cmd(t: float, r: F, v: F) -> F:
            vg = _v_go(r, v, normal)
            return _frame(vg, np.cross(r, vg) if np.linalg.norm(vg) > 1e-6 else normal)

        def thrust_u(t: float) -> tuple[float, float]:
            return (um.engine.thrust_N, 0.0) if t < t_off else (0.0, 0.0)

        fmu = _model(ms, burn_cmd, tab, thrust_u, fins=False)

        def circular(t: float, yy: F) -> float:
            return float(np.linalg.norm(_v_go(yy[0:3], yy[3:6], normal))) - 0.5
        circular.terminal = True  # type: ignore[attr-defined]
        circular.direction = -1  # type: ignore[attr-defined]
        sol, yy = _integrate(fmu, t_start, t_off, y, rtol, atol, 2.0, counter,
                             events=[circular], method=method)
        segs.append(Segment("upper-module burn", sol.t, yy.T, sol.sol, fmu))
        y = yy[:, -1]
        cut = "circular" if len(sol.t_events[1]) else "propellant depleted"
        ev_list += [("upper-module ignition", t_start), (f"upper-module cut-off ({cut})",
                                                           float(sol.t[-1]))]
        notes.append(f"upper module burned {sol.t[-1] - t_start:.1f} s of {t_burn:.1f} s "
                     f"({cut}; {dv_need:.0f} m/s needed at apogee)")
    el = orbit_elements(y[0:3], y[3:6])
    if progress:
        progress(4, 4, "trajectory: done")
    return TrajectoryResult(segs, sorted(ev_list, key=lambda e: e[1]), float(np.degrees(rate)),
                            _orbit_dict(el), _target_dict(cfg), ms, counter.n, notes)


def _orbit_dict(el) -> dict[str, float]:
    return {"perigee_altitude_m": el.perigee_altitude, "apogee_altitude_m": el.apogee_altitude,
            "inclination_rad": el.inclination, "semi_major_axis_m": el.a,
            "eccentricity": el.e}


def _target_dict(cfg: Config) -> dict[str, float]:
    t = cfg.mission.target_orbit
    return {"perigee_altitude_m": t.perigee_altitude_m, "apogee_altitude_m":
            t.apogee_altitude_m, "inclination_rad": float(np.radians(t.inclination_deg))}


# ----------------------------------------------------------------------------- outputs

def _samples(res: TrajectoryResult, dt: float) -> tuple[F, F, list[FlightModel]]:
    """Time samples of every segment with the model each was flown with."""
    ts, ys, models = [], [], []
    for s in res.segments:
        n = max(2, int(np.ceil((s.t[-1] - s.t[0]) / dt)) + 1)
        tt = np.linspace(s.t[0], s.t[-1], n)
        ts.append(tt)
        yy = np.asarray(s.sol(tt)).T  # type: ignore[operator]
        yy[:, 6:10] /= np.linalg.norm(yy[:, 6:10], axis=1)[:, None]
        ys.append(yy)
        assert s.model is not None
        models += [s.model] * n
    return np.concatenate(ts), np.concatenate(ys), models


def _model_for(ms: Mission) -> FlightModel:
    """The ascent model for evaluating outputs (no command needed)."""
    return _model(ms, lambda *_: np.eye(3), ms.tables, ms.thrust)


def flight_conditions(loaded: LoadedConfig, res: TrajectoryResult,
                      times: list[float] | None = None) -> dict[str, F]:
    """Frozen-time quantities for the pitch-plane linear model at the requested times
    (default: every flight_condition_interval_s to stage-1 burn-out and at max qbar)."""
    cfg = loaded.config
    ms = res.mission
    v = ms.vehicle
    st = cfg.analyses.trajectory
    ts_s, ys, _ = _samples(res, 0.5)
    fm = _model_for(ms)
    q_all = np.array([float(derived(t, y, fm)["qbar"]) if t <= ms.t_last else 0.0
                      for t, y in zip(ts_s, ys, strict=True)])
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
    for t in times:
        t = float(np.clip(t, 0.0, min(res.t_end, ms.t_last)))
        y = res.state_at(t)
        d = derived(t, y, fm)
        m, xcg, _, it = _props_from_tables(ms.tables, t)
        qbar = float(d["qbar"])
        c_a, c_na, xcp = ms.aero(float(d["mach"])) if ms.aero else (0.0, 0.0, 0.0)
        s_ref = v.aerodynamics.reference_area_m2 if v.aerodynamics else 0.0
        out["time"].append(t)
        out["velocity"].append(float(d["speed"]))
        out["dynamic_pressure"].append(qbar)
        out["mach"].append(float(d["mach"]))
        out["mass"].append(m)
        out["cg"].append(xcg)
        out["pitch_inertia"].append(it)
        out["thrust"].append(float(d["thrust"]))
        out["mu_alpha"].append(qbar * s_ref * c_na * (xcg - xcp) / it)
        out["mu_c_fins"].append(fins.pitch_moment_per_rad(qbar, xcg) / it if fins else 0.0)
        out["mu_c_jets"].append(abs(jets.pitch_moment(xcg)) / it if jets else 0.0)
        out["altitude"].append(float(d["alt"]))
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
    ts, ys, models = _samples(res, st.output_interval_s)
    rows = []
    for t, y, fm in zip(ts, ys, models, strict=True):
        d = derived(t, y, fm)
        m, xcg, ix, it = fm.mass_props(t)
        r, vv = y[0:3], y[3:6]
        fpa = float(np.arcsin(np.clip((r @ d["v_rel"]) / (np.linalg.norm(r) * max(
            float(d["speed"]), 1e-9)), -1, 1)))
        axial = float(d["thrust"]) / m
        x_body = np.asarray(d["c_bi"])[:, 0]
        pitch = float(np.arcsin(np.clip(x_body @ r / np.linalg.norm(r), -1.0, 1.0)))
        rows.append([float(d["alt"]), float(d["lat"]), float(d["lon"]), float(np.linalg.norm(vv)),
                     float(d["speed"]), fpa, float(d["alpha"]), float(d["beta"]),
                     float(d["mach"]), float(d["qbar"]), axial / 9.80665, m, xcg, ix, it,
                     float(d["thrust"]), y[13], y[14], pitch])
    a = np.array(rows)
    out = AnalysisResult("trajectory", payload=(res, ts, ys, a))
    out.add("/trajectory/time", ts, "s", "flight time")
    out.add("/trajectory/position_eci", ys[:, 0:3], "m", "position, ECI (aligned with ECEF at "
            "lift-off)")
    out.add("/trajectory/velocity_eci", ys[:, 3:6], "m s-1", "inertial velocity, ECI")
    out.add("/trajectory/quaternion", ys[:, 6:10], "1", "attitude, body to ECI, scalar first")
    out.add("/trajectory/omega_body", ys[:, 10:13], "rad s-1", "body rates")
    names = [("altitude", "m", "geodetic altitude"), ("latitude", "rad", "geodetic latitude"),
             ("longitude", "rad", "longitude"), ("inertial_speed", "m s-1", "inertial speed"),
             ("relative_speed", "m s-1", "Earth-relative (air) speed"),
             ("flight_path_angle", "rad", "Earth-relative flight-path angle"),
             ("alpha", "rad", "angle of attack"), ("beta", "rad", "sideslip angle"),
             ("mach", "1", "Mach number"), ("dynamic_pressure", "Pa", "dynamic pressure"),
             ("axial_load_factor", "1", "thrust acceleration / g0"), ("mass", "kg", "mass"),
             ("cg", "m", "CG station from the nose"), ("roll_inertia", "kg m2", "roll inertia"),
             ("pitch_inertia", "kg m2", "pitch inertia"), ("thrust", "N", "thrust"),
             ("fin_pitch", "rad", "grid-fin pitch deflection"),
             ("fin_yaw", "rad", "grid-fin yaw deflection"),
             ("pitch_angle", "rad", "body axis above the local (geocentric) horizontal")]
    for k, (n, u, ln) in enumerate(names):
        out.add(f"/trajectory/{n}", a[:, k], u, ln)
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
    out.summary += [
        f"pitch programme rate {res.pitch_rate_deg_s:.4f} deg/s "
        f"({'given' if given else 'solved for the apogee'})",
        f"orbit: perigee {o['perigee_altitude_m'] / 1e3:.1f} km (target "
        f"{tg['perigee_altitude_m'] / 1e3:.1f}), apogee {o['apogee_altitude_m'] / 1e3:.1f} km "
        f"(target {tg['apogee_altitude_m'] / 1e3:.1f}), inclination "
        f"{np.degrees(o['inclination_rad']):.2f} deg (target "
        f"{np.degrees(tg['inclination_rad']):.2f})",
        f"max qbar {a[:, 9].max() / 1e3:.1f} kPa at t = {ts[int(np.argmax(a[:, 9]))]:.1f} s; "
        f"{res.rhs_evaluations} right-hand-side evaluations"] + res.notes
    return out
