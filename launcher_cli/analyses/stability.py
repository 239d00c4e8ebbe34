"""The pitch loop's stability margins over flight points and dispersions, and the
requirement rule they are held to: the evaluation ``margins`` runs and ``filter-opt`` calls
for every candidate design (:func:`compute_margins`, :func:`evaluate`, :func:`passes`), and
how a result is written (:func:`write_margins`).  Shared by both analyses, so neither
imports the other."""

from __future__ import annotations

import hashlib
import itertools
import os
import pickle
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.common import AnalysisResult, require_vehicle
from launcher_cli.config import LoadedConfig
from launcher_cli.config.checks import vehicle_parts
from launcher_cli.config.schema import Config, MarginsSettings, Vehicle
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.model.conditions import conditions_for
from launcher_cli.model.dispersions import dispersion_draws, vertex_half_width
from launcher_cli.model.flight_point import Conditions, flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.margins import (
    MarginReport,
    MarginsError,
    discrete_loop_margins,
    loop_margins,
)
from launcher_cli.physics.pitch_loop import (
    Autopilot,
    FlightPoint,
    LinearSystem,
    discrete_loop,
    disperse,
    loop,
)

__all__ = ["worst_cases", "MARGIN_NAMES", "Evaluation", "MarginsResult", "nominal_loop",
           "vehicle_length", "design_cases", "CACHE_ENV", "mode_frequencies", "omega_range",
           "evaluate", "WORKERS_ENV", "Job", "evaluate_all", "discrete_report",
           "requirement_table", "delay_requirement", "delay_requirement_of", "passes",
           "passes_values", "compute_margins", "write_margins", "plot_grid"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]


#: The classified margins, as the results datasets name them, with units and long names.
MARGIN_NAMES: dict[str, tuple[str, str]] = {
    "aero_gain_margin": ("dB", "aerodynamic gain margin (gain reduction)"),
    "rigid_gain_margin": ("dB", "rigid-body gain margin (gain increase)"),
    "phase_margin": ("degree", "rigid-body phase margin"),
    "delay_margin": ("s", "delay margin over every gain crossing"),
    "rigid_delay_margin": ("s", "rigid-body delay margin (rigid-band and drift gain crossings)"),
    "disk_margin": ("1", "symmetric disk margin alpha"),
}


@dataclass
class Evaluation:
    """One loop's margins (continuous and sampled) with the loop they came from."""

    report: MarginReport
    discrete: MarginReport | None
    loop: LinearSystem
    modes: dict[str, float]
    omega_range: tuple[float, float] = (0.0, 0.0)


@dataclass
class MarginsResult:
    times: F
    case_names: list[str]
    case_values: list[dict[str, float]]
    points: list[FlightPoint]
    autopilots: list[Autopilot]
    evaluations: list[list[Evaluation]]          # [slice][case]
    mode_names: list[str]
    requirements: list[tuple[str, float, str]]   # name, limit, units
    passed: NDArray[np.bool_]                    # (n_t, n_c, n_req)
    source: str
    plot_slices: list[int] = field(default_factory=list)
    mode_band: float = 0.25


def nominal_loop(cfg: Config, conditions: Conditions, n_modes: int | None = None,
                 slosh: bool | None = None, drift: bool | None = None) -> LinearSystem:
    """The nominal pitch loop of a config's vehicle at one flight condition, as ``margins``
    evaluates it; ``.to_control()`` gives a python-control ``StateSpace`` with named
    states, inputs and outputs, ``.delay`` its pure delay [s] (negative feedback)."""
    st = cfg.analyses.margins
    fp = flight_points(cfg, [conditions], st.n_modes if n_modes is None else n_modes,
                       st.element_length_m, st.slosh if slosh is None else slosh)[0]
    return loop(fp, autopilot_at(cfg, fp), st.drift if drift is None else drift)


def vehicle_length(v: Vehicle) -> float:
    parts = vehicle_parts(v)
    return float(max(p[3] for p in parts) - min(p[2] for p in parts)) if parts else 1.0


