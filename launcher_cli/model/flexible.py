"""The flexible stage-1 ascent (``analyses.trajectory.model: flexible``): the vehicle model
of :mod:`launcher_cli.physics.flight.flexible` built from the same functions as ``margins``
and flown one flight-computer sample at a time.

One model of the vehicle: the modes (frequency, generalised mass, shapes and slopes at the
fins, the centre of pressure, the nozzle and each sensor unit, blended), the slosh
pendulums (SP-106), the actuator, the sensors' lags and anti-alias filters come from
:func:`launcher_cli.model.flight_point.flight_points` at flight times
``mode_interval_s`` apart along the rigid stage-1 ascent (the conditions there: speed,
dynamic pressure, Mach, thrust), and the gains and filters from
:func:`launcher_cli.model.vehicle.autopilot_at` at each sample.  Nothing is re-derived here.
Mode signs are aligned from one flight time to the next (the eigen-solver's sign is
arbitrary): a mode whose station vector turns by more than 90 deg is flipped.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from launcher_cli.config.schema import Config
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.model.flight_point import Conditions, flight_points
from launcher_cli.model.vehicle import autopilot_at, grid_fins, lateral_jets
from launcher_cli.physics.flight.compiled import CompiledFlight
from launcher_cli.physics.flight.flexible import (
    M_MASS,
    M_OMEGA,
    M_S_CP,
    M_S_FIN,
    M_S_GYRO,
    M_S_IMU,
    M_S_NOZ,
    M_Z_CP,
    M_Z_FIN,
    M_Z_NOZ,
    M_ZETA,
    MODE_COLS,
    N_PROBE,
    N_RIGID,
    PEND_COLS,
    PR_AMPLITUDE,
    PR_EXC_END,
    PR_EXC_START,
    PR_EXTRA_DELAY,
    PR_GAIN_SCALE,
    PR_PERT_END,
    PR_PERT_START,
    Q_HINGE,
    Q_LENGTH,
    Q_MASS,
    Q_ZETA,
    Computer,
    FlexModel,
    FlexParams,
    FlexTables,
    Layout,
    advance,
    advance_split,
    fly_kernel,
    identify_response,
    jet_hold,
    multisine,
)
from launcher_cli.physics.pitch_loop import FlightPoint

__all__ = ["FlexRun", "Loads", "loads", "hermite_curvature", "stiffness_at", "mode_signs",
           "flex_tables", "flex_params", "fly_flexible", "SampledSolution", "steps_per_sample",
           "conditions_along", "node_times", "FlexProblem", "prepare_flexible",
           "integrate", "Probe", "FrequencyResponse", "sensor_offsets", "fin_verdicts",
           "AT_LIMIT"]

F = NDArray[np.float64]

# RK4 step bounds: h w <= 0.5 on every oscillator (the modes, the actuator, the
# anti-alias filters), h / tau <= 1 on the first-order sensor lags.  RK4 damps an oscillator
# by (h w)^6 / 144 a step, a numerical damping ratio (h w)^5 / 144 = 2e-4 at 0.5, a twentieth
# of the structural 0.005, and shifts its phase by (h w)^5 / 120 a step; a lag at h / tau = 1
# keeps its decay to 1 % (RK4's 1 - 1 + 1/2 - 1/6 + 1/24 against exp(-1)).
H_OMEGA_MAX = 0.5
H_LAG_MAX = 1.0


@dataclass
class FlexRun:
    """A flown flexible stage 1: every sample's full state and the computer's signals."""

    time: F              # (n,) sample times [s]
    y: F                 # (n, size) the flexible state at each sample
    command: F           # (n, 2) the commands computed at each sample (pitch, yaw) [rad]
    sensed: F            # (n, 4) theta_0, q_0, theta_1, q_1 the computer read [rad, rad/s]
    applied: F           # (n, 2) the command acting on the actuator after the sample [rad]
    layout: Layout
    tables: FlexTables
    params: FlexParams
    model: FlexModel
    points: list[FlightPoint]
    steps_per_sample: int
    sample_rate_hz: float
    loads: Loads | None = None   # set by the analysis (:func:`loads`)
    nfev: int = 0                # right-hand-side evaluations
    control: F | None = None     # (n, 2) the computer's output before the probes [rad]
    frequency_response: FrequencyResponse | None = None   # the excitation probe's result
    jet_command: F | None = None  # (n,) the roll jets' moment command at each sample [N m]


@dataclass(frozen=True)
class FrequencyResponse:
    """The broken-loop response identified by the excitation probe."""

    time: float          # the window's centre [s]
    omega: F             # [rad/s]
    response: NDArray[np.complex128]   # L(j omega), negative feedback [1]
    curve_omega: F | None = None   # margins' predicted loop: its frequency grid [rad/s]
    curve: NDArray[np.complex128] | None = None   # and L(j omega) there (the analysis sets it)

    @property
    def gain_db(self) -> F:
        return np.asarray(20 * np.log10(np.abs(self.response)), dtype=float)

    @property
    def phase_deg(self) -> F:
        return np.asarray(np.degrees(np.angle(self.response)), dtype=float)


@dataclass(frozen=True)
class Probe:
    """The probes at the pitch actuator command (SI): the multi-sine over
    [exc_start, exc_end) and the gain and extra delay over [pert_start, pert_end)."""

    exc_start: float = 0.0
    exc_end: float = 0.0
    omegas: tuple[float, ...] = ()
    amplitude: float = 0.0         # [rad]
    pert_start: float = 0.0
    pert_end: float = 0.0
    gain_scale: float = 1.0
    extra_delay: float = 0.0

    def excited(self, t: float) -> bool:
        return bool(self.omegas) and self.exc_start - 1e-9 <= t < self.exc_end - 1e-9

    def perturbed(self, t: float) -> bool:
        return self.pert_start - 1e-9 <= t < self.pert_end - 1e-9


def probe_of(cfg: Config, t0: float, t1: float, dt: float) -> Probe:
    """The probes of ``analyses.trajectory`` checked against the flexible stage 1
    [t0, t1] [s] and the computer's sample period dt [s]."""
    st = cfg.analyses.trajectory
    kw: dict = {}
    ex, lp = st.excitation, st.loop_perturbation
    for key, w in (("excitation", ex), ("loop_perturbation", lp)):
        if w is not None and (w.start_s < t0 - 1e-9 or w.end_s > t1 + 1e-9):
            raise ConfigError(f"config: analyses.trajectory.{key}: the window [{w.start_s:g}, "
                              f"{w.end_s:g}] s is not within the flexible stage 1 "
                              f"[{t0:.2f}, {t1:.2f}] s")
    if ex is not None:
        om = tuple(float(w) for w in ex.frequencies_rad_s)
        if max(om) >= np.pi / dt:
            raise ConfigError("config: analyses.trajectory.excitation.frequencies_rad_s: "
                              f"at or above the computer's Nyquist frequency {np.pi / dt:g} "
                              "rad/s")
        settle = 2 * np.pi / min(om)
        if ex.end_s - ex.start_s < 2 * settle:
            raise ConfigError("config: analyses.trajectory.excitation: the window must be at "
                              "least two periods of the lowest frequency (one to settle, one "
                              f"to identify): {2 * settle:.2f} s")
        kw.update(exc_start=ex.start_s, exc_end=ex.end_s, omegas=om,
                  amplitude=float(np.radians(ex.amplitude_deg)))
    if lp is not None:
        kw.update(pert_start=lp.start_s, pert_end=lp.end_s, gain_scale=lp.gain_scale,
                  extra_delay=lp.extra_delay_s)
    return Probe(**kw)


