"""``lvdyn sdre-fos-sim``: nonlinear SDRE autopilot from output samples (fast output sampling).

Plants: the paper's example (our reading: the Mracek-Cloutier pitch-plane benchmark), the
launcher's rigid pitch plane with drift at a flight point of the ascent (the shared
flight-point model of :mod:`launcher_cli.model.flight_point`), or a user plant given by
expressions.  Tracking: regulation about the trim point of the command (the paper's law),
optionally with integral action; Mach and the flight-path angle of the benchmark are
scheduling states (their reference is their current estimate, so only alpha and q errors
drive the control; with integral action they leave the Riccati model).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.common import AnalysisResult
from launcher_cli.config import LoadedConfig
from launcher_cli.config.checks import vehicle_parts
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.model.campaign import CampaignPlan, Quantity, each_sample
from launcher_cli.model.conditions import conditions_at
from launcher_cli.model.dispersions import dispersion_draws, sample_matrix
from launcher_cli.model.flight_point import flight_points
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
    simulate_sdre_fos,
)

__all__ = ["sdre_plan", "SdreCase", "SdreResult", "build_problem", "case_metrics", "check",
           "compute_sdre", "run"]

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
    """``n`` seeded draws from ``vehicle.dispersions``, as ``margins`` draws its Monte Carlo
    cases (:func:`launcher_cli.model.dispersions.dispersion_draws`)."""
    v = loaded.config.vehicle
    return dispersion_draws(v.dispersions if v is not None else {}, n, seed,
                            v.dispersion_correlations if v is not None else ())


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


def compute_sdre(loaded: LoadedConfig, progress: Progress | None = None,
                 trajectory: Path | None = None) -> SdreResult:
    pb = build_problem(loaded, trajectory)
    st = loaded.config.analyses.sdre_fos
    assert st is not None
    cases: list[tuple[str, float, bool, dict[str, float]]] = [
        (name, c.aero_scale, c.noise, {}) for name, c in st.cases.items()]
    if st.dispersion.n:
        v = loaded.config.vehicle
        if pb.flight_point is None or v is None or not v.dispersions:
            raise ConfigError(f"{loaded.where('analyses', 'sdre_fos', 'dispersion')}: "
                              "analyses.sdre_fos.dispersion: the cases are drawn from "
                              "vehicle.dispersions, for the launcher plant (use cases: "
                              "{name: {aero_scale}} for the others)")
        for i, vals in enumerate(dispersion_values(loaded, st.dispersion.n, st.seed)):
            cases.append((f"dispersion_{i:03d}", 1.0, False,
                          {k: x for k, x in vals.items() if k in RIGID_DISPERSIONS}))
    change = np.asarray(st.command.time_s[1:]) if st.command is not None else np.zeros(0)
    out = []
    for i, (name, aero, noise, vals) in enumerate(cases):
        base, tr = (dispersed_truth(pb, vals) if vals else (pb.truth_base, pb.truth))
        if not noise:
            tr = replace(tr, noise_sigma=None, bias=None, quantum=None)
        try:
            rec = simulate_sdre_fos(base.scaled(aero), pb.nominal, pb.x0, st.duration_s,
                                    pb.command, pb.ctl, tr, pb.alpha_index)
        except SdreFailure as exc:
            raise AnalysisError(f"SDRE-FOS, case '{name}': {exc}") from None
        out.append(SdreCase(name, aero, noise, rec,
                            case_metrics(rec, pb.alpha_index, pb.command, st.settle_band_rad,
                                         change), vals))
        if progress:
            progress(i + 1, len(cases), f"SDRE-FOS case {name}")
    ct = np.asarray(st.command.time_s) if st.command else np.zeros(1)
    ca = np.asarray(st.command.values) if st.command else np.array([pb.command(0.0)])
    ct, ca = np.append(ct, st.duration_s), np.append(ca, ca[-1])   # held to the end
    tracking = "regulation about the commanded trim point" + (
        " with integral action" if pb.ctl.integral_weight > 0 else "")
    return SdreResult(pb.state_names, pb.input_names, list(st.outputs), out, ct, ca,
                      pb.alpha_index, pb.obs_index, tracking, pb.source)


_UNITS = {"alpha": "rad", "q": "rad s-1", "mach": "1", "gamma": "rad", "theta": "rad",
          "drift_velocity": "m s-1"}
_GROUP = "/sdre_fos"


def _input_unit(name: str) -> str:
    return "1" if name == "u_jet" else "rad"


def _state_unit(name: str, inputs: list[str]) -> str:
    """UDUNITS unit of a state: the benchmark's and launcher's states by name, a modelled
    actuator state (``<input>_actual``) as its input; a user plant's states are taken as
    dimensionless ("1"), as lvdyn cannot know them."""
    for u in inputs:
        if name == f"{u}_actual":
            return _input_unit(u)
        if name == f"{u}_rate":
            return _ratio_unit(_input_unit(u), "s")
    return _UNITS.get(name, "1")


def _ratio_unit(num: str, den: str) -> str:
    if den == "1":
        return num
    if num == den:
        return "1"
    return f"{num} ({den})-1" if " " in den else f"{num} {den}-1"


def run(loaded: LoadedConfig, progress: Progress | None = None,
        trajectory: Path | None = None) -> AnalysisResult:
    """Results layout (format 2): ``/sdre_fos/case`` (the case dimension) with per-metric
    arrays ``/sdre_fos/metrics/<metric>``; per case ``/sdre_fos/cases/<case>/`` the control
    instants ``time`` and output samples ``fine_time`` (dimension scales), and one dataset per
    state and input with its own UDUNITS unit: ``state/<s>``, ``state_estimate/<s>``,
    ``reference/<s>``, ``control/<u>``, ``gain/<u>/<s>`` (on ``time``), ``fine_state/<s>``,
    ``deflection/<u>`` (on ``fine_time``)."""
    res = compute_sdre(loaded, progress, trajectory)
    out = AnalysisResult("sdre-fos-sim", payload=res)
    g0 = _GROUP
    sn, un = res.state_names, res.input_names
    su = {s: _state_unit(s, un) for s in sn}
    CASE = f"{g0}/case"
    out.add(CASE, [c.name for c in res.cases], "1", "simulated case", dims=(CASE,))
    out.add(f"{g0}/state_names", sn, "1", "state order", dims=(f"{g0}/state_names",))
    out.add(f"{g0}/input_names", un, "1", "input order", dims=(f"{g0}/input_names",))
    out.add(f"{g0}/output_names", res.output_names, "1", "measured outputs",
            dims=(f"{g0}/output_names",))
    out.add(f"{g0}/aero_scale", [c.aero_scale for c in res.cases], "1",
            "truth-plant aerodynamics / nominal", dims=(CASE,))
    out.attributes[g0] = {"observability_index": res.observability_index,
                          "tracking": res.tracking, "flight_point": res.source}
    for k in (res.cases[0].metrics if res.cases else {}):
        unit = "s" if k.endswith("_s") else ("rad" if k.endswith("_rad") else "1")
        out.add(f"{g0}/metrics/{k}", [c.metrics[k] for c in res.cases], unit,
                k.replace("_", " "), dims=(CASE,))
    for c in res.cases:
        g = f"{g0}/cases/{c.name}"
        r = c.record
        T, FT = f"{g}/time", f"{g}/fine_time"
        out.add(T, r.time, "s", "control instants kT", dims=(T,))
        out.add(FT, r.fine_time, "s", "output sample times", dims=(FT,))
        for i, s in enumerate(sn):
            out.add(f"{g}/state/{s}", r.state[:, i], su[s], f"truth {s} at kT", dims=(T,))
            out.add(f"{g}/state_estimate/{s}", r.estimate[:, i], su[s],
                    f"FOS estimate of {s} at kT", dims=(T,))
            out.add(f"{g}/reference/{s}", r.reference[:, i], su[s],
                    f"{s} of the commanded trim point", dims=(T,))
            out.add(f"{g}/fine_state/{s}", r.fine_state[:, i], su[s],
                    f"truth {s} at the output samples", dims=(FT,))
        for j, u in enumerate(un):
            uu = _input_unit(u)
            out.add(f"{g}/control/{u}", r.control[:, j], uu, f"commanded {u}", dims=(T,))
            out.add(f"{g}/deflection/{u}", r.deflection[:, j], uu,
                    f"actual actuator position of {u}", dims=(FT,))
            for i, s in enumerate(sn):
                out.add(f"{g}/gain/{u}/{s}", r.gain[:, j, i], _ratio_unit(uu, su[s]),
                        f"SDRE gain K of {u} on {s}", dims=(T,))
            if r.gain.shape[2] > len(sn):          # integral action: the last column
                track = sn[res.alpha_index] if res.alpha_index is not None else sn[0]
                out.add(f"{g}/gain/{u}/integral", r.gain[:, j, len(sn)],
                        _ratio_unit(uu, f"{su[track]} s"),
                        f"SDRE gain K of {u} on the integral of the {track} error",
                        dims=(T,))
        out.attributes[g] = {"aero_scale": c.aero_scale, "noise": int(c.noise),
                             "newton_fallbacks": r.newton_fallbacks,
                             **{f"dispersion_{k}": x for k, x in c.dispersion.items()}}
        msg = ", ".join(f"{k} {v:.4g}" for k, v in c.metrics.items())
        out.summary.append(f"{c.name:>14s} (aero x{c.aero_scale:.2f}): {msg}")
    return out


# ----------------------------------------------------------------------------- campaign

_SDRE_QUANTITIES = {
    "settling_time_s": ("s", "settling time of the last command step", 1),
    "overshoot_percent": ("percent", "overshoot of the last command step", 1),
    "steady_state_error_rad": ("rad", "mean |tracking error| over the last 10 %", 1),
    "peak_control": ("1", "peak |control| (SI units of the input)", 1),
    "rms_control": ("1", "RMS control (SI units of the input)", 1),
    "peak_estimation_error": ("1", "peak FOS estimation error (SI units of the state)", 1),
    "limit_fraction": ("1", "fraction of the time at an actuator limit", 1),
    "max_abs_state": ("1", "peak |state| (SI units)", 1),
}


def sdre_plan(loaded: LoadedConfig, n: int, seed: int, trajectory: Path | None = None
              ) -> CampaignPlan:
    """``lvdyn sdre-fos-sim --monte-carlo N``: N dispersed launcher truth plants (the rigid
    dispersions of vehicle.dispersions, as the analysis' own dispersion cases), no sensor
    noise, each flown by the SDRE-FOS loop."""
    cfg = loaded.config
    st = cfg.analyses.sdre_fos
    if st is None:
        raise ConfigError(f"{loaded.path}: analyses.sdre_fos: 'lvdyn sdre-fos-sim' needs this "
                          "section")
    pb = build_problem(loaded, trajectory)       # every check before the campaign starts
    v = cfg.vehicle
    if pb.flight_point is None or v is None or not v.dispersions:
        raise ConfigError(f"{loaded.where('analyses', 'sdre_fos', 'plant')}: 'lvdyn "
                          "sdre-fos-sim --monte-carlo' draws from vehicle.dispersions, for "
                          "the launcher plant (kind: launcher) of a vehicle with dispersions")
    names_v, pv = sample_matrix(v.dispersions, v.dispersion_correlations, n, seed, None)
    keep = [j for j, k in enumerate(names_v) if k in RIGID_DISPERSIONS]
    if not keep:
        raise ConfigError(f"{loaded.where('vehicle', 'dispersions')}: vehicle.dispersions: "
                          "none acts on the rigid launcher plant (it carries "
                          f"{', '.join(RIGID_DISPERSIONS)})")
    names = [names_v[j] for j in keep]
    q = {k: Quantity(u, ln) for k, (u, ln, _) in _SDRE_QUANTITIES.items()}
    unused = [k for k in v.dispersions if k not in names]
    notes = [f"  vehicle dispersions the rigid plant does not carry: {', '.join(unused)}"
             ] if unused else []
    return CampaignPlan("sdre_fos", n, seed, names, pv[:, keep].reshape(n, len(names)), q,
                        {k: s for k, (_, _, s) in _SDRE_QUANTITIES.items()}, [],
                        recipe=(loaded, trajectory), prepare=_sdre_prepare,
                        evaluate=_sdre_evaluate, notes=notes)


def _sdre_prepare(recipe: Any) -> Any:
    loaded, trajectory = recipe
    return loaded, build_problem(loaded, trajectory)


def _sdre_sample(ctx: Any, vals: dict[str, float]) -> dict[str, Any]:
    from launcher_cli.physics.sdre_sim import simulate_sdre_fos

    loaded, pb = ctx
    st = loaded.config.analyses.sdre_fos
    base, tr = dispersed_truth(pb, vals)
    tr = replace(tr, noise_sigma=None, bias=None, quantum=None)
    rec = simulate_sdre_fos(base.scaled(1.0), pb.nominal, pb.x0, st.duration_s, pb.command,
                            pb.ctl, tr, pb.alpha_index)
    change = np.asarray(st.command.time_s[1:]) if st.command is not None else np.zeros(0)
    m = case_metrics(rec, pb.alpha_index, pb.command, st.settle_band_rad, change)
    return {k: float(m.get(k, np.nan)) for k in _SDRE_QUANTITIES}


def _sdre_evaluate(ctx: Any, samples: list[dict[str, float]]) -> list[Any]:
    return each_sample(_sdre_sample, ctx, samples)