def design_cases(v: Vehicle, st: MarginsSettings, where: Callable[..., str]
                 ) -> list[tuple[str, dict[str, float]]]:
    """Nominal, the vertex corners of ``vehicle.dispersions`` and Monte Carlo cases.

    A uniform dispersion's vertices are at +-range_fraction, a normal one's at
    +-``normal_vertex_sigmas`` sigma.  Monte Carlo: one ``numpy`` generator per case from
    ``SeedSequence(seed).spawn``, so a case's values do not depend on how many there are.
    """
    cases: list[tuple[str, dict[str, float]]] = [("nominal", {})]
    disp = v.dispersions
    names = list(disp)
    if st.vertices and names:
        if 2 ** len(names) > st.max_vertices:
            raise ConfigError(f"{where('analyses', 'margins', 'max_vertices')}: "
                              f"analyses.margins.max_vertices: {len(names)} dispersions have "
                              f"{2 ** len(names)} vertices (limit {st.max_vertices}); raise "
                              "the limit, or set vertices: false and use monte_carlo")
        half = {k: vertex_half_width(d, st.normal_vertex_sigmas) for k, d in disp.items()}
        for signs in itertools.product((-1.0, 1.0), repeat=len(names)):
            tag = "".join("+" if s > 0 else "-" for s in signs)
            cases.append((f"vertex{tag}", {k: s * float(half[k] or 0.0)
                                           for k, s in zip(names, signs, strict=True)}))
    if st.monte_carlo:
        for i, vals in enumerate(dispersion_draws(disp, st.monte_carlo, st.seed,
                                                         v.dispersion_correlations)):
            cases.append((f"mc{i:05d}", vals))
    return cases


#: A directory for the margin reports of the loops evaluated (unset: none is kept).  ``make
#: report`` sets it, so that ``filter-opt`` finds the loops ``margins`` evaluated (the same
#: vehicle with the same filters at the same flight points) instead of evaluating them again.
CACHE_ENV = "LVDYN_MARGINS_CACHE"


def _code_digest() -> bytes:
    """What a margin report depends on besides its arguments: this package's sources, the
    numerical libraries' versions (numba's and llvmlite's too: the frequency response is
    compiled) and the interpreter."""
    import llvmlite
    import numba
    import scipy

    h = hashlib.sha256(f"{sys.version}|{np.__version__}|{scipy.__version__}|"
                       f"{numba.__version__}|{llvmlite.__version__}".encode())
    root = Path(__file__).resolve().parents[1]
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
    return h.digest()


#: Taken when this module is imported (with the cache on), so that it is the digest of the
#: code this process runs: sources edited during a long run do not file its reports under
#: the new code's key.
_CODE: bytes | None = _code_digest() if os.environ.get(CACHE_ENV) else None


def _memo(fn: Callable[..., MarginReport], *args: Any, **kw: Any) -> MarginReport:
    """``fn(*args, **kw)``, kept under ``$LVDYN_MARGINS_CACHE`` by the pickled arguments:
    an entry is found again only for byte-identical arguments (array values, dtypes,
    shapes and layouts, the order of a dict) and the same code, so it is the report the
    call would return.  A failed call is not kept; an unreadable entry is recomputed."""
    where = os.environ.get(CACHE_ENV)
    if not where:
        return fn(*args, **kw)
    if _CODE is None:           # the variable was set after this module was imported
        return fn(*args, **kw)
    key = hashlib.sha256(_CODE + pickle.dumps(
        (fn.__module__, fn.__qualname__, args, sorted(kw.items())), protocol=4)).hexdigest()
    path = Path(where) / key[:2] / f"{key}.pkl"
    try:
        rep = pickle.loads(path.read_bytes())
        if isinstance(rep, MarginReport):
            return rep
    except Exception:           # noqa: BLE001 - any unreadable or foreign entry: recompute
        pass
    rep = fn(*args, **kw)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(pickle.dumps(rep, protocol=4))
        os.replace(tmp, path)          # whole or absent, for a concurrent reader
    except OSError:
        pass
    return rep


def mode_frequencies(fp: FlightPoint) -> dict[str, float]:
    out = {m.name: m.omega for m in fp.modes}
    for p in fp.pendulums:
        if fp.accel > 0:
            out[f"slosh_{p.name}"] = float(np.sqrt(fp.accel / p.length))
    return out