class SampledSolution:
    """Linear interpolation of the rigid states between the samples (a Segment's ``sol``)."""

    def __init__(self, t: F, y: F) -> None:
        self.t, self.y = t, y

    def __call__(self, tq):
        tq_arr = np.atleast_1d(np.asarray(tq, float))
        out = np.empty((self.y.shape[1], tq_arr.size))
        for i in range(self.y.shape[1]):
            out[i] = np.interp(tq_arr, self.t, self.y[:, i])
        return out[:, 0] if np.ndim(tq) == 0 else out


def _align(prev: F, cur: F) -> float:
    return -1.0 if float(prev @ cur) < 0 else 1.0


def _station_vector(fp: FlightPoint, j: int) -> F:
    m = fp.modes[j]
    return np.array([m.effector_displacement, m.effector_slope, m.nozzle_displacement,
                     m.nozzle_slope, *m.imu_slopes, *m.gyro_slopes])


def mode_signs(points: list[FlightPoint]) -> F:
    """(n_t, n_modes) the sign that makes each mode continuous in time (module docstring)."""
    nm = len(points[0].modes)
    out = np.ones((len(points), nm))
    for k, fp in enumerate(points):
        if len(fp.modes) != nm:
            raise AnalysisError(f"trajectory (flexible): the flight point at t = {fp.time:g} s "
                                f"has {len(fp.modes)} modes, the first {nm}")
        if k:
            for j in range(nm):
                out[k, j] = out[k - 1, j] * _align(_station_vector(points[k - 1], j),
                                                   _station_vector(fp, j))
    return out


