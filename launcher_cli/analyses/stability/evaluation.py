"""The evaluation ``margins`` runs and ``filter-opt`` calls: flight points, design cases, the
loop of each case and its margins (cached, optionally in worker processes)."""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from launcher_cli.analyses.common import require_vehicle
from launcher_cli.analyses.stability.requirements import (
    LoopMargins,
    Requirements,
    delay_requirement,
    loop_margins_of,
    requirement_table,
)
from launcher_cli.config import LoadedConfig
from launcher_cli.config.checks import vehicle_parts
from launcher_cli.config.schema import Config, MarginsSettings, Vehicle
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.model.conditions import conditions_for
from launcher_cli.model.dispersions import dispersion_draws, vertex_set
from launcher_cli.model.flight_point import Conditions, flight_points, vehicle_dispersions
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

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]


@dataclass
class Evaluation:
    """One loop's margins (continuous and sampled) with the loop they came from.

    ``rigid`` and ``rigid_discrete`` are the margins of the same loop with its bending modes
    removed (slosh kept): the rigid-body margins judged (None: no bending mode in the loop,
    then ``report``/``discrete`` serve).  The verdict is the sampled loop's
    (:meth:`judged`) where the flight computer samples, the continuous loop's otherwise.
    """

    report: MarginReport
    discrete: MarginReport | None
    loop: LinearSystem
    modes: dict[str, float]
    omega_range: tuple[float, float] = (0.0, 0.0)
    rigid: MarginReport | None = None
    rigid_discrete: MarginReport | None = None

    def margins(self, fp: FlightPoint, st: MarginsSettings, sampled: bool = True
                ) -> LoopMargins:
        """The judged margins of the sampled loop (``sampled`` and one exists) or of the
        continuous loop; ``fp`` the dispersed flight point (its ``mu_alpha``)."""
        return self.margins_at(fp.mu_alpha, delay_requirement(st), sampled)

    def margins_at(self, mu_alpha: float, dname: str, sampled: bool = True) -> LoopMargins:
        """As :meth:`margins` from ``mu_alpha`` [s^-2] and the delay requirement's name."""
        if sampled and self.discrete is not None:
            return loop_margins_of(self.discrete, self.rigid_discrete, mu_alpha, dname)
        return loop_margins_of(self.report, self.rigid, mu_alpha, dname)

    def judged(self, fp: FlightPoint, st: MarginsSettings, reqs: Requirements,
               sampled: bool = True) -> list[bool]:
        """Each requirement met by this loop (the sampled loop where there is one)."""
        return reqs.judge(self.margins(fp, st, sampled))