def omega_range(fp: FlightPoint, ap: Autopilot, modes: dict[str, float]
                 ) -> tuple[float, float]:
    """Where crossings are sought [rad/s]: up to the sampled computer's Nyquist frequency or
    1.5 x the fastest mode or actuator, whichever is higher (beyond it the delay alone makes
    a phase crossing every 2 pi / delay, with |L| far below 1)."""
    top = [1.5 * w for w in modes.values()]
    if fp.actuator_frequency:
        top.append(1.5 * fp.actuator_frequency)
    if ap.sample_rate > 0:
        top.append(np.pi * ap.sample_rate)
    return 1e-4, float(max(top + [10.0]))


def evaluate(fp: FlightPoint, ap: Autopilot, values: dict[str, float], length: float,
             st: MarginsSettings, drift: bool = True, discrete: bool = True) -> Evaluation:
    """Margins of one dispersed loop at one flight point."""
    fpd = disperse(fp, values, length)
    sys = loop(fpd, ap, drift)
    sys.delay *= 1.0 + values.get("delay", 0.0)
    modes = mode_frequencies(fpd)
    rng = omega_range(fpd, ap, modes)
    rep = _memo(loop_margins, (sys.A, sys.B, sys.C, sys.D), sys.delay, modes=modes,
                band=st.mode_band, omega_range=rng)
    drep = discrete_report(fpd, ap, values, st, drift, modes) if discrete else None
    return Evaluation(rep, drep, sys, modes, rng)



#: Processes that share the loops of :func:`evaluate_all` (unset or 1: this one).
WORKERS_ENV = "LVDYN_MARGINS_WORKERS"
#: one loop to evaluate: (fp, ap, values, length, settings, drift, discrete)
Job = tuple[FlightPoint, Autopilot, dict[str, float], float, MarginsSettings, bool, bool]


def _workers() -> int:
    text = os.environ.get(WORKERS_ENV, "").strip()
    if not text:
        return 1
    if not text.isdigit() or int(text) < 1:
        raise ConfigError(f"{WORKERS_ENV}={text!r}: give a number of processes (1 or more)")
    return int(text)


def _evaluate_job(job: Job) -> Evaluation | ArithmeticError | np.linalg.LinAlgError:
    try:
        return evaluate(*job)
    except (ArithmeticError, np.linalg.LinAlgError) as exc:     # MarginsError included
        return exc


def evaluate_all(jobs: list[Job]) -> Iterator[Evaluation | ArithmeticError |
                                              np.linalg.LinAlgError]:
    """:func:`evaluate` of every job, in order; a numerical failure comes as its exception,
    for the caller to name (stop at the first).  With ``$LVDYN_MARGINS_WORKERS`` above 1 the
    jobs are shared by that many processes: the same numbers (each loop is evaluated alone,
    by the same code), in about 1/N of the time when the cores are free."""
    n = _workers()
    if n <= 1 or len(jobs) < 2 * n:
        for job in jobs:
            yield _evaluate_job(job)
        return
    import multiprocessing

    # spawn, not fork: nothing of this process (threads, open files) is inherited; leaving
    # the block early (an error, Ctrl-C) terminates the workers
    with multiprocessing.get_context("spawn").Pool(n) as pool:
        results = pool.map(_evaluate_job, jobs)      # the workers end with this block
    yield from results

def discrete_report(fpd: FlightPoint, ap: Autopilot, values: dict[str, float],
                     st: MarginsSettings, drift: bool, modes: dict[str, float]
                     ) -> MarginReport | None:
    """Margins of the exact sampled loop of a dispersed flight point (None: no sampling)."""
    if ap.sample_rate <= 0:
        return None
    apd = ap
    if values.get("delay"):
        apd = Autopilot(ap.attitude_gain, ap.rate_gain, ap.attitude_filter, ap.rate_filter,
                        ap.sample_rate, ap.computation_delay * (1 + values["delay"]))
    dsys = discrete_loop(fpd, apd, drift)
    return _memo(discrete_loop_margins, (dsys.A, dsys.B, dsys.C, dsys.D), dsys.dt,
                 modes=modes, band=st.mode_band)