def flex_tables(points: list[FlightPoint]) -> FlexTables:
    """The mode and pendulum tables of the flight points, signs aligned in time."""
    nt = len(points)
    nm = len(points[0].modes)
    names = list(dict.fromkeys(p.name for fp in points for p in fp.pendulums))
    npd = len(names)
    modes = np.zeros((nt, nm, MODE_COLS))
    pend = np.zeros((nt, npd, PEND_COLS))
    have = np.zeros((nt, npd), dtype=bool)
    signs = mode_signs(points)
    for k, fp in enumerate(points):
        for j, m in enumerate(fp.modes):
            s = signs[k, j]
            modes[k, j, [M_OMEGA, M_ZETA, M_MASS]] = m.omega, m.damping_ratio, \
                m.generalized_mass
            modes[k, j, [M_Z_FIN, M_S_FIN, M_Z_CP, M_S_CP, M_Z_NOZ, M_S_NOZ, M_S_IMU,
                         M_S_GYRO]] = s * np.array([
                             m.effector_displacement, m.effector_slope, m.cp_displacement,
                             m.cp_slope, m.nozzle_displacement, m.nozzle_slope, m.imu_slope,
                             m.gyro_slope])
        for p in fp.pendulums:
            i = names.index(p.name)
            have[k, i] = True
            pend[k, i, [Q_MASS, Q_LENGTH, Q_HINGE, Q_ZETA]] = p.mass, p.length, \
                p.hinge_station, p.damping_ratio
    # a tank without a pendulum at a time (no axial acceleration: SP-106 has none) carries
    # no mass there; its geometry is the nearest time's, so its angle stays defined
    for i in range(npd):
        ks = np.flatnonzero(have[:, i])
        for empty in np.flatnonzero(~have[:, i]):
            near = int(ks[np.argmin(np.abs(ks - empty))])
            pend[empty, i] = pend[near, i]
            pend[empty, i, Q_MASS] = 0.0
    return FlexTables(np.array([fp.time for fp in points]), modes, pend)


def flex_params(cfg: Config, fp: FlightPoint) -> FlexParams:
    """Actuator, limits, sensors, model terms and gust of the flexible model."""
    v = cfg.vehicle
    assert v is not None
    fins = grid_fins(v)
    if fins is None or fp.actuator_frequency is None:
        raise ConfigError("config: vehicle.effectors.grid_fins: the flexible ascent flies "
                          "stage 1 on the grid fins with their second-order actuator")
    gust = cfg.analyses.trajectory.flexible.gust
    g = dict(gust_t0=gust.time_s, gust_length=gust.duration_s, gust_east=gust.east_m_s,
             gust_north=gust.north_m_s, shear=gust.shear_per_m,
             shear_altitude=gust.shear_altitude_m) if gust is not None else {}
    jets = lateral_jets(v)
    return FlexParams(
        fp.actuator_frequency, fp.actuator_damping, fins.max_deflection, fins.max_rate,
        fp.imu_bandwidth or 0.0, fp.gyro_bandwidth or 0.0, fp.imu_anti_alias or 0.0,
        fp.gyro_anti_alias or 0.0,
        fp.nozzle_station if fp.nozzle_station is not None else 0.0,
        fp.thrust_follower and fp.nozzle_station is not None, fp.bending_aerodynamics, **g,
        valve_tau=jets.actuator.time_constant if jets is not None else 0.0)


def steps_per_sample(tables: FlexTables, params: FlexParams, dt: float) -> int:
    """RK4 steps per sample period within :data:`H_OMEGA_MAX` and :data:`H_LAG_MAX`."""
    w = [params.actuator_wn, params.imu_anti_alias, params.gyro_anti_alias]
    if tables.n_modes:
        w.append(float(tables.modes[:, :, M_OMEGA].max()))
    lag = max(params.imu_bandwidth, params.gyro_bandwidth,
              1.0 / params.valve_tau if params.valve_tau > 0 else 0.0)
    return max(1, int(np.ceil(dt * max(w) / H_OMEGA_MAX)),
               int(np.ceil(dt * lag / H_LAG_MAX)))


