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
    Crossing,
    MarginReport,
    MarginsError,
    batch_margins,
    batch_sampled_margins,
    batch_unstable,
    discrete_loop_margins,
    loop_margins,
)
from launcher_cli.physics.pitch_loop import (
    Autopilot,
    FlightPoint,
    LinearSystem,
    PlantStack,
    controller,
    discrete_controller,
    discrete_loop,
    disperse,
    dispersion_arrays,
    loop,
    open_plant,
    open_plants,
    series,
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
    #: sampled loops evaluated exactly because their modal form was ill-conditioned
    n_fallback: int = 0
    #: ``--verify``: the out-of-sample verdict (None: not run)
    verification: Any = None
    #: the drift (flight-path) terms of the loops (``analyses.margins.drift``)
    drift: bool = True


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
        global _PRUNED
        if not _PRUNED:                # once per process: the cache stays bounded
            _PRUNED = True
            prune_cache(Path(where))
    except OSError:
        pass
    return rep


#: most entries kept under ``$LVDYN_MARGINS_CACHE`` (a few kB each)
CACHE_MAX_ENTRIES = 20000
_PRUNED = False


def prune_cache(where: Path, keep: int = CACHE_MAX_ENTRIES) -> int:
    """Remove the least recently written entries of a margins cache beyond ``keep``, and
    temporaries of writers that are gone (older than an hour); the number removed."""
    import time

    entries = []
    removed = 0
    now = time.time()
    for p in where.glob("*/*"):
        try:
            st = p.stat()
        except OSError:
            continue
        if p.name.startswith("."):
            if now - st.st_mtime > 3600:
                p.unlink(missing_ok=True)
                removed += 1
            continue
        if p.suffix == ".pkl":
            entries.append((st.st_mtime, p))
    entries.sort()
    for _, p in entries[:max(0, len(entries) - keep)]:
        p.unlink(missing_ok=True)
        removed += 1
    return removed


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
        apd = replace(ap, computation_delay=ap.computation_delay * (1 + values["delay"]))
    dsys = discrete_loop(fpd, apd, drift)
    return _memo(discrete_loop_margins, (dsys.A, dsys.B, dsys.C, dsys.D), dsys.dt,
                 modes=modes, band=st.mode_band)


#: a verdict of the batched and exact engines may differ where the margin lies this close to
#: its limit (both engines' accuracy: crossings refined until |L| is 1 within 1e-7, i.e.
#: 1e-6 dB; a phase within 1e-6 rad; modal sums within cond(V) eps)
VERDICT_TOL = {"dB": 1e-4, "degree": 1e-3, "s": 1e-5, "1": 0.0}


def check_nominal(fp: FlightPoint, exact: Evaluation, batched: Evaluation,
                  st: MarginsSettings, reqs: Requirements) -> None:
    """The batched and exact verdicts of a slice's nominal case agree (continuous and
    sampled), except where the exact value lies within :data:`VERDICT_TOL` of its limit;
    else :class:`AnalysisError` naming the slice and the requirements."""
    bad = []
    for sampled in (True, False):
        me, mb = exact.margins(fp, st, sampled), batched.margins(fp, st, sampled)
        for q, a, b in zip(reqs, reqs.judge(me), reqs.judge(mb), strict=True):
            if a == b:
                continue
            if q.name == "stable":
                x = np.nan
            elif q.name.startswith("mode:"):
                x = me.mode_peak_gain_db.get(q.name[5:], np.nan)
            else:
                x = float(getattr(me, "delay_margin" if q.name == reqs.delay_name else q.name))
            if np.isfinite(x) and abs(x - q.limit) <= VERDICT_TOL.get(q.units, 0.0):
                continue
            bad.append(f"{q.name} ({'sampled' if sampled else 'continuous'} loop: exact "
                       f"{'met' if a else 'missed'}, batched {'met' if b else 'missed'})")
    if bad:
        raise AnalysisError(f"margins at t = {fp.time:g} s: the batched and exact engines "
                            f"disagree on the nominal case: {', '.join(bad)}")


@dataclass
class _Slice:
    """One slice's judged cases: evaluations, pass flags (sampled verdict, continuous),
    reasons, and each case's distance to its nearest limit (fraction of |limit|)."""

    row: list[Evaluation]
    passed: F
    passed_c: F
    why: list[list[str]]
    closeness: float
    n_fallback: int
    sampled: bool


def _values(m: LoopMargins, reqs: Requirements) -> F:
    """Each requirement's judged value as a margin (value - limit, larger is better; a mode
    peak's limit - peak) over |limit|; NaN where it has none (``stable``, a missing margin,
    a zero limit)."""
    out = np.full(len(reqs), np.nan)
    for i, q in enumerate(reqs):
        if q.name == "stable" or not q.limit:
            continue
        if q.name.startswith("mode:"):
            out[i] = (q.limit - m.mode_peak_gain_db.get(q.name[5:], np.nan)) / abs(q.limit)
            continue
        value = m.delay_margin if q.name in ("rigid_delay_margin", "delay_margin") else \
            getattr(m, q.name, np.nan)
        out[i] = (float(value) - q.limit) / abs(q.limit)
    return out


def _closeness(values: F) -> float:
    """Of a slice's cases' :func:`_values` (cases, requirements): the distance of the
    nearest worst-case margin to its limit, as a fraction of the limit (inf: none)."""
    if not values.size:
        return float("inf")
    worst = np.min(np.where(np.isfinite(values), values, np.inf), axis=0)
    worst = worst[np.isfinite(worst)]
    return float(np.min(np.abs(worst))) if worst.size else float("inf")


def _refine(a: _Slice, b: _Slice, fraction: float) -> bool:
    """Halve the interval between two slices: a requirement's verdict changes between them
    (it fails in some case at one end and in none at the other), or a worst-case margin at
    either end lies within ``fraction`` of its limit."""
    if not np.array_equal(np.all(a.passed, axis=0), np.all(b.passed, axis=0)):
        return True
    return min(a.closeness, b.closeness) <= fraction


def _judge_slices(pts: list[FlightPoint], aps: list[Autopilot],
                  cases: list[tuple[str, dict[str, float]]], length: float,
                  st: MarginsSettings, mode_names: list[str], reqs: Requirements,
                  progress: Progress | None, done_before: int
                  ) -> Iterator[tuple[FlightPoint, Autopilot, _Slice]]:
    """Every case of each slice: the exact engine for the nominal case (its disk margins and
    plots, and the check of the batched engine), the batched engines for every case."""
    exact = evaluate_all([(fp, ap, cases[0][1], length, st, st.drift, st.discrete)
                          for fp, ap in zip(pts, aps, strict=True)])
    for k, (fp, ap) in enumerate(zip(pts, aps, strict=True)):
        ev0 = next(exact)
        if isinstance(ev0, MarginsError):
            raise AnalysisError(f"margins at t = {fp.time:g} s, case 'nominal': the "
                                f"closed-loop poles and the Nyquist count disagree ({ev0})"
                                ) from None
        if not isinstance(ev0, Evaluation):
            raise AnalysisError(f"margins at t = {fp.time:g} s, case 'nominal': {ev0}"
                                ) from None
        try:
            bs = evaluate_batch(fp, ap, [vals for _, vals in cases], length, st, mode_names,
                                st.drift, st.discrete)
        except (ArithmeticError, np.linalg.LinAlgError, ValueError) as exc:
            raise AnalysisError(f"margins at t = {fp.time:g} s (batched engine): {exc}"
                                ) from None
        row = [ev0] + bs.evaluations[1:]
        passed = np.zeros((len(cases), len(reqs)), dtype=bool)
        passed_c = np.zeros_like(passed)
        why: list[list[str]] = []
        values = np.full((len(cases), len(reqs)), np.nan)
        sampled = False
        for c, (name, vals) in enumerate(cases):
            ev = row[c]
            fpd = disperse(fp, vals, length)
            m = ev.margins(fpd, st, sampled=True)
            verdicts = reqs.verdicts(m)
            passed[c] = [v is None for v in verdicts]
            passed_c[c] = ev.judged(fpd, st, reqs, sampled=False)
            sampled = sampled or ev.discrete is not None
            why.append([v or "" for v in verdicts])
            values[c] = _values(m, reqs)
            if progress:
                progress(done_before * len(cases) + k * len(cases) + c + 1,
                         (done_before + len(pts)) * len(cases),
                         f"margins: t = {fp.time:g} s, {name}")
        check_nominal(fp, ev0, bs.evaluations[0], st, reqs)
        yield fp, ap, _Slice(row, passed, passed_c, why, _closeness(values), bs.n_fallback,
                             sampled)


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
    slices: dict[float, _Slice] = {}
    n_fallback = 0

    def judge(pts_: list[FlightPoint], aps_: list[Autopilot]) -> None:
        nonlocal n_fallback
        for fp, _ap, sl in _judge_slices(pts_, aps_, cases, length, st, mode_names, reqs,
                                        progress, len(slices)):
            slices[fp.time] = sl
            n_fallback += sl.n_fallback

    judge(pts, aps)
    # refinement: the default slices (no times_s given) halved where a verdict changes
    # between two slices or a worst-case margin is near its limit
    if conditions is None and st.times_s is None and (trajectory is not None
                                                      or st.flight_points is None):
        for _ in range(st.refine_levels):
            ts = sorted(slices)
            mids = [0.5 * (t0 + t1) for t0, t1 in zip(ts[:-1], ts[1:], strict=True)
                    if _refine(slices[t0], slices[t1], st.refine_fraction)]
            if not mids:
                break
            more, _ = conditions_for(loaded, trajectory, progress, times=mids)
            new_pts = flight_points(cfg, more, st.n_modes, st.element_length_m, st.slosh, w)
            judge(new_pts, [autopilot_at(cfg, fp, w) for fp in new_pts])
            pts = pts + new_pts
            aps = aps + [autopilot_at(cfg, fp, w) for fp in new_pts]
    # the slices plotted are where the user asked (not the nearest slice): each one not a
    # slice already is added as one
    extra = [float(x) for x in (st.plot_times_s or [])
             if not any(abs(fp.time - x) <= 1e-9 for fp in pts)]
    if extra and conditions is None:
        more, _ = conditions_for(loaded, trajectory, progress, times=sorted(set(extra)))
        new_pts = flight_points(cfg, more, st.n_modes, st.element_length_m, st.slosh, w)
        judge(new_pts, [autopilot_at(cfg, fp, w) for fp in new_pts])
        pts = pts + new_pts
        aps = aps + [autopilot_at(cfg, fp, w) for fp in new_pts]
    order = sorted(range(len(pts)), key=lambda i: pts[i].time)
    pts = [pts[i] for i in order]
    aps = [aps[i] for i in order]
    rows = [slices[fp.time] for fp in pts]
    evals = [r.row for r in rows]
    passed = np.array([r.passed for r in rows], dtype=bool).reshape(
        len(pts), len(cases), len(reqs))
    passed_c = np.array([r.passed_c for r in rows], dtype=bool).reshape(passed.shape)
    why = [r.why for r in rows]
    sampled = any(r.sampled for r in rows)
    times = np.array([fp.time for fp in pts])
    if st.plot_times_s:
        plot = sorted({int(np.argmin(np.abs(times - x))) for x in st.plot_times_s})
    else:
        plot = [int(np.argmax([fp.dynamic_pressure for fp in pts]))]
    return MarginsResult(times, [c[0] for c in cases], [c[1] for c in cases], pts, aps, evals,
                         mode_names, reqs, passed, source, plot, st.mode_band, passed_c,
                         "sampled" if sampled else "continuous", why, n_fallback,
                         drift=st.drift)


# ------------------------------------------------------------------ the batched engine

#: why a margin the batched engine does not find is NaN (the exact engine's reasons)
_NAN_REASONS = {
    "phase_margin": "no rigid-band gain crossing (|L| = 1 outside every mode band)",
    "aero_gain_margin": "no rigid-band phase crossing with |L| > 1 below the rigid crossover "
                        "(aerodynamically stable or no crossing)",
    "rigid_gain_margin": "no rigid-band phase crossing with |L| < 1 above the rigid crossover",
    "delay_margin": "no gain crossing: |L| never equals 1 in the frequency range",
    "rigid_delay_margin": "no rigid-band or drift gain crossing",
}


def _report_of(r: dict[str, np.ndarray], i: int, names: list[str], present: list[bool],
               n_unstable: int, pade_order: int = 0, crossings: bool = True) -> MarginReport:
    """Loop ``i`` of a batched engine's arrays ``r`` as a :class:`MarginReport` (no disk
    margin: NaN; open-loop and Nyquist counts not computed: -1; ``n_unstable`` -1: the
    closed-loop poles not computed, ``stable`` False and not to be judged)."""

    def name(code: int) -> str:
        return "rigid" if code == -1 else "drift" if code == -2 else names[code]

    xs: list[Crossing] = []
    if crossings:
        g = np.isfinite(r["wc"][i])
        for w, gd, ph, m, d, c in zip(r["wc"][i][g], r["gain_gain_db"][i][g],
                                      r["gain_phase_deg"][i][g], r["pm"][i][g],
                                      r["dm"][i][g], r["gain_source"][i][g], strict=True):
            xs.append(Crossing("gain", float(w), float(gd), float(ph), float(m), float(d),
                               name(int(c))))
        p = np.isfinite(r["w180"][i])
        for w, gd, ph, c in zip(r["w180"][i][p], r["phase_gain_db"][i][p],
                                r["phase_phase_deg"][i][p], r["phase_source"][i][p],
                                strict=True):
            xs.append(Crossing("phase", float(w), float(gd), float(ph), float(-gd), np.nan,
                               name(int(c))))
        xs.sort(key=lambda x: (x.omega, x.kind))
    vals = {k: float(r[k][i]) for k in ("aero_gain_margin", "rigid_gain_margin",
                                        "phase_margin", "delay_margin", "rigid_delay_margin",
                                        "crossover_omega")}
    reasons = {k: why for k, why in _NAN_REASONS.items() if not np.isfinite(vals[k])}
    if "phase_margin" in reasons:
        reasons["crossover_omega"] = reasons["phase_margin"]
    peaks = {n: float(r["mode_peak_gain_db"][i, j]) for j, n in enumerate(names)
             if present[j]}
    mpm = {n: float(r["mode_phase_margin_deg"][i, j]) for j, n in enumerate(names)
           if present[j]}
    for n, x in mpm.items():
        if not np.isfinite(x):
            reasons[f"mode_phase_margin_deg:{n}"] = "no gain crossing in band: gain-stabilised"
    stable = n_unstable == 0
    if n_unstable < 0:
        reasons["disk_margin"] = ("closed-loop poles not computed (the stability of this "
                                  "loop is not judged)")
    elif not stable:
        reasons["disk_margin"] = "closed loop unstable"
    else:
        reasons["disk_margin"] = "not computed by the batched engine"
    return MarginReport(
        crossings=xs, aero_gain_margin=vals["aero_gain_margin"],
        rigid_gain_margin=vals["rigid_gain_margin"], phase_margin=vals["phase_margin"],
        delay_margin=vals["delay_margin"], disk_margin=np.nan, disk_gain_margin_db=np.nan,
        disk_phase_margin_deg=np.nan, crossover_omega=vals["crossover_omega"], stable=stable,
        n_unstable_closed_loop=int(n_unstable), n_unstable_open_loop=-1,
        nyquist_encirclements=-1, mode_peak_gain_db=peaks, mode_phase_margin_deg=mpm,
        reasons=reasons, pade_order=pade_order,
        rigid_delay_margin=vals["rigid_delay_margin"])


def _groups(systems: list[LinearSystem]) -> list[NDArray[np.int64]]:
    """Indices of the systems grouped by state count (one stack each)."""
    sizes = np.array([s.A.shape[0] for s in systems])
    return [np.nonzero(sizes == n)[0] for n in np.unique(sizes)]


def sampled_batch(plants: list[LinearSystem], delays: F, ap: Autopilot, mode_omega: F,
                  band: float) -> dict[str, np.ndarray]:
    """:func:`~launcher_cli.physics.margins.batch_sampled_margins` of open plants
    (:func:`~launcher_cli.physics.pitch_loop.open_plant`) with their loop delays ``delays``
    [s] (actuator and computation) under the flight computer ``ap``, grouped by state
    count, the arrays in the plants' order."""
    dt = 1.0 / ap.sample_rate
    ctl = discrete_controller(ap, dt)
    n = len(plants)
    out: dict[str, np.ndarray] = {}
    for idx in _groups(plants):
        ps = [plants[i] for i in idx]
        if any(np.any(p.D) for p in ps):
            raise ValueError("the sampled plant must be strictly proper")
        r = batch_sampled_margins(np.stack([p.A for p in ps]), np.stack([p.B for p in ps]),
                                  np.stack([p.C for p in ps]), delays[idx], dt, ctl.A, ctl.B,
                                  ctl.C, ctl.D, mode_omega=mode_omega[idx], band=band)
        _scatter(out, r, idx, n)
    return out


def _scatter(out: dict[str, np.ndarray], r: dict[str, np.ndarray], idx: NDArray[np.int64],
             n: int) -> None:
    """Put one group's arrays ``r`` at rows ``idx`` of ``out`` (NaN-padded to the widest)."""
    for k, v in r.items():
        v = np.asarray(v)
        if k not in out:
            shape = (n,) + v.shape[1:]
            fill: Any = np.nan if v.dtype.kind in "fc" else 0
            out[k] = np.full(shape, fill, dtype=v.dtype)
        cur = out[k]
        if v.ndim == 2 and v.shape[1] != cur.shape[1]:
            width = max(v.shape[1], cur.shape[1])
            cur = _pad(cur, width)
            v = _pad(v, width)
            out[k] = cur
        cur[idx] = v


def _pad(a: np.ndarray, width: int) -> np.ndarray:
    """``a`` (n, k) padded to (n, width) with NaN (-1 for an integer array)."""
    if a.shape[1] >= width:
        return a
    fill: Any = np.nan if a.dtype.kind in "fc" else -1
    return np.concatenate([a, np.full((a.shape[0], width - a.shape[1]), fill, dtype=a.dtype)],
                          axis=1)


def _continuous_batch(loops: list[LinearSystem], rng: F, mode_omega: F, band: float,
                      order: int) -> tuple[dict[str, np.ndarray], NDArray[np.int64]]:
    """Batched continuous margins (``batch_margins``) and unstable closed-loop counts
    (``batch_unstable``, the delay by its Pade approximant of ``order``) of loops."""
    n = len(loops)
    out: dict[str, np.ndarray] = {}
    n_uns = np.zeros(n, np.int64)
    nm = mode_omega.shape[1]
    for idx in _groups(loops):
        ls = [loops[i] for i in idx]
        a, b = np.stack([x.A for x in ls]), np.stack([x.B for x in ls])
        c, d = np.stack([x.C for x in ls]), np.stack([x.D for x in ls])
        tau = np.array([x.delay for x in ls])
        r = batch_margins(a, b, c, d, tau, rng[idx], band=band, mode_omega=mode_omega[idx],
                          mode_peaks=True, modes={f"m{j}": 1.0 for j in range(nm)})
        mw = mode_omega[idx]
        mpm = np.full(mw.shape, np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            for j in range(nm):
                inb = np.abs(np.log(r["wc"] / mw[:, j:j + 1])) <= np.log1p(band)
                sel = np.where(np.isfinite(r["pm"]) & inb, np.abs(r["pm"]), np.inf).min(axis=1)
                mpm[:, j] = np.where(np.isfinite(sel), sel, np.nan)
        r["mode_phase_margin_deg"] = mpm
        if nm == 0:
            r["mode_peak_gain_db"] = np.zeros((len(idx), 0))
        _scatter(out, r, idx, n)
        n_uns[idx] = batch_unstable(a, b, c, d, tau, order)
    return out, n_uns


def pade_order_of(fp: FlightPoint, ap: Autopilot, drift: bool) -> int:
    """The Pade order of a slice's batched continuous stability check: from the nominal
    loop's search range and delay, with room for the largest dispersion (x 1.5), as the
    batched campaign chooses it."""
    top = omega_range(fp, ap, mode_frequencies(fp))[1]
    delay = (open_plant(fp, drift).delay + ap.computation_delay
             + (0.5 / ap.sample_rate if ap.sample_rate else 0.0))
    return int(min(12, max(2, np.ceil(0.75 * top * delay) + 2)))


@dataclass
class BatchSlice:
    """The batched evaluation of one slice's cases: per case its :class:`Evaluation`
    (``None`` where not built) and how many sampled loops fell back to the exact engine."""

    evaluations: list[Evaluation]
    n_fallback: int


def evaluate_batch(fp: FlightPoint, ap: Autopilot, cases: list[dict[str, float]],
                   length: float, st: MarginsSettings, mode_names: list[str],
                   drift: bool = True, discrete: bool = True, continuous: bool = True,
                   crossings: bool = True) -> BatchSlice:
    """Every case of one slice on the batched engines: the continuous loop
    (``batch_margins``, stability from a Pade delay) and the sampled loop
    (``batch_sampled_margins``), each whole and with its bending modes removed (slosh kept),
    as :func:`evaluate` judges them.  A sampled loop whose modal form is ill-conditioned is
    evaluated exactly (:func:`discrete_report`), counted in ``n_fallback``.  No disk margin.
    ``continuous=False``: the continuous reports are the sampled ones and each
    :attr:`Evaluation.loop` is the open plant (only the sampled verdict is wanted, as
    ``--verify``)."""
    n = len(cases)
    fpds = [disperse(fp, vals, length) for vals in cases]
    modes = [mode_frequencies(f) for f in fpds]
    mw = np.array([[m.get(nm, np.nan) for nm in mode_names] for m in modes]
                  ).reshape(n, len(mode_names))
    present = np.isfinite(mw)
    rngs = np.array([omega_range(f, ap, m) for f, m in zip(fpds, modes, strict=True)])
    dsc = np.array([1.0 + vals.get("delay", 0.0) for vals in cases])
    has_modes = [bool(f.modes) for f in fpds]
    kinds = [("full", fpds)]
    if any(has_modes):
        kinds.append(("rigid", [replace(f, modes=()) for f in fpds]))
    sampled = discrete and ap.sample_rate > 0
    ctl = controller(ap)
    order = pade_order_of(fp, ap, drift) if (continuous or not sampled) else 0
    reps: dict[tuple[str, bool], list[MarginReport | None]] = {}
    loops_full: list[LinearSystem] = []
    n_fb = 0
    plants_full: list[LinearSystem] = []
    for kind, pts in kinds:
        plants = [open_plant(f, drift) for f in pts]
        if kind == "full":
            plants_full = plants
        kw = mw if kind == "full" else np.zeros((n, 0))
        knames = mode_names if kind == "full" else []
        kpres = present if kind == "full" else np.zeros((n, 0), bool)
        if continuous or not sampled:
            loops = []
            for p in plants:
                lp = series(p, ctl)
                lp.info = {}
                loops.append(lp)
            for lp, s in zip(loops, dsc, strict=True):
                lp.delay *= s
            if kind == "full":
                loops_full = loops
            r, n_uns = _continuous_batch(loops, rngs, kw, st.mode_band, order)
            reps[(kind, False)] = [_report_of(r, i, knames, list(kpres[i]), int(n_uns[i]),
                                              order, crossings) for i in range(n)]
        if sampled:
            taus = np.array([p.delay + ap.computation_delay * s
                             for p, s in zip(plants, dsc, strict=True)])
            r = sampled_batch(plants, taus, ap, kw, st.mode_band)
            out: list[MarginReport | None] = []
            for i in range(n):
                if r["ill_conditioned"][i]:
                    n_fb += 1
                    out.append(discrete_report(pts[i], ap, cases[i], st, drift,
                                               modes[i] if kind == "full" else {}))
                else:
                    out.append(_report_of(r, i, knames, list(kpres[i]),
                                          int(r["n_unstable"][i]), 0, crossings))
            reps[(kind, True)] = out
    if not loops_full:
        # only the sampled verdict wanted: the open plants stand for the loops (not built)
        loops_full = plants_full
    evs = []
    for i in range(n):
        full_c = reps.get(("full", False), reps.get(("full", True), [None] * n))[i]
        assert full_c is not None
        rig_c = rig_d = None
        if has_modes[i]:
            where = _range_note(tuple(rngs[i]), modes[i], ap)
            rc = reps.get(("rigid", False), reps.get(("rigid", True), [None] * n))[i]
            rig_c = None if rc is None else _noted(rc, where)
            rd = reps.get(("rigid", True), [None] * n)[i]
            rig_d = None if rd is None else _noted(rd, where)
        evs.append(Evaluation(full_c, reps.get(("full", True), [None] * n)[i], loops_full[i],
                              modes[i], (float(rngs[i][0]), float(rngs[i][1])), rig_c, rig_d))
    return BatchSlice(evs, n_fb)


def sampled_stack(plants: PlantStack, taus: F, ap: Autopilot, mode_omega: F, band: float,
                  closed_loop: bool = True) -> dict[str, np.ndarray]:
    """:func:`sampled_batch` of stacked open plants of one structure
    (:func:`~launcher_cli.physics.pitch_loop.open_plants`) with their loop delays ``taus``
    [s]: one call of the batched sampled engine (``closed_loop=False``: without the
    closed-loop eigenvalues, ``n_unstable`` -1)."""
    dt = 1.0 / ap.sample_rate
    ctl = discrete_controller(ap, dt)
    return batch_sampled_margins(plants.A, plants.B, plants.C, taus, dt, ctl.A, ctl.B, ctl.C,
                                 ctl.D, mode_omega=mode_omega, band=band,
                                 closed_loop=closed_loop)


def judge_sampled(fp: FlightPoint, ap: Autopilot, cases: list[dict[str, float]],
                  length: float, st: MarginsSettings, mode_names: list[str],
                  reqs: Requirements, drift: bool = True,
                  arrays: dict[str, F] | None = None) -> tuple[list[str | None], int]:
    """The sampled verdict of many vehicles at one slice, as :func:`evaluate_batch`
    (``continuous=False``) then :meth:`Evaluation.margins_at` and
    :meth:`Requirements.verdicts` judge them, with the open plants assembled for all the
    vehicles at once (:func:`~launcher_cli.physics.pitch_loop.open_plants`).

    ``arrays``: the cases as :func:`~launcher_cli.physics.pitch_loop.dispersion_arrays`
    (computed from ``cases`` when not given).  Returns per vehicle its first missed
    requirement (``"<name>: <why>"``, None: all met) and how many sampled loops fell back
    to the exact engine.  Needs a sampling flight computer (``ap.sample_rate > 0``).
    """
    if ap.sample_rate <= 0:
        raise ValueError("judge_sampled needs a sampling flight computer")
    n = len(cases)
    d = dispersion_arrays(cases) if arrays is None else arrays
    dsc = 1.0 + d["delay"] if "delay" in d else np.ones(n)
    full = open_plants(fp, d, n, length, drift, modes=True)
    mw = np.array([full.mode_omega.get(nm, np.full(n, np.nan)) for nm in mode_names]
                  ).reshape(len(mode_names), n).T
    present = np.isfinite(mw)
    kinds: list[tuple[str, PlantStack]] = [("full", full)]
    if fp.modes:
        kinds.append(("rigid", open_plants(fp, d, n, length, drift, modes=False)))
    n_fb = 0
    reps: dict[str, list[MarginReport | None]] = {}
    for kind, ps in kinds:
        taus = ps.delay + ap.computation_delay * dsc
        kw = mw if kind == "full" else np.zeros((n, 0))
        knames = mode_names if kind == "full" else []
        # the rigid loop's own stability is not judged (loop_margins_of takes it from the
        # whole loop): its closed-loop eigenvalues are not computed
        r = sampled_stack(ps, taus, ap, kw, st.mode_band, closed_loop=kind == "full")
        out: list[MarginReport | None] = []
        for i in range(n):
            if r["ill_conditioned"][i]:
                n_fb += 1
                fpd = disperse(fp, cases[i], length)
                if kind == "rigid":
                    fpd = replace(fpd, modes=())
                out.append(discrete_report(fpd, ap, cases[i], st, drift,
                                           mode_frequencies(fpd)))
            else:
                out.append(_report_of(r, i, knames, list(present[i]) if kind == "full"
                                      else [], int(r["n_unstable"][i]), 0, False))
        reps[kind] = out
    act_w = (None if fp.actuator_frequency is None else
             fp.actuator_frequency * (1.0 + d["actuator_bandwidth"])
             if "actuator_bandwidth" in d else fp.actuator_frequency * np.ones(n))
    first: list[str | None] = []
    for i in range(n):
        fr = reps["full"][i]
        assert fr is not None
        rig = None
        if "rigid" in reps:
            modes_i = {k: float(w[i]) for k, w in full.mode_omega.items() if np.isfinite(w[i])}
            top = [1.5 * w for w in modes_i.values()]
            if act_w is not None and act_w[i]:
                top.append(1.5 * float(act_w[i]))
            top.append(np.pi * ap.sample_rate)
            rng = (1e-4, float(max(top + [10.0])))
            rr = reps["rigid"][i]
            rig = None if rr is None else _noted(rr, _range_note(rng, modes_i, ap))
        verdicts = reqs.verdicts(loop_margins_of(fr, rig, float(full.mu_alpha[i]),
                                                 reqs.delay_name))
        first.append(next((q.name + ": " + w for q, w in zip(reqs, verdicts, strict=True)
                           if w), None))
    return first, n_fb