def requirement_table(st: MarginsSettings, mode_names: list[str]) -> list[tuple[str, float, str]]:
    r = st.requirements
    rows = [("stable", 1.0, "1"), ("aero_gain_margin", r.aero_gain_margin_db, "dB"),
            ("rigid_gain_margin", r.rigid_gain_margin_db, "dB"),
            ("phase_margin", r.phase_margin_deg, "degree"),
            (delay_requirement(st), r.delay_margin_s, "s")]
    rows += [(f"mode:{m}", r.mode_peak_gain_db, "dB") for m in mode_names]
    return rows


def delay_requirement(st: MarginsSettings) -> str:
    """The margin the delay requirement judges: ``rigid_delay_margin`` (the rigid-band and
    drift crossings, default) or ``delay_margin`` (every crossing), by
    ``requirements.delay_margin_crossings``."""
    return "delay_margin" if st.requirements.delay_margin_crossings == "all" \
        else "rigid_delay_margin"


def delay_requirement_of(requirements: list[tuple[str, float, str]]) -> str:
    """The delay requirement's name in a requirement table (the margin it judges)."""
    return next((q[0] for q in requirements if q[0].endswith("delay_margin")), "delay_margin")


def passes(rep: MarginReport, fp: FlightPoint, st: MarginsSettings, mode_names: list[str]
            ) -> list[bool]:
    return passes_values(bool(rep.stable), float(rep.aero_gain_margin),
                          float(rep.rigid_gain_margin), float(rep.phase_margin),
                          float(getattr(rep, delay_requirement(st))), rep.mode_peak_gain_db,
                          rep.mode_phase_margin_deg, fp.mu_alpha, st, mode_names)


def passes_values(stable: bool, aero: float, rigid: float, phase: float, delay: float,
                   peaks: dict[str, float], mode_pms: dict[str, float], mu_alpha: float,
                   st: MarginsSettings, mode_names: list[str]) -> list[bool]:
    """The requirement check of one loop (the one rule, for a MarginReport or the batched
    engine's arrays)."""
    r = st.requirements

    def at_least(x: float, lim: float, missing_ok: bool) -> bool:
        return missing_ok if not np.isfinite(x) else bool(x >= lim)

    out = [bool(stable),
           at_least(aero, r.aero_gain_margin_db, mu_alpha <= 0),
           at_least(rigid, r.rigid_gain_margin_db, True),
           at_least(phase, r.phase_margin_deg, False),
           at_least(delay, r.delay_margin_s, True)]
    for m in mode_names:
        peak = peaks.get(m, np.nan)
        pm = mode_pms.get(m, np.nan)
        if not np.isfinite(peak):
            out.append(True)           # the mode is absent at this slice
        elif peak <= r.mode_peak_gain_db:
            out.append(True)           # gain-stabilised
        else:                          # must be phase-stabilised with enough margin
            out.append(bool(peak > 0 and np.isfinite(pm) and pm >= r.mode_phase_margin_deg))
    return out