def conditions_along(rigid: CompiledFlight, sol, times: F) -> list[Conditions]:
    """Flight conditions at ``times`` on a flown (rigid) stage 1 (``sol``: its dense state)."""
    ys = np.array([np.asarray(sol(float(t))) for t in times]).reshape(len(times), -1)
    o = rigid.outputs(np.asarray(times, float), ys[:, :N_RIGID])
    return [Conditions(float(t), float(o["speed"][k]), float(o["qbar"][k]),
                       float(o["mach"][k]), float(o["thrust"][k]))
            for k, t in enumerate(times)]


def node_times(t0: float, t1: float, interval: float) -> F:
    """Flight times from t0 to just before t1 (the fins' phase ends at t1), ``interval``
    apart, both ends included [s]."""
    n = max(1, int(np.ceil((t1 - t0) / interval)))
    return np.linspace(t0, t1 - 1e-3, n + 1)


@dataclass
class FlexProblem:
    """A flexible stage 1 ready to fly: the model, the computer's data, the sample times."""

    cfg: Config
    model: FlexModel
    points: list[FlightPoint]
    times: F                  # sample times [s]
    dt: float                 # sample period [s]
    n_sub: int                # RK4 steps per sample
    nd: int                   # whole samples of the loop's delay
    frac: float               # the rest of the delay [s]
    y0: F                     # the flexible state at the first sample
    gains: F                  # (n, 3) K_a, K_r, K_i at each sample
    attitude_filter: tuple
    rate_filter: tuple
    prewarp: bool
    probe: Probe = Probe()
    sensor_offsets: F | None = None   # (n, 4) the sensor errors added to each sample's
    #                                   (theta_0, q_0, theta_1, q_1) [rad, rad/s]; None: 0
    jet_nd: int = 0           # whole samples of the roll jets' delay
    jet_frac: float = 0.0     # the rest of it [s]


def prepare_flexible(cfg: Config, rigid: CompiledFlight, state_of, t0: float, t1: float,
                     y0: F, where=None) -> FlexProblem:
    """The flexible model of [t0, t1] [s] (the fin phase) from the rigid state ``y0`` (15,),
    the modes and tanks at rest.  ``state_of(t)``: the rigid stage-1 state at t, for the
    flight conditions of the frozen flight points."""
    st = cfg.analyses.trajectory.flexible
    v = cfg.vehicle
    assert v is not None
    times = node_times(t0, t1, st.mode_interval_s)
    conds = conditions_along(rigid, state_of, times)
    pts = flight_points(cfg, conds, st.n_modes, st.element_length_m, st.slosh, where)
    for fp in pts:
        if fp.phase != "fins":
            raise AnalysisError(f"trajectory (flexible): t = {fp.time:g} s is not in the fin "
                                "phase")
    tables = flex_tables(pts)
    params = flex_params(cfg, pts[0])
    model = FlexModel(rigid, tables, params)
    rate = v.autopilot.sample_rate_hz
    if rate <= 0:
        raise ConfigError("config: vehicle.autopilot.sample_rate_hz: the flexible ascent "
                          "needs the flight computer's sample rate")
    dt = 1.0 / rate
    n_sub = st.steps_per_sample or steps_per_sample(tables, params, dt)
    ap0 = autopilot_at(cfg, pts[0], where)
    delay = pts[0].actuator_delay + ap0.computation_delay
    nd = int(np.floor(delay / dt + 1e-12))
    n = int(np.floor((t1 - t0) / dt + 1e-9))
    ts = t0 + dt * np.arange(n + 1)
    if ts[-1] < t1 - 1e-9:
        ts = np.append(ts, t1)
    gains = np.empty((len(ts), 3))
    for k, t in enumerate(ts):
        ap = autopilot_at(cfg, replace(pts[0], time=float(t)), where)
        if ap.attitude_filter != ap0.attitude_filter or ap.rate_filter != ap0.rate_filter:
            raise AnalysisError("trajectory (flexible): the filters change along stage 1")
        gains[k] = ap.attitude_gain, ap.rate_gain, ap.integral_gain
    y = np.zeros(model.layout.size)
    y[:N_RIGID] = y0[:N_RIGID]          # the rigid body (a rigid state's valve moments left)
    # the roll jets: the computation delay plus the valve's (lateral_jets, as the jet
    # phase's actuator of flight_points)
    jets = lateral_jets(v)
    jet_delay = ap0.computation_delay + (jets.actuator.delay if jets is not None else 0.0)
    nd_j = int(np.floor(jet_delay / dt + 1e-12))
    return FlexProblem(cfg, model, pts, ts, dt, n_sub, nd, delay - nd * dt, y, gains,
                       ap0.attitude_filter, ap0.rate_filter, st.prewarp,
                       probe_of(cfg, t0, t1, dt), sensor_offsets(cfg, len(ts)), nd_j,
                       jet_delay - nd_j * dt)


