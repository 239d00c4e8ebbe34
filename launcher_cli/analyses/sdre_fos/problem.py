"""The SDRE-FOS problem of a config: plant, truth, controller, command and every check
(``check``), built before any simulation; the dispersed truth plants."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from launcher_cli.config import LoadedConfig
from launcher_cli.config.checks import vehicle_parts
from launcher_cli.errors import ConfigError
from launcher_cli.model.conditions import conditions_at
from launcher_cli.model.dispersions import dispersion_draws
from launcher_cli.model.flight_point import flight_points, vehicle_dispersions
from launcher_cli.model.vehicle import grid_fins, phase_at
from launcher_cli.physics.expressions import ExpressionError, ExpressionPlant, compile_expression
from launcher_cli.physics.pitch_loop import FlightPoint, disperse
from launcher_cli.physics.plants import ActuatedPlant, LauncherRigid, MissileBenchmark, Plant
from launcher_cli.physics.sdre import (
    RANK_TOL,
    SdreFailure,
    fos_gains_partial,
    fos_index,
    zoh_fast_slow,
)
from launcher_cli.physics.sdre_sim import (
    ControllerSettings,
    SimRecord,
    TruthSettings,
)

__all__ = ["SdreCase", "SdreResult", "Problem", "build_problem", "case_metrics", "check",
           "dispersion_values", "dispersed_truth", "RIGID_DISPERSIONS"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]
_SDC_TOL = 1e-9
#: most truth-plant integration steps of one simulated case (periods x subintervals x RK4
#: steps per subinterval): the fine history is stored, a few hundred MB at this size
MAX_TRUTH_STEPS = 2_000_000


@dataclass
class SdreCase:
    name: str
    aero_scale: float
    noise: bool
    record: SimRecord
    metrics: dict[str, float]
    dispersion: dict[str, float] = field(default_factory=dict)


@dataclass
class SdreResult:
    state_names: list[str]
    input_names: list[str]
    output_names: list[str]
    cases: list[SdreCase]
    command_time: F
    command_alpha: F
    alpha_index: int | None
    observability_index: int
    tracking: str = "regulation about the commanded trim point"
    source: str = ""


@dataclass
class Problem:
    nominal: Plant               # the controller's model
    truth_base: Plant            # the truth plant before scaling (no actuator states)
    x0: F
    ctl: ControllerSettings
    truth: TruthSettings
    command: Callable[[float], float]
    alpha_index: int | None      # the tracked state
    state_names: list[str]
    input_names: list[str]
    obs_index: int
    flight_point: FlightPoint | None = None
    length: float = 1.0          # vehicle length, for station dispersions [m]
    source: str = ""             # where the flight condition came from


def _launcher_point(loaded: LoadedConfig, trajectory: Path | None) -> tuple[FlightPoint, str]:
    cfg = loaded.config
    st = cfg.analyses.sdre_fos
    assert st is not None and st.plant.kind == "launcher"
    p = st.plant
    here = ("analyses", "sdre_fos", "plant")
    v = cfg.vehicle
    if v is None or v.aerodynamics is None or v.effectors.grid_fins is None:
        raise ConfigError(f"{loaded.where(*here)}: analyses.sdre_fos.plant: kind 'launcher' "
                          "needs vehicle.aerodynamics and vehicle.effectors.grid_fins")
    key = f"{loaded.where(*here)}: analyses.sdre_fos.plant"
    time = None if p.at == "max_qbar" else p.time_s     # neither given: at max qbar
    cond, source = conditions_at(loaded, time, key, p.flight_points, trajectory)
    if phase_at(v, cond.time) != "fins":        # before the flight point (and its sensors)
        raise ConfigError(f"{key}: at t = {cond.time:g} s the vehicle flies on the jets; the "
                          "launcher plant is the grid-fin phase (stage-1 burn)")
    fp = flight_points(cfg, [cond], n_modes=0, slosh=False, where=loaded.where)[0]
    return fp, source


def _vehicle_length(loaded: LoadedConfig) -> float:
    v = loaded.config.vehicle
    parts = vehicle_parts(v) if v is not None else []
    return float(max(p[3] for p in parts) - min(p[2] for p in parts)) if parts else 1.0


def _matrix(v: list[list[float]] | float | None, diag: list[float] | None, n: int,
            name: str, where: str) -> F:
    if diag is not None:
        if len(diag) != n:
            raise ConfigError(f"{where}: {name}_diag needs {n} values")
        return np.diag(np.asarray(diag, dtype=float))
    if v is None:
        raise ConfigError(f"{where}: give {name} or {name}_diag")
    a = np.atleast_2d(np.asarray(v, dtype=float))
    if a.shape != (n, n):
        raise ConfigError(f"{where}: {name} must be {n} x {n} (got {a.shape})")
    return a


def build_problem(loaded: LoadedConfig, trajectory: Path | None = None) -> Problem:
    """Plant, controller and truth settings from the config; bad input is a ConfigError."""
    cfg = loaded.config
    st = cfg.analyses.sdre_fos
    here = ("analyses", "sdre_fos")
    if st is None:
        raise ConfigError(f"{loaded.path}: analyses.sdre_fos: 'lvdyn sdre-fos-sim' needs "
                          "this section")
    w = loaded.where
    alpha_index: int | None = 0
    nominal: Plant
    fp: FlightPoint | None = None
    source = ""
    act = st.actuator
    wn, zeta, delay = act.natural_frequency_rad_s, act.damping_ratio, act.delay_s
    rate_limit = np.radians(act.max_rate_deg_s)
    umax_cfg: F | None = None
    try:
        if st.plant.kind == "benchmark":
            nominal = MissileBenchmark()
        elif st.plant.kind == "launcher":
            # refused when it says something: the resolved config (lvdyn validate's output,
            # a results file's provenance) writes the default out, and must read back
            if "actuator" in st.model_fields_set and \
                    st.actuator != type(st.actuator)():
                raise ConfigError(f"{w(*here, 'actuator')}: analyses.sdre_fos.actuator: the "
                                  "launcher's actuator is the vehicle's (vehicle.effectors."
                                  "grid_fins: actuator, max_deflection_deg, max_rate_deg_s)")
            fp, source = _launcher_point(loaded, trajectory)
            nominal = LauncherRigid.from_flight_point(fp)
            fins = grid_fins(cfg.vehicle)  # type: ignore[arg-type]
            assert fins is not None
            wn, zeta, delay = fp.actuator_frequency, fp.actuator_damping, fp.actuator_delay
            rate_limit, umax_cfg = fins.max_rate, np.array([fins.max_deflection])
        else:
            ep = st.plant
            nominal = ExpressionPlant.build(ep.states, ep.inputs, ep.constants, ep.f, ep.B,
                                            ep.A, ep.aero_constants)
            alpha_index = ep.states.index(ep.alpha_state) if ep.alpha_state else None
    except ExpressionError as exc:
        raise ConfigError(f"{w(*here, 'plant')}: analyses.sdre_fos.plant: {exc}") from None
    truth_base = nominal
    inputs = list(nominal.input_names)
    truth_names = list(nominal.state_names)
    n_truth, m = len(nominal.state_names), len(inputs)
    problems = []
    if st.command is not None:
        want = "theta_rad" if st.plant.kind == "launcher" else "alpha_rad"
        given = st.command.theta_rad if want == "theta_rad" else st.command.alpha_rad
        if given is None:
            problems.append(f"{w(*here, 'command')}: analyses.sdre_fos.command: the "
                            f"{st.plant.kind} plant tracks {want[:-4]}: give {want}")
    model = st.controller_actuator_model
    if model is None:
        model = wn is not None
    delay_periods = 0
    if model:
        if wn is None:
            raise ConfigError(f"{w(*here, 'controller_actuator_model')}: analyses.sdre_fos."
                              "controller_actuator_model needs actuator.natural_frequency_rad_s")
        nominal = ActuatedPlant(nominal, np.full(m, float(wn)), np.full(m, float(zeta)))
        ratio = delay / st.period_s
        if abs(ratio - round(ratio)) > 1e-9:
            problems.append(f"{w(*here, 'controller_actuator_model')}: analyses.sdre_fos: the "
                            f"actuator delay {delay} s is not a whole number of periods "
                            f"T = {st.period_s} s: the controller predicts over whole periods")
        delay_periods = int(round(ratio))
    names = list(nominal.state_names)
    n = len(names)
    if len(st.initial_state) != n_truth:
        problems.append(f"{w(*here, 'initial_state')}: analyses.sdre_fos.initial_state: "
                        f"{n_truth} values needed ({', '.join(names[:n_truth])})")
    bad = [o for o in st.outputs if o not in names]
    if bad:
        problems.append(f"{w(*here, 'outputs')}: analyses.sdre_fos.outputs: {bad} are not "
                        f"states (states: {names})")
    q = _matrix(st.Q, st.Q_diag, n_truth, "Q", w(*here))
    if n > n_truth:
        q = np.block([[q, np.zeros((n_truth, n - n_truth))],
                      [np.zeros((n - n_truth, n_truth)),
                       st.actuator_state_weight * np.eye(n - n_truth)]])
    r = np.eye(m) * st.R if isinstance(st.R, float) else _matrix(st.R, None, m, "R",
                                                                 w(*here, "R"))
    if np.any(np.abs(q - q.T) > 1e-12 * np.abs(q).max()) or np.linalg.eigvalsh(q)[0] < -1e-12:
        problems.append(f"{w(*here)}: analyses.sdre_fos.Q must be symmetric positive "
                        f"semidefinite (eigenvalues {np.round(np.linalg.eigvals(q), 6)})")
    if np.any(np.abs(r - r.T) > 0) or np.linalg.eigvalsh(r)[0] <= 0:
        problems.append(f"{w(*here, 'R')}: analyses.sdre_fos.R must be symmetric positive "
                        "definite")
    delta = st.period_s / st.subintervals
    if st.integration_step_s is not None:
        ratio = delta / st.integration_step_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            problems.append(f"{w(*here, 'integration_step_s')}: analyses.sdre_fos."
                            f"integration_step_s = {st.integration_step_s} s does not divide "
                            f"Delta = T/N = {delta} s")
        steps = max(1, int(round(ratio)))
    else:
        steps = 5
    n_steps = math.ceil(st.duration_s / st.period_s - 1e-9) * st.subintervals * steps
    if n_steps > MAX_TRUTH_STEPS:
        problems.append(f"{w(*here, 'duration_s')}: analyses.sdre_fos: duration_s / period_s "
                        f"x subintervals x steps per subinterval = {n_steps:,} truth-plant "
                        f"steps per case, more than the limit {MAX_TRUTH_STEPS:,} (shorten "
                        "duration_s, lengthen period_s or integration_step_s)")
    if st.command is not None and st.command.time_s[-1] >= st.duration_s:
        problems.append(f"{w(*here, 'duration_s')}: analyses.sdre_fos.duration_s = "
                        f"{st.duration_s} s ends at or before the last command step, at t = "
                        f"{st.command.time_s[-1]} s (command.time_s): it would never be "
                        "flown; lengthen duration_s past it")
    umax = (umax_cfg if umax_cfg is not None else
            np.asarray(st.actuator.max_input, dtype=float) if st.actuator.max_input is not None
            else np.radians(np.asarray(st.actuator.max_deflection_deg, dtype=float)))
    if len(umax) == 1 and m > 1:
        umax = np.concatenate([umax, np.ones(m - 1)])
    if len(umax) != m:
        problems.append(f"{w(*here, 'actuator')}: max_deflection_deg needs {m} values")
    q_fn = r_fn = None
    try:
        if st.Q_diag_expr is not None:
            qe = [compile_expression(t, set(names)) for t in st.Q_diag_expr]
            if len(qe) != n:
                raise ExpressionError(f"Q_diag_expr needs {n} expressions")
            q_fn = _diag_fn(qe, names)
        if st.R_diag_expr is not None:
            re_ = [compile_expression(t, set(names)) for t in st.R_diag_expr]
            if len(re_) != m:
                raise ExpressionError(f"R_diag_expr needs {m} expressions")
            r_fn = _diag_fn(re_, names)
    except ExpressionError as exc:
        problems.append(f"{w(*here)}: analyses.sdre_fos: {exc}")
    if problems:
        raise ConfigError(problems)
    x0 = np.asarray(st.initial_state, dtype=float)
    x0_ctl = np.concatenate([x0, np.zeros(n - n_truth)])
    c = np.zeros((len(st.outputs), n))
    for i, o in enumerate(st.outputs):
        c[i, names.index(o)] = 1.0
    # the SDC must reproduce f(x): at x0 and at random states about it
    rng = np.random.default_rng(12345)
    for k in range(6):
        x = x0_ctl if k == 0 else x0_ctl + 0.05 * rng.standard_normal(n) * np.maximum(
            1, np.abs(x0_ctl))
        a, b = nominal.sdc(x)
        fx = nominal.f(x)
        err = np.max(np.abs(a @ x - fx))
        if not np.all(np.isfinite(a)) or err > _SDC_TOL * (1 + np.max(np.abs(fx))) or \
                np.max(np.abs(b - nominal.b(x))) > _SDC_TOL * (1 + np.max(np.abs(b))):
            raise ConfigError(f"{w(*here, 'plant')}: analyses.sdre_fos.plant: the SDC does "
                              f"not reproduce f(x): |A(x) x - f(x)| = {err:.3g} at x = "
                              f"{np.round(x, 6).tolist()}")
    # FOS rebuilds the plant's states; the modelled actuator's are known from the commands
    n_est = n_truth if (n > n_truth and st.fos_actuator_states == "commands") else n
    a, b = nominal.sdc(x0_ctl)
    fm = zoh_fast_slow(a, b, c, delta, st.subintervals)
    rebuilt = names[:n_est]
    fix = "measure more outputs or lengthen period_s" if n_est == n_truth else (
        "measure more outputs, set fos_actuator_states: commands or "
        "controller_actuator_model: false")
    try:
        obs = fos_index(a, b, c, st.period_s, n_est=n_est)
    except SdreFailure as exc:
        raise ConfigError(f"{w(*here, 'outputs')}: analyses.sdre_fos.outputs "
                          f"{st.outputs}: the {n_est} states {rebuilt}: {exc}: {fix}") from None
    if st.subintervals < obs:
        raise ConfigError(f"{w(*here, 'subintervals')}: analyses.sdre_fos.subintervals = "
                          f"{st.subintervals} is below the observability index {obs} at "
                          f"T = {st.period_s} s with outputs {st.outputs}: the FOS cannot "
                          "rebuild the "
                          f"states {rebuilt} (rank tolerance RANK_TOL = {RANK_TOL:g})")
    try:            # the FOS's own rank test on C0 at N: the same test and tolerance
        fos_gains_partial(fm, n_est)
    except SdreFailure as exc:
        raise ConfigError(f"{w(*here, 'outputs')}: analyses.sdre_fos.outputs "
                          f"{st.outputs}: the {n_est} states {rebuilt} at the initial state "
                          f"(N = {st.subintervals}): {exc}: {fix}") from None
    sens = st.sensors
    p_out = len(st.outputs)
    for key in ("noise_sigma", "bias", "quantum"):
        val = getattr(sens, key)
        if val is not None and len(val) != p_out:
            raise ConfigError(f"{w(*here, 'sensors', key)}: analyses.sdre_fos.sensors.{key} "
                              f"needs one value per output ({p_out})")
    weight = 0.0
    track = None
    if st.integral is not False and alpha_index is not None:
        weight = float(q[alpha_index, alpha_index]) if st.integral is True else \
            float(st.integral)
        track = _track_from_outputs(st.plant.kind, truth_names, list(st.outputs),
                                    names[alpha_index])
    # tracking with integral action: the scheduling states (parameters of the SDC) leave
    # the Riccati model, which then regulates the others and the integral
    sched = set(getattr(nominal, "scheduling_states", ())) if weight > 0 else set()
    ric = tuple(i for i, s_ in enumerate(names) if s_ not in sched) if sched else None
    ctl = ControllerSettings(st.period_s, st.subintervals, q, r, c, umax, q_fn, r_fn,
                             integral_weight=weight, track_from_outputs=track,
                             delay_periods=delay_periods, rate_limit=float(rate_limit),
                             actuator=(float(wn), float(zeta)) if model and wn else None,
                             n_est=n_est if n_est < n else None, riccati_states=ric)
    truth = TruthSettings(steps, wn, zeta, rate_limit,
                          None if sens.noise_sigma is None else np.asarray(sens.noise_sigma),
                          None if sens.bias is None else np.asarray(sens.bias),
                          None if sens.quantum is None else np.asarray(sens.quantum), st.seed,
                          delay)
    if st.command is not None:
        ct = np.asarray(st.command.time_s)
        ca = np.asarray(st.command.values)
        lin = st.command.interpolation == "linear"

        def command(t: float) -> float:
            if lin:
                return float(np.interp(t, ct, ca))
            i = int(np.searchsorted(ct, t, side="right")) - 1
            return float(ca[max(i, 0)])
    else:
        a0 = float(x0[alpha_index]) if alpha_index is not None else 0.0

        def command(t: float) -> float:
            return a0

    return Problem(nominal, truth_base, x0, ctl, truth, command, alpha_index, names, inputs,
                   obs, fp, _vehicle_length(loaded) if fp is not None else 1.0, source)


def _track_from_outputs(kind: str, states: list[str], outputs: list[str], tracked: str
                        ) -> tuple[F, F] | None:
    """Rows (a, b) with ``tracked = a.y + b.integral(y) + const`` whatever the aerodynamics:
    the tracked state measured; the launcher's theta from the rate gyro (theta' = q); the
    benchmark's alpha = theta - gamma with theta' = q.  None: the integral uses the
    estimate (model-dependent)."""
    p = len(outputs)
    a, b = np.zeros(p), np.zeros(p)
    if tracked in outputs:
        a[outputs.index(tracked)] = 1.0
        return a, b
    if kind == "launcher" and tracked == "theta" and "q" in outputs:
        b[outputs.index("q")] = 1.0
        return a, b
    if kind == "benchmark" and tracked == "alpha" and {"q", "gamma"} <= set(outputs):
        b[outputs.index("q")] = 1.0
        a[outputs.index("gamma")] = -1.0
        return a, b
    return None


def check(loaded: LoadedConfig) -> None:
    """Before computing (``lvdyn validate`` too): every check :func:`build_problem` makes:
    expressions, shapes, weights, SDC consistency, observability."""
    build_problem(loaded)


def _diag_fn(exprs: list, names: list[str]) -> Callable[[F], F]:
    def fn(x: F) -> F:
        vals = dict(zip(names, (float(v) for v in x), strict=True))
        return np.diag([e(vals) for e in exprs])

    return fn


def case_metrics(rec: SimRecord, alpha_index: int | None, command: Callable[[float], float],
                 band: float, change_times: F) -> dict[str, float]:
    """Settling time, overshoot and steady-state error of the last command segment; peak and
    RMS control; peak estimation error after the first interval; fraction at limits."""
    out: dict[str, float] = {}
    t = rec.fine_time
    if alpha_index is not None:
        a = rec.fine_state[:, alpha_index]
        cmd = np.array([command(ti) for ti in t])
        t_last = float(change_times[change_times < t[-1]].max()) if len(change_times) else 0.0
        seg = t >= t_last
        err = a - cmd
        outside = np.where(seg & (np.abs(err) > band))[0]
        out["settling_time_s"] = float(t[outside[-1]] - t_last) if len(outside) else 0.0
        prev = command(t_last - 1e-9) if t_last > 0 else float(a[0])
        step = cmd[seg][0] - prev
        if abs(step) > 1e-12:
            out["overshoot_percent"] = float(max(0.0, np.max(err[seg] * np.sign(step)))
                                             / abs(step) * 100.0)
        else:
            out["overshoot_percent"] = 0.0
        tail = t >= t[-1] - 0.1 * (t[-1] - t[0])
        out["steady_state_error_rad"] = float(np.mean(np.abs(err[tail])))
    out["peak_control"] = float(np.max(np.abs(rec.control)))
    out["rms_control"] = float(np.sqrt(np.mean(rec.control**2)))
    est = np.abs(rec.estimate[1:] - rec.state[1:])
    out["peak_estimation_error"] = float(est.max()) if len(est) else 0.0
    out["limit_fraction"] = float(np.mean(np.any(rec.at_limit, axis=1)))
    out["limits_hit"] = float(np.any(rec.at_limit))
    out["max_abs_state"] = float(np.max(np.abs(rec.fine_state)))
    return out


def dispersion_values(loaded: LoadedConfig, n: int, seed: int) -> list[dict[str, float]]:
    """``n`` seeded draws of the vehicle, as ``margins`` draws its Monte Carlo cases: from
    ``vehicle.dispersions`` with its families expanded for ``analyses.margins.n_modes``
    (:func:`launcher_cli.model.flight_point.vehicle_dispersions`, one vehicle sampler for
    every analysis), by :func:`launcher_cli.model.dispersions.dispersion_draws`."""
    v = loaded.config.vehicle
    if v is None:
        return dispersion_draws({}, n, seed, ())
    disp = vehicle_dispersions(v, loaded.config.analyses.margins.n_modes)
    return dispersion_draws(disp, n, seed, v.dispersion_correlations)


#: dispersions of vehicle.dispersions the rigid launcher plant carries (the rest act on
#: bending and slosh, which it has not)
RIGID_DISPERSIONS = ("mass", "cg", "pitch_inertia", "normal_force_slope", "centre_of_pressure",
                     "control_effectiveness", "actuator_bandwidth", "delay")


def dispersed_truth(pb: Problem, vals: dict[str, float]) -> tuple[Plant, TruthSettings]:
    """The truth plant and actuator of one dispersion case (:func:`pitch_loop.disperse`)."""
    assert pb.flight_point is not None
    fpd = disperse(pb.flight_point, vals, pb.length)
    tr = pb.truth
    wn = fpd.actuator_frequency
    return LauncherRigid.from_flight_point(fpd), replace(
        tr, actuator_wn=wn, actuator_delay=tr.actuator_delay * (1 + vals.get("delay", 0.0)))