def compute_margins(loaded: LoadedConfig, trajectory: Path | None = None,
                    progress: Progress | None = None,
                    conditions: tuple[list[Conditions], str] | None = None) -> MarginsResult:
    """Margins of every slice and case; ``conditions`` (with their source line) skips
    finding the flight points again (``filter-opt`` evaluates two designs on the same)."""
    cfg = loaded.config
    v = require_vehicle(cfg, loaded.path, "margins")
    st = cfg.analyses.margins
    w = loaded.where
    conds, source = conditions or conditions_for(loaded, trajectory, progress)
    pts = flight_points(cfg, conds, st.n_modes, st.element_length_m, st.slosh, w)
    aps = [autopilot_at(cfg, fp, w) for fp in pts]
    cases = design_cases(v, st, w)
    length = vehicle_length(v)
    mode_names = [f"bending_{j + 1}" for j in range(st.n_modes)]
    tanks = v.upper_module.tanks if (v.upper_module is not None and st.slosh) else []
    mode_names += [f"slosh_{tk.name}" for tk in tanks]
    reqs = requirement_table(st, mode_names)
    total = len(pts) * len(cases)
    evals: list[list[Evaluation]] = []
    passed = np.zeros((len(pts), len(cases), len(reqs)), dtype=bool)
    done = 0
    results = evaluate_all([(fp, ap, vals, length, st, st.drift, st.discrete)
                            for fp, ap in zip(pts, aps, strict=True) for _, vals in cases])
    for k, fp in enumerate(pts):
        row = []
        for c, (name, vals) in enumerate(cases):
            ev = next(results)
            if isinstance(ev, MarginsError):
                raise AnalysisError(f"margins at t = {fp.time:g} s, case '{name}': the "
                                    f"closed-loop poles and the Nyquist count disagree ({ev})"
                                    ) from None
            if not isinstance(ev, Evaluation):
                raise AnalysisError(f"margins at t = {fp.time:g} s, case '{name}': {ev}"
                                    ) from None
            row.append(ev)
            passed[k, c] = passes(ev.report, disperse(fp, vals, length), st, mode_names)
            done += 1
            if progress:
                progress(done, total, f"margins: t = {fp.time:g} s, {name}")
        evals.append(row)
    times = np.array([fp.time for fp in pts])
    if st.plot_times_s:
        plot = sorted({int(np.argmin(np.abs(times - x))) for x in st.plot_times_s})
    else:
        plot = [int(np.argmax([fp.dynamic_pressure for fp in pts]))]
    return MarginsResult(times, [c[0] for c in cases], [c[1] for c in cases], pts, aps, evals,
                         mode_names, reqs, passed, source, plot, st.mode_band)


def _grid(res: MarginsResult, get: Callable[[MarginReport], float], discrete: bool = False
          ) -> F:
    out = np.full((len(res.times), len(res.case_names)), np.nan)
    for k, row in enumerate(res.evaluations):
        for c, ev in enumerate(row):
            rep = ev.discrete if discrete else ev.report
            if rep is not None:
                out[k, c] = get(rep)
    return out