def sensor_offsets(cfg: Config, n: int) -> F | None:
    """(n, 4) the sensor errors of ``analyses.trajectory.flexible.sensor_errors`` at n
    samples, added to the sensed (theta_0, q_0, theta_1, q_1) [rad, rad/s]: the biases plus
    independent Gaussian noise of the configured standard deviations, drawn from its seed
    (numpy's default generator, one draw of (n, 4) standard normals); None without them."""
    se = cfg.analyses.trajectory.flexible.sensor_errors
    if se is None:
        return None
    bias = np.radians([se.imu_bias_deg[0], se.gyro_bias_deg_s[0], se.imu_bias_deg[1],
                       se.gyro_bias_deg_s[1]])
    sigma = np.radians([se.imu_noise_deg, se.gyro_noise_deg_s] * 2)
    noise = np.random.default_rng(se.seed).standard_normal((n, 4))
    return np.asarray(bias + sigma * noise, dtype=float)


def _scipy_advance(model: FlexModel, method: str, rtol: float, atol: F):
    """A sample period by scipy's ``solve_ivp`` on the same right-hand side (the reference
    integrator of the benchmark), split at the delay like :func:`advance`."""
    from scipy.integrate import solve_ivp

    nfev = [0]

    def span(ta: float, tb: float, y: F, u: F) -> F:
        if tb - ta <= 1e-12:
            return y

        def f(t: float, yy: F) -> F:
            return model.rhs(t, yy, u)

        sol = solve_ivp(f, (ta, tb), y, method=method, rtol=rtol, atol=atol)
        nfev[0] += sol.nfev
        out = sol.y[:, -1].copy()
        out[6:10] /= np.linalg.norm(out[6:10])
        p = model.params
        out[13:15] = np.clip(out[13:15], -p.fin_max, p.fin_max)
        out[N_RIGID:N_RIGID + 2] = np.clip(out[N_RIGID:N_RIGID + 2], -p.fin_rate, p.fin_rate)
        return out

    def step(t: float, y: F, h: float, frac: float, u_old: F, u_new: F, _n: int) -> F:
        return span(t + frac, t + h, span(t, t + frac, y, u_old), u_new)

    return step, nfev


def integrate(pb: FlexProblem, method: str = "rk4", rtol: float = 1e-8,
              atol: F | None = None, compiled: bool = True) -> FlexRun:
    """Fly the sample loop of ``pb``: each sample the computer reads the sensors and
    computes its command, which reaches the actuator after the loop's delay; between samples
    the vehicle is integrated by the compiled RK4 (``method="rk4"``, ``pb.n_sub`` steps a
    sample) or by scipy's ``solve_ivp`` (``method`` a scipy method name, ``rtol``,
    ``atol``: the benchmark's reference).

    With ``method="rk4"`` the whole loop runs compiled
    (:func:`~launcher_cli.physics.flight.flexible.fly_kernel`); ``compiled=False`` runs it
    in Python (:class:`~launcher_cli.physics.flight.flexible.Computer`,
    :func:`~launcher_cli.physics.flight.flexible.advance`), the loop the scipy methods
    fly and the compiled loop's test reference."""
    if method == "rk4" and compiled:
        ys, cmds, ctrl, sensed, applied, jets = _fly_compiled(pb)
        nfev = None
    else:
        ys, cmds, ctrl, sensed, applied, jets, nfev = _fly_python(pb, method, rtol, atol)
    model, ts, dt, pr = pb.model, pb.times, pb.dt, pb.probe
    run = FlexRun(ts, ys, cmds, sensed, applied, model.layout, model.tables, model.params,
                  model, pb.points, pb.n_sub, 1.0 / dt)
    run.nfev = (nfev[0] if nfev is not None else 4 * pb.n_sub * (len(ts) - 1))
    run.control = ctrl
    run.jet_command = jets
    if pr.omegas:
        om = np.asarray(pr.omegas, float)
        # identified after one period of the lowest frequency (the loop's transient)
        t_a = pr.exc_start + 2 * np.pi / float(om.min())
        run.frequency_response = FrequencyResponse(
            0.5 * (pr.exc_start + pr.exc_end), om,
            identify_response(ts, cmds[:, 0], ctrl[:, 0], om, t_a, pr.exc_end))
    return run