@dataclass
class MarginsResult:
    times: F
    case_names: list[str]
    case_values: list[dict[str, float]]
    points: list[FlightPoint]
    autopilots: list[Autopilot]
    evaluations: list[list[Evaluation]]          # [slice][case]
    mode_names: list[str]
    requirements: Requirements                   # rows (name, limit, units)
    passed: NDArray[np.bool_]                    # (n_t, n_c, n_req): the verdict
    source: str
    plot_slices: list[int] = field(default_factory=list)
    mode_band: float = 0.25
    #: the continuous loop's pass matrix, reported beside the verdict (equal to ``passed``
    #: where the flight computer does not sample)
    passed_continuous: NDArray[np.bool_] | None = None
    #: the loop the verdict ``passed`` judges: "sampled" or "continuous"
    verdict_loop: str = "continuous"
    #: per slice, case and requirement: why it is missed ("" where met)
    fail_reasons: list[list[list[str]]] = field(default_factory=list)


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
    """Nominal, the bounded vertex set of the vehicle's dispersions and Monte Carlo cases.

    The dispersions are ``vehicle.dispersions`` with the per-member families expanded
    (:func:`~launcher_cli.model.flight_point.vehicle_dispersions`: one slope dispersion per
    sensor unit and mode, one displacement per effector and mode).  Vertices
    (:func:`~launcher_cli.model.dispersions.vertex_set`): each dispersion's scan points
    one at a time (a uniform one at +-range_fraction, a normal one at
    +-``normal_vertex_sigmas`` sigma, a ``search`` one over its points), then every corner
    of ``analyses.margins.vertex_corners``.  Monte Carlo: one ``numpy`` generator per case
    from ``SeedSequence(seed).spawn``, so a case's values do not depend on how many there
    are.
    """
    cases: list[tuple[str, dict[str, float]]] = [("nominal", {})]
    disp = vehicle_dispersions(v, st.n_modes)
    if st.vertices and disp:
        corners = [k for k in st.vertex_corners if k in disp]
        try:
            verts = vertex_set(disp, st.normal_vertex_sigmas, corners=corners)
        except ValueError as exc:
            raise ConfigError(f"{where('analyses', 'margins', 'vertex_corners')}: "
                              f"analyses.margins.vertex_corners: {exc}") from None
        if len(verts) > st.max_vertices:
            raise ConfigError(f"{where('analyses', 'margins', 'max_vertices')}: "
                              f"analyses.margins.max_vertices: the dispersions have "
                              f"{len(verts)} vertex cases (limit {st.max_vertices}); raise "
                              "the limit, name fewer vertex_corners, or set vertices: false "
                              "and use monte_carlo")
        cases += [(f"vertex:{name}", vals) for name, vals in verts]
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
    root = Path(__file__).resolve().parents[2]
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
    rig = rig_d = None
    if fpd.modes:
        # the rigid body (slosh kept) by physics: the same loop without its bending modes,
        # searched over the same range (beyond the highest mode and the Nyquist frequency)
        fpr = replace(fpd, modes=())
        rsys = loop(fpr, ap, drift)
        rsys.delay *= 1.0 + values.get("delay", 0.0)
        # no mode bands: every crossing of this loop is the rigid body's (slosh included,
        # which is part of the rigid-body loop; its frequency may sit at the crossover)
        rmodes: dict[str, float] = {}
        where = _range_note(rng, modes, ap)
        rig = _noted(_memo(loop_margins, (rsys.A, rsys.B, rsys.C, rsys.D), rsys.delay,
                           modes=rmodes, band=st.mode_band, omega_range=rng), where)
        if discrete:
            d = discrete_report(fpr, ap, values, st, drift, rmodes)
            rig_d = None if d is None else _noted(d, where)
    return Evaluation(rep, drep, sys, modes, rng, rig, rig_d)


def _range_note(rng: tuple[float, float], modes: dict[str, float], ap: Autopilot) -> str:
    top = max(modes.values(), default=0.0)
    ny = f", the Nyquist frequency {np.pi * ap.sample_rate:.4g} rad/s" if ap.sample_rate else ""
    return (f"searched {rng[0]:g} to {rng[1]:.4g} rad/s, beyond the highest mode "
            f"{top:.4g} rad/s{ny}")


def _noted(rep: MarginReport, where: str) -> MarginReport:
    """``rep`` with the search range added to the reason of every rigid-body margin not
    found (the margin does not exist in a range proven wide enough)."""
    names = ("aero_gain_margin", "rigid_gain_margin", "phase_margin", "delay_margin",
             "rigid_delay_margin")
    reasons = {k: (f"{v}; {where}" if k in names else v) for k, v in rep.reasons.items()}
    return replace(rep, reasons=reasons)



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
    passed_c = np.zeros_like(passed)
    sampled = False
    why: list[list[list[str]]] = []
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
            fpd = disperse(fp, vals, length)
            verdicts = reqs.verdicts(ev.margins(fpd, st, sampled=True))
            passed[k, c] = [v is None for v in verdicts]
            passed_c[k, c] = ev.judged(fpd, st, reqs, sampled=False)
            sampled = sampled or ev.discrete is not None
            if c == 0:
                why.append([])
            why[-1].append([v or "" for v in verdicts])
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
                         mode_names, reqs, passed, source, plot, st.mode_band, passed_c,
                         "sampled" if sampled else "continuous", why)