def write_margins(res: MarginsResult, out: AnalysisResult, g: str) -> None:
    """The margins datasets of ``res`` under the group ``g`` (``/margins`` for ``lvdyn
    margins``; ``filter-opt`` writes the same layout under ``margins_before``/``_after``)."""
    out.add(f"{g}/time", res.times, "s", "flight time")
    out.add(f"{g}/case_names", res.case_names, "1", "design case")
    out.add(f"{g}/mode_names", res.mode_names, "1", "bending and slosh modes")
    out.add(f"{g}/requirement_names", [r[0] for r in res.requirements], "1", "requirement")
    tc = (f"{g}/time", f"{g}/case_names")
    tcm = tc + (f"{g}/mode_names",)
    names = sorted({k for vals in res.case_values for k in vals})
    if names:
        out.add(f"{g}/case_parameters", np.array([[vals.get(k, 0.0) for k in names]
                                                   for vals in res.case_values]), "1",
                "dispersion fraction per case and parameter")
        out.add(f"{g}/parameter_names", names, "1", "dispersed parameter")
        out.datasets[f"{g}/case_parameters"].dims = (f"{g}/case_names", f"{g}/parameter_names")
    for disc, base in ((False, g), (True, f"{g}/discrete")):
        if disc and not any(ev.discrete for row in res.evaluations for ev in row):
            continue
        for name, (units, ln) in MARGIN_NAMES.items():
            out.add(f"{base}/{name}", _grid(res, lambda r, n=name: float(getattr(r, n)), disc),
                    units, ("sampled loop: " if disc else "") + ln, dims=tc)
        out.add(f"{base}/stable", _grid(res, lambda r: float(r.stable), disc) > 0.5, "1",
                "closed loop stable (poles, cross-checked by the Nyquist count)", dims=tc)
        out.add(f"{base}/crossover_frequency", _grid(res, lambda r: r.crossover_omega, disc),
                "rad s-1", "rigid-body gain crossover", dims=tc)
        peak = np.full((len(res.times), len(res.case_names), len(res.mode_names)), np.nan)
        for k, row in enumerate(res.evaluations):
            for c, ev in enumerate(row):
                rep = ev.discrete if disc else ev.report
                if rep is None:
                    continue
                for j, m in enumerate(res.mode_names):
                    peak[k, c, j] = rep.mode_peak_gain_db.get(m, np.nan)
        out.add(f"{base}/mode_peak_gain", peak, "dB", "peak open-loop gain near each mode",
                dims=tcm)
    pm = np.full((len(res.times), len(res.case_names), len(res.mode_names)), np.nan)
    for k, row in enumerate(res.evaluations):
        for c, ev in enumerate(row):
            for j, m in enumerate(res.mode_names):
                pm[k, c, j] = ev.report.mode_phase_margin_deg.get(m, np.nan)
    out.add(f"{g}/mode_phase_margin", pm, "degree",
            "phase margin of a phase-stabilised mode (NaN: gain-stabilised)", dims=tcm)
    # every crossing
    rows = [(k, c, x) for k, row in enumerate(res.evaluations) for c, ev in enumerate(row)
            for x in ev.report.crossings]
    cg = f"{g}/crossings"
    out.add(f"{cg}/slice", np.array([r[0] for r in rows], dtype=np.int64), "1", "slice index")
    out.add(f"{cg}/case", np.array([r[1] for r in rows], dtype=np.int64), "1", "case index")
    out.add(f"{cg}/kind", [r[2].kind for r in rows] or [""], "1", "gain or phase crossing")
    out.add(f"{cg}/source", [r[2].source for r in rows] or [""], "1",
            "rigid, drift, or the mode the crossing belongs to")
    out.add(f"{cg}/frequency", np.array([r[2].omega for r in rows]), "rad s-1", "frequency")
    out.add(f"{cg}/gain", np.array([r[2].gain_db for r in rows]), "dB", "|L| at the crossing")
    out.add(f"{cg}/phase", np.array([r[2].phase_deg for r in rows]), "degree",
            "arg L at the crossing")
    out.add(f"{cg}/margin", np.array([r[2].margin for r in rows]), "1",
            "phase margin [degree] of a gain crossing, gain margin [dB] of a phase crossing")
    out.add(f"{cg}/delay_margin", np.array([r[2].delay_margin for r in rows]), "s",
            "delay margin of a gain crossing")
    # requirements
    out.add(f"{g}/requirements/name", [r[0] for r in res.requirements], "1", "requirement")
    out.add(f"{g}/requirements/limit", np.array([r[1] for r in res.requirements]), "1",
            f"limit (units in {g}/requirements/units)")
    out.add(f"{g}/requirements/units", [r[2] for r in res.requirements], "1", "units")
    out.add(f"{g}/pass", res.passed, "1", "requirement met (n_t, n_c, n_req)",
            dims=tc + (f"{g}/requirement_names",))
    worst = worst_cases(res)
    out.add(f"{g}/worst/value", np.array([w[3] for w in worst]), "1",
            "worst value per requirement (units in /margins/requirements/units; stable: the "
            "count of unstable slice-cases)")
    out.add(f"{g}/worst/time", np.array([res.times[w[4]] if w[4] >= 0 else np.nan
                                         for w in worst]), "s", "slice of the worst value")
    out.add(f"{g}/worst/case", [res.case_names[w[5]] if w[5] >= 0 else "" for w in worst],
            "1", "case of the worst value")
    out.add(f"{g}/nan_reasons", np.array([["; ".join(f"{k}: {v}" for k, v in
                                                     ev.report.reasons.items()) or "-"
                                           for ev in row] for row in res.evaluations],
                                         dtype=object).astype(str), "1",
            "why a margin of the slice-case is NaN (does not exist)", dims=tc)
    # the nominal loops, exactly as evaluated, and their frequency responses
    for k, row in enumerate(res.evaluations):
        ev = row[0]
        s = f"{g}/slices/{k}"
        out.add(f"{s}/A", ev.loop.A, "1", "L(s) = (C (sI - A)^-1 B + D) exp(-s delay), SI")
        out.add(f"{s}/B", ev.loop.B, "1", "input matrix")
        out.add(f"{s}/C", ev.loop.C, "1", "output matrix")
        out.add(f"{s}/D", ev.loop.D, "1", "feed-through")
        out.add(f"{s}/state_names", ev.loop.states, "1", "state names")
        out.add(f"{s}/delay", ev.loop.delay, "s", "pure delay of the loop")
        out.add(f"{s}/mode_names", list(ev.modes) or [""], "1",
                "modes whose bands classify the crossings")
        out.add(f"{s}/mode_frequency", np.array(list(ev.modes.values())), "rad s-1",
                "natural frequency of each mode")
        out.add(f"{s}/omega_range", np.array(ev.omega_range), "rad s-1",
                "frequency range searched for crossings")
        fp = res.points[k]
        out.attributes[s] = {"time_s": fp.time, "phase": fp.phase, "mu_alpha_s-2": fp.mu_alpha,
                             "mu_c": fp.mu_c, "dynamic_pressure_Pa": fp.dynamic_pressure,
                             "mode_band": res.mode_band,
                             "attitude_gain": res.autopilots[k].attitude_gain,
                             "rate_gain": res.autopilots[k].rate_gain}
        omega = plot_grid(ev.modes)
        resp = ev.loop.response(omega)
        f = f"{g}/frequency_response/{k}"
        out.add(f"{f}/omega", omega, "rad s-1", "frequency")
        out.add(f"{f}/gain_db", 20 * np.log10(np.abs(resp)), "dB", "|L(j omega)|, nominal")
        out.add(f"{f}/phase_deg", np.degrees(np.unwrap(np.angle(resp))), "degree",
                "arg L(j omega), nominal, unwrapped")
        if k in res.plot_slices and len(row) > 1:
            cases = np.array([e.loop.response(omega) for e in row])
            out.add(f"{f}/cases_gain_db", 20 * np.log10(np.abs(cases)), "dB",
                    "|L| of every case (n_c, n_omega)")
            out.add(f"{f}/cases_phase_deg", np.degrees(np.unwrap(np.angle(cases), axis=1)),
                    "degree", "arg L of every case, unwrapped")
    out.attributes[g] = {"source": res.source, "plot_slices": ",".join(map(str, res.plot_slices)),
                         "convention": "L(s) broken at the actuator command, negative feedback"
                         " (closed loop 1/(1+L)); gain margins positive dB: aero = reduction, "
                         "rigid = increase; NaN: the margin does not exist"}