def _offsets(pb: FlexProblem) -> F:
    return (np.zeros((len(pb.times), 4)) if pb.sensor_offsets is None
            else np.ascontiguousarray(pb.sensor_offsets, dtype=float))


def _not_finite(t: float) -> AnalysisError:
    return AnalysisError(f"trajectory (flexible): the state is not finite at t = {t:.3f} s "
                         "(the loop diverged)")


def _fly_compiled(pb: FlexProblem) -> tuple[F, F, F, F, F, F]:
    """The sample loop by :func:`~launcher_cli.physics.flight.flexible.fly_kernel`."""
    comp = Computer(pb.attitude_filter, pb.rate_filter, pb.dt, pb.prewarp)
    pr = pb.probe
    probe = np.zeros(N_PROBE)
    probe[[PR_EXC_START, PR_EXC_END, PR_AMPLITUDE]] = pr.exc_start, pr.exc_end, pr.amplitude
    probe[[PR_PERT_START, PR_PERT_END]] = pr.pert_start, pr.pert_end
    probe[[PR_GAIN_SCALE, PR_EXTRA_DELAY]] = pr.gain_scale, pr.extra_delay
    fa = [np.ascontiguousarray(x, dtype=float) for x in comp.fa]
    fr = [np.ascontiguousarray(x, dtype=float) for x in comp.fr]
    ys, cmds, ctrl, sensed, applied, jets, bad = fly_kernel(  # type: ignore[call-arg]
        np.ascontiguousarray(pb.times, dtype=float), float(pb.dt), int(pb.n_sub), int(pb.nd),
        float(pb.frac), int(pb.jet_nd), float(pb.jet_frac),
        np.ascontiguousarray(pb.gains, dtype=float), *fa, *fr, probe,
        np.asarray(pr.omegas, dtype=float), _offsets(pb),
        np.ascontiguousarray(pb.y0, dtype=float), *pb.model.kernel_args)
    if bad >= 0:
        raise _not_finite(float(pb.times[bad]))
    return ys, cmds, ctrl, sensed, applied, jets


def _fly_python(pb: FlexProblem, method: str, rtol: float, atol: F | None):
    """The sample loop in Python, each period by ``advance`` (RK4) or by scipy."""
    model, ts, dt = pb.model, pb.times, pb.dt
    lay = model.layout
    nfev = None
    if method == "rk4":
        step = advance
    else:
        a = np.full(lay.size, 1e-9) if atol is None else atol
        sp, nfev = _scipy_advance(model, method, rtol, a)

        def step(mm, t, y, h, frac, u_old, u_new, n):
            return sp(t, y, h, frac, u_old, u_new, n)
    comp = Computer(pb.attitude_filter, pb.rate_filter, dt, pb.prewarp)
    nd, frac = pb.nd, pb.frac
    pr = pb.probe
    # the pitch command's delay while the margin probe's extra delay acts
    nd_p = int(np.floor((nd * dt + frac + pr.extra_delay) / dt + 1e-12))
    frac_p = nd * dt + frac + pr.extra_delay - nd_p * dt
    om = np.asarray(pr.omegas, float)
    offsets = _offsets(pb)
    y = pb.y0.copy()
    ys = np.empty((len(ts), lay.size))
    cmds = np.zeros((len(ts), 2))
    ctrl = np.zeros((len(ts), 2))
    sensed = np.zeros((len(ts), 4))
    applied = np.zeros((len(ts), 2))
    jets = np.zeros(len(ts))
    nd_j, frac_j = pb.jet_nd, pb.jet_frac

    def past(j: int, p: int) -> float:
        return float(cmds[j, p]) if j >= 0 else 0.0

    def jet(j: int) -> float:
        return float(jets[j]) if j >= 0 else 0.0

    for k, t in enumerate(ts):
        ys[k] = y
        jets[k] = model.roll_command(float(t), y)
        sensed[k] = model.measure(float(t), y) + offsets[k]
        ctrl[k] = comp.command(sensed[k], *pb.gains[k])
        cmds[k] = ctrl[k]
        pert = pr.perturbed(float(t))
        if pert:
            cmds[k, 0] *= pr.gain_scale
        if pr.excited(float(t)):
            cmds[k, 0] += float(multisine(np.array([t]), om, pr.amplitude)[0])
        if k == len(ts) - 1:
            break
        h = float(ts[k + 1] - t)
        m_sub = pb.n_sub if abs(h - dt) < 1e-12 else max(1, int(np.ceil(pb.n_sub * h / dt)))
        fr, fj = min(frac, h), min(frac_j, h)
        probe_delay = pert and pr.extra_delay > 0
        held = None if probe_delay else jet_hold(
            fr, fj, h, np.array([past(k - nd - 1, 0), past(k - nd - 1, 1), jet(k - nd_j - 1)]),
            np.array([past(k - nd, 0), past(k - nd, 1), jet(k - nd_j)]))
        if held is None:
            n0 = nd_p if probe_delay else nd
            u_new = np.array([past(k - n0, 0), past(k - nd, 1), jet(k - nd_j)])
            u_old = np.array([past(k - n0 - 1, 0), past(k - nd - 1, 1), jet(k - nd_j - 1)])
            applied[k] = u_new[:2]
            if method != "rk4":
                raise AnalysisError("trajectory (flexible): a period cut at two delays (the "
                                    "extra-delay probe, the jets' own delay) runs on RK4 only")
            f0 = min(frac_p, h) if probe_delay else fr
            y = advance_split(model, float(t), y, h, np.array([f0, fr, fj]), u_old, u_new,
                              m_sub)
        else:
            u_old, u_new = held
            applied[k] = u_new[:2]
            y = step(model, float(t), y, h, fr, u_old, u_new, m_sub)
        if not np.all(np.isfinite(y)):
            raise _not_finite(float(ts[k + 1]))
    return ys, cmds, ctrl, sensed, applied, jets, nfev


def fly_flexible(cfg: Config, rigid: CompiledFlight, state_of, t0: float, t1: float,
                 y0: F, where=None) -> FlexRun:
    """:func:`prepare_flexible` then :func:`integrate` with the compiled RK4."""
    return integrate(prepare_flexible(cfg, rigid, state_of, t0, t1, y0, where))

@dataclass
class Loads:
    """The loads of a flexible stage 1 (per sample, per plane: pitch, yaw)."""

    q_alpha: F                # (n,) qbar times the total angle of attack [Pa rad]
    qbar: F                   # (n,) [Pa], the gust included
    alpha_total: F            # (n,) [rad]
    sensor_stations: F        # (n_s,) [m] every sensor unit's station
    sensor_names: list[str]
    bending_deflection: F     # (n, n_s, 2) lateral bending displacement there [m]
    load_stations: F          # (n_l,) [m]
    bending_moment: F         # (n, n_l, 2) [N m]


def hermite_curvature(nodes: F, vec: F, x: F) -> F:
    """Second derivative (n_x, n) of the cubic Hermite field of the nodal vectors (the
    interpolation :func:`launcher_cli.physics.beam.hermite_field` differentiates once)."""
    e = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, len(nodes) - 2)
    h = nodes[e + 1] - nodes[e]
    xi = (x - nodes[e]) / h
    d2 = np.stack([(-6 + 12 * xi) / h**2, (-4 + 6 * xi) / h, (6 - 12 * xi) / h**2,
                   (-2 + 6 * xi) / h], axis=-1)
    dofs = 2 * e[:, None] + np.arange(4)[None, :]
    return np.einsum("xk,xkn->xn", d2, vec[dofs, :])