def plot_grid(modes: dict[str, float]) -> F:
    """Frequencies [rad/s] for Bode and Nichols: log-spaced, dense around every mode."""
    base = np.logspace(-2, 3, 1500)
    extra = [w * (1 + np.linspace(-0.05, 0.05, 41)) for w in modes.values()]
    return np.unique(np.concatenate([base] + extra))


def worst_cases(res: MarginsResult) -> list[tuple[str, float, str, float, int, int, bool]]:
    """Per requirement: (name, limit, units, worst value, slice, case, all pass).

    The worst value is the smallest margin (the largest mode peak gain; for ``stable`` the
    count of unstable slice-cases), over every slice and case.
    """
    rows = []
    for j, (name, lim, units) in enumerate(res.requirements):
        ok = bool(res.passed[:, :, j].all())
        if name == "stable":
            bad = np.argwhere(~res.passed[:, :, j])
            k, c = (int(bad[0][0]), int(bad[0][1])) if len(bad) else (-1, -1)
            rows.append((name, lim, units, float(len(bad)), k, c, ok))
            continue
        if name.startswith("mode:"):
            m = name[5:]
            vals = np.array([[ev.report.mode_peak_gain_db.get(m, np.nan) for ev in row]
                             for row in res.evaluations])
            sign = -1.0
        else:
            vals = np.array([[float(getattr(ev.report, name)) for ev in row]
                             for row in res.evaluations])
            sign = 1.0
        if not np.isfinite(vals).any():
            rows.append((name, lim, units, float("nan"), -1, -1, ok))
            continue
        flat = int(np.nanargmin(sign * vals))
        k, c = divmod(flat, vals.shape[1])
        rows.append((name, lim, units, float(vals[k, c]), int(k), int(c), ok))
    return rows