def stiffness_at(seg, x: F) -> F:
    """EI [N m^2] of the beam's segments at stations x (linear in each segment)."""
    out = np.empty(len(x))
    for i, xx in enumerate(x):
        k = int(np.clip(np.searchsorted(seg.x1, xx), 0, len(seg.x1) - 1))
        s = (xx - seg.x0[k]) / (seg.x1[k] - seg.x0[k])
        out[i] = seg.ei0[k] * (1 - s) + seg.ei1[k] * s
    return out


#: a peak within this fraction of its limit is at the limit (the hard stops hold the
#: deflection and the rate exactly on it; rounding of the RK4 steps' clip)
AT_LIMIT = 1e-6


def fin_verdicts(run: FlexRun) -> dict[str, bool]:
    """Whether the fins stayed off their limits over the flexible stage 1 (either plane):
    ``deflection``: the peak deflection below ``grid_fins.max_deflection_deg``, ``rate``: the
    peak rate below ``max_rate_deg_s``, each by :data:`AT_LIMIT` (the analysis' summary,
    the report's table and a campaign's requirements use this rule)."""
    lay, p = run.layout, run.params
    d = float(np.abs(run.y[:, 13:15]).max())
    r = float(np.abs(run.y[:, lay.act_rate:lay.act_rate + 2]).max())
    return {"deflection": d < p.fin_max * (1 - AT_LIMIT),
            "rate": r < p.fin_rate * (1 - AT_LIMIT)}


def loads(cfg: Config, run: FlexRun) -> Loads:
    """q-alpha, the bending displacement at every sensor unit and the bending moment
    ``EI sum_j Z_j'' eta_j`` (the modal-displacement method, with the flight's modes) at
    ``analyses.trajectory.flexible.load_stations_m``, from the same modes as the flight
    (:func:`launcher_cli.model.bending.compute_modes` at the flight points' times, signed as
    they were flown)."""
    from launcher_cli.model.bending import compute_modes
    from launcher_cli.model.flight_point import sensor_units
    from launcher_cli.physics.beam import hermite_field

    v = cfg.vehicle
    assert v is not None
    st = cfg.analyses.trajectory.flexible
    air = run.model.air(run.time, run.y[:, :N_RIGID])
    units = sensor_units(v, run.time[0])
    named = {u: x for rows in units.values() for u, x, _ in rows}
    sx = np.array(list(named.values()), dtype=float)
    lx = np.asarray(st.load_stations_m, dtype=float)
    n, nm = len(run.time), run.layout.n_modes
    defl = np.zeros((n, len(sx), 2))
    bend = np.zeros((n, len(lx), 2))
    if nm:
        times = [fp.time for fp in run.points]
        res = compute_modes(v, times, nm, st.element_length_m)
        signs = mode_signs(run.points)
        xe = run.points[0].effector_station
        zs = np.zeros((len(times), len(sx), nm))
        ms = np.zeros((len(times), len(lx), nm))
        for k, sl in enumerate(res.slices):
            vec = np.empty((2 * len(sl.nodes), nm))
            vec[0::2], vec[1::2] = sl.shape.T, sl.slope.T
            lo, hi = sl.nodes[0], sl.nodes[-1]
            d_e, _ = hermite_field(sl.nodes, vec, np.clip([xe], lo, hi))
            # the flight point's sign of each mode (the same eigen-solution), then the
            # flight's continuity sign
            s = np.array([np.sign(run.points[k].modes[j].effector_displacement * d_e[0, j])
                          or 1.0 for j in range(nm)]) * signs[k]
            d, _ = hermite_field(sl.nodes, vec, np.clip(sx, lo, hi))
            zs[k] = d * s
            if len(lx):
                ms[k] = (hermite_curvature(sl.nodes, vec, np.clip(lx, lo, hi))
                         * stiffness_at(sl.beam.segments, lx)[:, None]) * s
        lay = run.layout
        for p in range(2):
            eta = run.y[:, lay.eta + p * nm:lay.eta + (p + 1) * nm]
            for i in range(len(sx)):
                zi = np.array([np.interp(run.time, times, zs[:, i, j]) for j in range(nm)]).T
                defl[:, i, p] = np.sum(zi * eta, axis=1)
            for i in range(len(lx)):
                mi = np.array([np.interp(run.time, times, ms[:, i, j]) for j in range(nm)]).T
                bend[:, i, p] = np.sum(mi * eta, axis=1)
    return Loads(air[:, 0] * air[:, 1], air[:, 0], air[:, 1], sx, list(named), defl, lx,
                 bend)
