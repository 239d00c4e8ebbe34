"""``lvdyn filter-opt``: the bending filters by constrained optimisation (paper Sec. VI-A).

Stands on ``margins``: the same flight points (:func:`margins.conditions_for`), the same
vehicle at each (:func:`flight_point.flight_points`), the same dispersion vertices
(:func:`margins.design_cases`), the same loop (:func:`pitch_loop.open_plant` in series with
the flight computer, i.e. :func:`pitch_loop.loop`), the same requirements and pass rule
(:meth:`stability.Requirements.judge` on the sampled loop, as ``margins`` judges).  The
optimiser's inner evaluation is the batched margin kernel
(:class:`~launcher_cli.physics.filter_design.CaseStack`); the reported margins before and after
are ``margins``' own evaluation (:func:`margins.compute_margins`), and every design case of the
final design is re-evaluated case by case as margins judges it (the batched engines of
``analyses.stability.evaluation.evaluate_batch``: sampled loop, rigid-body loop) as well.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from scipy.optimize import differential_evolution, minimize

from launcher_cli.analyses import stability as M
from launcher_cli.analyses.common import AnalysisResult, require_vehicle
from launcher_cli.analyses.filter_opt.pareto import OBJECTIVES, ParetoFront, nsga2_front
from launcher_cli.analyses.filter_opt.sections import SectionRow, mode_frames, section_rows
from launcher_cli.analyses.stability.evaluation import evaluate_batch
from launcher_cli.config import LoadedConfig
from launcher_cli.config.schema import DISPERSION_KEYS, FilterOptSettings, MarginsSettings
from launcher_cli.errors import AnalysisError, ConfigError
from launcher_cli.model.conditions import TableSource, check_times, conditions_source
from launcher_cli.model.dispersions import vertex_half_width
from launcher_cli.model.flight_point import Conditions, flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.filter_design import (
    GAIN_PARAMS,
    PARAMS,
    BatchResult,
    CaseStack,
    DesignSpace,
    rigid_effect,
    roots,
)
from launcher_cli.physics.margins import MarginsError
from launcher_cli.physics.pitch_loop import Autopilot, FlightPoint, Section, disperse, open_plant

__all__ = ["FilterOptResult", "Problem", "build_problem", "design_case_values", "base_cases",
           "optimise", "run", "infeasible", "filters_yaml", "RIGID_REQS", "pareto_front",
           "pareto_objectives", "Candidate", "designed_sections", "with_design", "gains_dict",
           "judged_margins", "shortfall_table", "binding", "score", "feasible",
           "merged_schedule", "shared_slices"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]

#: The rigid-body requirements (one side of the Pareto trade); the modes are the other.
RIGID_REQS = ("aero_gain_margin", "rigid_gain_margin", "phase_margin", "delay_margin",
              "rigid_delay_margin")
#: the weight a requirement takes when its name is not a weight's (the delay requirement
#: is weighted by ``weights.delay_margin`` whichever margin it judges)
_WEIGHT_OF = {"rigid_delay_margin": "delay_margin"}
_UNIT = Section(100.0, 0.7, 100.0, 0.7)       # a unit section (F = 1) to pad a filter


# ----------------------------------------------------------------------------- the problem

@dataclass
class Problem:
    """Everything the objective needs: design space, design cases, requirements."""

    space: DesignSpace
    stack: CaseStack
    points: list[FlightPoint]                 # per slice (nominal)
    autopilots: list[Autopilot]               # per slice, initial filters
    cases: list[tuple[int, str, dict[str, float]]]   # (slice, name, values) per design case
    mode_names: list[str]
    mu_alpha: F                               # per design case (aero GM may be absent if <= 0)
    st_m: MarginsSettings
    fo: FilterOptSettings
    length: float
    lo: F = field(default_factory=lambda: np.zeros(0))   # scaling of the search variables
    hi: F = field(default_factory=lambda: np.zeros(0))
    gain_times: F = field(default_factory=lambda: np.zeros(0))   # schedule time_s [s]

    @property
    def free_gains(self) -> bool:
        return any(n.startswith("gains.") for n in self.space.names)

    def autopilots_for(self, x: F) -> list[Autopilot]:
        """Every slice's flight computer with design ``x``: its filters, and where gains are
        free, the fin-phase gains interpolated in the schedule as ``autopilot_at`` does."""
        att, rate = self.space.decode(x)
        aps = [replace(ap, attitude_filter=att, rate_filter=rate) for ap in self.autopilots]
        if not self.free_gains:
            return aps
        g = self.space.decode_gains(x)
        out = []
        for fp, ap in zip(self.points, aps, strict=True):
            if fp.phase == "fins":
                ka, kr, ki = (float(np.interp(fp.time, self.gain_times, g[:, j]))
                              for j in range(3))
                ap = replace(ap, attitude_gain=ka, rate_gain=kr,
                             integral_gain=ki if ap.integral_gain or ki else 0.0)
            out.append(ap)
        return out

    def schedule_for(self, x: F) -> F:
        """The gain schedule (n_points, K_a K_r K_i) of design ``x``."""
        return self.space.decode_gains(x)


def _bounds_for(name: str, fo: FilterOptSettings, gains: F) -> list[float]:
    if name in fo.bounds:
        return list(fo.bounds[name])
    which, idx, p = name.split(".")
    if which == "gains":
        if p in fo.gain_bounds:
            return list(fo.gain_bounds[p])   # type: ignore[index]
        g0 = float(gains[int(idx), GAIN_PARAMS.index(p)])
        a, b = (f * g0 for f in fo.gain_bounds_factor)
        return [min(a, b), max(a, b)]
    if p in ("wn_rad_s", "wd_rad_s"):
        return list(fo.frequency_bounds_rad_s)
    return list(fo.zeta_n_bounds if p == "zeta_n" else fo.zeta_d_bounds)


def merged_schedule(loaded: LoadedConfig) -> tuple[F, F]:
    """The gain schedule the design varies: ``vehicle.autopilot.gains`` with the points of
    ``analyses.filter_opt.gain_points_s`` inserted, each at its ``gain_points_start`` gains
    or else at the schedule's value there (held before its first point and after its last,
    as :func:`autopilot_at` interpolates: the merged schedule then flies exactly as the
    vehicle's until a new point is moved).

    Returns
    -------
    time_s : ndarray
        The points' flight times [s], increasing.
    gains : ndarray
        (n_points, 3): ``K_a`` [rad/rad], ``K_r`` [s], ``K_i`` [1/s] at each point.
    """
    cfg = loaded.config
    v = cfg.vehicle
    assert v is not None
    fo = cfg.analyses.filter_opt
    sched = v.autopilot.gains
    new = list(fo.gain_points_s)
    if sched is None:
        if new:
            raise ConfigError(f"{loaded.where('analyses', 'filter_opt', 'gain_points_s')}: "
                              "analyses.filter_opt.gain_points_s: the vehicle has no "
                              "vehicle.autopilot.gains to add points to")
        return np.zeros(0), np.zeros((0, 3))
    t0 = np.array(sched.time_s, dtype=float)
    g0 = np.array([sched.attitude, sched.rate, sched.integral or [0.0] * len(t0)],
                  dtype=float).T
    same = [t for t in new if np.any(t0 == t)]
    if same:
        raise ConfigError(f"{loaded.where('analyses', 'filter_opt', 'gain_points_s')}: "
                          f"analyses.filter_opt.gain_points_s: {same} already in vehicle."
                          "autopilot.gains.time_s (free that point by name instead)")
    t = np.sort(np.concatenate([t0, np.array(new, dtype=float)]))
    g = np.stack([np.interp(t, t0, g0[:, j]) for j in range(3)], axis=1)
    at = np.searchsorted(t, np.array(new, dtype=float))
    for kind, vals in fo.gain_points_start.items():
        if len(vals) != len(new):
            raise ConfigError(f"{loaded.where('analyses', 'filter_opt', 'gain_points_start', kind)}"
                              f": analyses.filter_opt.gain_points_start.{kind}: {len(vals)} "
                              f"values for {len(new)} gain_points_s")
        if kind == "integral" and sched.integral is None:
            raise ConfigError(f"{loaded.where('analyses', 'filter_opt', 'gain_points_start', kind)}"
                              ": analyses.filter_opt.gain_points_start.integral: the schedule "
                              "has no integral gain")
        g[at, GAIN_PARAMS.index(kind)] = vals
    return t, g


def design_space(loaded: LoadedConfig) -> DesignSpace:
    """The free parameters, bounds and initial filters, validated (exit 2 naming the key)."""
    cfg = loaded.config
    fo = cfg.analyses.filter_opt
    w = loaded.where
    v = cfg.vehicle
    assert v is not None
    init = fo.initial if fo.initial is not None else v.autopilot.filters
    ikey = (("analyses", "filter_opt", "initial") if fo.initial is not None else
            ("vehicle", "autopilot", "filters"))
    n = {"attitude": fo.n_sections, "rate": fo.n_sections + 1}
    secs: dict[str, list[Section]] = {}
    for which in ("attitude", "rate"):
        given = [Section(s.wn_rad_s, s.zeta_n, s.wd_rad_s, s.zeta_d)
                 for s in getattr(init, which)]
        if len(given) > n[which]:
            raise ConfigError(f"{w(*ikey, which)}: {'.'.join(ikey)}.{which}: "
                              f"{len(given)} sections, but analyses.filter_opt.n_sections = "
                              f"{fo.n_sections} gives {which} {n[which]}")
        secs[which] = given + [_UNIT] * (n[which] - len(given))
    every = [f"{which}.{i}.{p}" for which in ("attitude", "rate") for i in range(n[which])
             for p in PARAMS]
    sched = v.autopilot.gains
    gain_t, gains = merged_schedule(loaded)
    gain_names: list[str] = []
    if sched is not None:
        gain_names = [f"gains.{i}.{p}" for i in range(len(gain_t)) for p in GAIN_PARAMS
                      if p != "integral" or sched.integral is not None]
    filter_names = every
    every = filter_names + gain_names
    problems = []
    for k, name in enumerate(fo.bounds):
        lo_hi = fo.bounds[name]
        where = w("analyses", "filter_opt", "bounds", name)
        if name not in every:
            problems.append(f"{where}: analyses.filter_opt.bounds.{name}: no such parameter "
                            f"(N = {fo.n_sections}: {every[0]} .. {every[-1]})")
        elif len(lo_hi) != 2:
            problems.append(f"{where}: analyses.filter_opt.bounds.{name}: give [x_l, x_u]")
        elif lo_hi[0] > lo_hi[1]:
            problems.append(f"{where}: analyses.filter_opt.bounds.{name}: x_l = {lo_hi[0]} > "
                            f"x_u = {lo_hi[1]}")
        del k
    for key in ("frequency_bounds_rad_s", "zeta_n_bounds", "zeta_d_bounds"):
        lo_hi = getattr(fo, key)
        if lo_hi[0] > lo_hi[1]:
            problems.append(f"{w('analyses', 'filter_opt', key)}: analyses.filter_opt.{key}: "
                            f"x_l = {lo_hi[0]} > x_u = {lo_hi[1]}")
    free = list(fo.free if fo.free is not None else filter_names)
    gain_help = (" (no vehicle.autopilot.gains)" if sched is None else
                 f" (gains.0..{len(gain_t) - 1}, each "
                 + ", ".join(sorted({g.split('.')[2] for g in gain_names},
                                    key=GAIN_PARAMS.index)) + ")")
    for i, name in enumerate(free):
        if name not in every:
            problems.append(f"{w('analyses', 'filter_opt', 'free', i)}: analyses.filter_opt."
                            f"free[{i}]: '{name}' is not a filter parameter (N = "
                            f"{fo.n_sections}: attitude.0..{n['attitude'] - 1}, rate.0.."
                            f"{n['rate'] - 1}, each {', '.join(PARAMS)}) nor a schedule "
                            f"gain{gain_help}")
    if fo.free_gains:
        if sched is None:
            problems.append(f"{w('analyses', 'filter_opt', 'free_gains')}: analyses."
                            "filter_opt.free_gains: the vehicle has no vehicle.autopilot.gains")
        else:
            used = _used_points(loaded, [float(t) for t in gain_t])
            free += [g for g in gain_names if int(g.split(".")[1]) in used and g not in free]
    for i, case in enumerate(fo.check_cases):
        bad = [k for k in case if k not in DISPERSION_KEYS]
        if bad:
            problems.append(f"{w('analyses', 'filter_opt', 'check_cases', i)}: analyses."
                            f"filter_opt.check_cases[{i}]: unknown key(s) {bad}; known: "
                            f"{', '.join(DISPERSION_KEYS)}")
    free_g = [n for n in free if n.startswith("gains.")]
    new = [i for i, t in enumerate(gain_t) if t in fo.gain_points_s]
    if new and not any(int(n.split(".")[1]) in new for n in free_g):
        problems.append(f"{w('analyses', 'filter_opt', 'gain_points_s')}: analyses.filter_opt."
                        "gain_points_s: none of these points is free (free_gains, or "
                        f"'gains.{new[0]}.attitude' in free): they cannot change the result")
    for kind in fo.gain_bounds:
        if not any(n.endswith("." + kind) and n not in fo.bounds for n in free_g):
            problems.append(f"{w('analyses', 'filter_opt', 'gain_bounds', kind)}: analyses."
                            f"filter_opt.gain_bounds.{kind}: no free {kind} gain takes it")
    if problems:
        raise ConfigError(problems)
    lower = np.array([_bounds_for(x, fo, gains)[0] for x in free])
    upper = np.array([_bounds_for(x, fo, gains)[1] for x in free])
    space = DesignSpace(tuple(free), lower, upper, tuple(secs["attitude"]), tuple(secs["rate"]),
                        gains)
    x0 = space.encode(space.attitude, space.rate)
    for name, x, lo, hi in zip(free, x0, lower, upper, strict=True):
        if not lo <= x <= hi:
            which, idx, p = name.split(".")
            if which == "gains":
                tk = float(gain_t[int(idx)])
                if tk in fo.gain_points_s:
                    problems.append(f"{w('analyses', 'filter_opt', 'gain_points_s')}: the "
                                    f"{p} gain {x:g} the schedule gives the new point "
                                    f"{tk:g} s (gains.{idx}) is outside its bounds "
                                    f"[{lo:g}, {hi:g}] (analyses.filter_opt)")
                    continue
                k0 = (sched.time_s.index(tk) if sched is not None else int(idx))
                problems.append(f"{w('vehicle', 'autopilot', 'gains', p, k0)}: vehicle."
                                f"autopilot.gains.{p}[{k0}] = {x:g} is outside its bounds "
                                f"[{lo:g}, {hi:g}] (analyses.filter_opt)")
                continue
            loc = (w(*ikey, which, int(idx), p) if int(idx) < len(getattr(init, which))
                   else w("analyses", "filter_opt", "n_sections"))
            problems.append(f"{loc}: {'.'.join(ikey)}.{which}[{idx}].{p} = {x:g} is outside "
                            f"its bounds [{lo:g}, {hi:g}] (analyses.filter_opt)")
    if problems:
        raise ConfigError(problems)
    return space


def _used_points(loaded: LoadedConfig, times: list[float]) -> set[int]:
    """The gain-schedule points a design slice interpolates (every point if the slice
    times come from the ascent and are not known before it is flown)."""
    st = loaded.config.analyses.margins
    fo = loaded.config.analyses.filter_opt
    ts = fo.times_s if fo is not None and fo.times_s is not None else st.times_s
    if ts is None and st.flight_points is not None:
        ts = st.flight_points.time_s
    if ts is None:
        return set(range(len(times)))
    used = set()
    for i in range(len(times)):
        unit = np.zeros(len(times))
        unit[i] = 1.0
        if np.any(np.interp(ts, times, unit) > 0):
            used.add(i)
    return used


def _sweep(loaded: LoadedConfig) -> F:
    fo = loaded.config.analyses.filter_opt
    v = loaded.config.vehicle
    assert v is not None
    b = fo.bending_sweep_fraction
    if b is None:
        d = v.dispersions.get("bending_frequency")
        if d is None:
            b = 0.15
        else:
            b = vertex_half_width(d, loaded.config.analyses.margins.normal_vertex_sigmas)
    return np.linspace(-b, b, fo.bending_sweep_points) if fo.bending_sweep_points > 1 \
        else np.zeros(1)


def base_cases(loaded: LoadedConfig) -> list[tuple[str, dict[str, float]]]:
    """Nominal and the vertices of every dispersion but the bending frequency (swept on its
    own): margins' bounded vertex set without Monte Carlo cases."""
    v = require_vehicle(loaded.config, loaded.path, "filter-opt")
    st = loaded.config.analyses.margins
    others = v.model_copy(update={"dispersions": {k: d for k, d in v.dispersions.items()
                                                  if k != "bending_frequency"}})
    return M.design_cases(others, st.model_copy(update={"monte_carlo": 0}), loaded.where)


def design_case_values(loaded: LoadedConfig) -> list[dict[str, float]]:
    """Every design case's dispersion values per slice (:func:`base_cases` x the bending
    sweep), as :func:`build_problem` builds them."""
    out = []
    for _, vals in base_cases(loaded):
        for b in _sweep(loaded):
            vv = dict(vals)
            if b:
                vv["bending_frequency"] = float(b)
            out.append(vv)
    return out


def build_problem(loaded: LoadedConfig, conds: list[Conditions]) -> Problem:
    """Design cases: slices x (nominal and the vertices of every dispersion but the bending
    frequency) x the bending-frequency sweep; their open plants stacked."""
    cfg = loaded.config
    v = require_vehicle(cfg, loaded.path, "filter-opt")
    st, fo, w = cfg.analyses.margins, cfg.analyses.filter_opt, loaded.where
    space = design_space(loaded)
    pts = flight_points(cfg, conds, st.n_modes, st.element_length_m, st.slosh, w)
    aps = [replace(autopilot_at(cfg, fp, w), attitude_filter=space.attitude,
                   rate_filter=space.rate) for fp in pts]
    base = base_cases(loaded)
    length = M.vehicle_length(v)
    mode_names = [f"bending_{j + 1}" for j in range(st.n_modes)]
    tanks = v.upper_module.tanks if (v.upper_module is not None and st.slosh) else []
    mode_names += [f"slosh_{tk.name}" for tk in tanks]
    prob = assemble(space, pts, aps, base, _sweep(loaded), mode_names, st, fo, length)
    if v.autopilot.gains is not None:
        prob.gain_times = merged_schedule(loaded)[0]
    if prob.free_gains:
        fins = [fp.time for fp in pts if fp.phase == "fins"]
        for name in space.names:
            if name.startswith("gains."):
                i = int(name.split(".")[1])
                unit = np.zeros(len(prob.gain_times))
                unit[i] = 1.0
                if not fins or not np.any(np.interp(fins, prob.gain_times, unit) > 0):
                    raise ConfigError(f"{w('analyses', 'filter_opt')}: analyses.filter_opt: "
                                      f"'{name}' (t = {prob.gain_times[i]:g} s) is used by no "
                                      "fin-phase design slice: it cannot change the result")
    return prob


def assemble(space: DesignSpace, pts: list[FlightPoint], aps: list[Autopilot],
             base: list[tuple[str, dict[str, float]]], sweep: F, mode_names: list[str],
             st: MarginsSettings, fo: FilterOptSettings, length: float) -> Problem:
    """The design cases ``pts x base x sweep`` (bending-frequency fractions) as a problem."""
    cases, plants, mw, rng, mu, dsc, sl = [], [], [], [], [], [], []
    for k, (fp, ap) in enumerate(zip(pts, aps, strict=True)):
        for name, vals in base:
            for b in sweep:
                vv = dict(vals)
                if b:
                    vv["bending_frequency"] = float(b)
                tag = f"{name}/bending{b:+.3f}"
                fpd = disperse(fp, vv, length)
                modes = M.mode_frequencies(fpd)
                cases.append((k, tag, vv))
                plants.append(open_plant(fpd, st.drift))
                mw.append([modes.get(m, np.nan) for m in mode_names])
                rng.append(M.omega_range(fpd, ap, modes))
                mu.append(fpd.mu_alpha)
                dsc.append(1.0 + vv.get("delay", 0.0))
                sl.append(k)
    rng_a = np.array(rng)
    delays = np.array([p.delay for p in plants]) + max(
        ap.computation_delay + (0.5 / ap.sample_rate if ap.sample_rate else 0.0) for ap in aps)
    order = int(min(12, max(2, math.ceil(0.5 * float(np.max(rng_a[:, 1] * delays
                                                             * np.array(dsc)))) + 2)))
    stack = CaseStack(plants, np.array(sl, dtype=np.int64), np.array(dsc), np.array(mw),
                      rng_a, st.mode_band, order)
    return Problem(space, stack, pts, aps, cases, mode_names, np.array(mu), st, fo, length,
                   space.lower.copy(), space.upper.copy())


# ----------------------------------------------------------------------------- objective

@dataclass
class Score:
    """The scalarised objective of one design and what it is made of."""

    objective: float
    excess: F                  # (n_cases, n_req) normalised, <= 0: met
    req_names: list[str]
    worst: F                   # (n_req,) worst case per requirement
    n_unstable_cases: int
    phase_lag_deg: float       # C2, worst over the cases' crossovers and both filters
    gain_change_db: float
    c2_excess: float
    batch: BatchResult


def excess_table(prob: Problem, r: BatchResult) -> tuple[F, list[str]]:
    """Normalised requirement excess per case (> 0 missed, <= 0 met), the ``passes`` rule."""
    q = prob.st_m.requirements
    cap = prob.fo.surplus_cap
    nc = len(prob.cases)
    cols, names = [], []

    def at_least(x: F, lim: float, missing: F) -> F:
        e = (lim - x) / max(abs(lim), 1e-9)
        return np.where(np.isfinite(x), e, missing)

    ok, bad = np.full(nc, -cap), np.ones(nc)
    cols.append(at_least(r.aero_gain_margin, q.aero_gain_margin_db,
                         np.where(prob.mu_alpha <= 0, ok, bad)))
    cols.append(at_least(r.rigid_gain_margin, q.rigid_gain_margin_db, ok))
    cols.append(at_least(r.phase_margin, q.phase_margin_deg, bad))
    dname = M.delay_requirement(prob.st_m)
    cols.append(at_least(getattr(r, dname), q.delay_margin_s, ok))
    names += list(RIGID_REQS[:3]) + [dname]
    for j, m in enumerate(prob.mode_names):
        pk, pm = r.mode_peak_gain_db[:, j], r.mode_phase_margin_deg[:, j]
        eg = (pk - q.mode_peak_gain_db) / max(abs(q.mode_peak_gain_db), 1e-9)
        with np.errstate(invalid="ignore"):
            phase_ok = (pk > 0) & np.isfinite(pm)
        ep = np.where(phase_ok, (q.mode_phase_margin_deg - pm)
                      / max(abs(q.mode_phase_margin_deg), 1e-9), np.inf)
        cols.append(np.where(np.isfinite(pk), np.minimum(eg, ep), -cap))
        names.append(f"mode:{m}")
    return np.stack(cols, axis=1), names


#: the normalised shortfall of a requirement met where its margin does not exist (an
#: aerodynamically stable airframe's aero gain margin, an absent mode): a whole limit of
#: surplus, so it binds only when every other requirement is met by more
_MET_ABSENT = -1.0


def judged_margins(prob: Problem, aps: list[Autopilot]) -> tuple[BatchResult,
                                                                  list[M.LoopMargins]]:
    """Every design case judged as ``margins`` judges a case: the batched engine of
    ``analyses.stability.evaluation.evaluate_batch`` on the sampled loop where the flight
    computer samples (the continuous loop otherwise), rigid-body margins of the loop with its
    bending modes removed; one call per slice.  Returns the margins as a
    :class:`BatchResult` (the rigid-body crossover [rad/s], for C2) and per case the
    :class:`LoopMargins` the pass rule judges."""
    st = prob.st_m
    n = len(prob.cases)
    by_slice: dict[int, list[int]] = {}
    for c, (k, _, _) in enumerate(prob.cases):
        by_slice.setdefault(k, []).append(c)
    lm: list[M.LoopMargins | None] = [None] * n
    cols = {k: np.full(n, np.nan) for k in ("aero_gain_margin", "rigid_gain_margin",
                                             "phase_margin", "delay_margin",
                                             "rigid_delay_margin", "crossover_omega")}
    unstable = np.zeros(n, dtype=np.int64)
    nm = len(prob.mode_names)
    peaks, pms = np.full((n, nm), np.nan), np.full((n, nm), np.nan)
    dname = M.delay_requirement(st)
    for k, idx in by_slice.items():
        bs = evaluate_batch(prob.points[k], aps[k], [prob.cases[c][2] for c in idx],
                            prob.length, st, prob.mode_names, st.drift, st.discrete,
                            continuous=False, crossings=False)
        for c, ev in zip(idx, bs.evaluations, strict=True):
            m = ev.margins_at(float(prob.mu_alpha[c]), dname, st.discrete)
            lm[c] = m
            full = ev.discrete if (st.discrete and ev.discrete is not None) else ev.report
            rig = (ev.rigid_discrete if st.discrete and ev.rigid_discrete is not None
                   else ev.rigid) or full
            unstable[c] = 0 if m.stable else max(1, int(full.n_unstable_closed_loop))
            cols["aero_gain_margin"][c] = m.aero_gain_margin
            cols["rigid_gain_margin"][c] = m.rigid_gain_margin
            cols["phase_margin"][c] = m.phase_margin
            cols["delay_margin"][c] = full.delay_margin
            cols["rigid_delay_margin"][c] = rig.rigid_delay_margin
            cols["crossover_omega"][c] = rig.crossover_omega
            for j, mode in enumerate(prob.mode_names):
                peaks[c, j] = m.mode_peak_gain_db.get(mode, np.nan)
                pms[c, j] = m.mode_phase_margin_deg.get(mode, np.nan)
    r = BatchResult(unstable, cols["aero_gain_margin"], cols["rigid_gain_margin"],
                    cols["phase_margin"], cols["delay_margin"], cols["rigid_delay_margin"],
                    cols["crossover_omega"], peaks, pms)
    return r, [m for m in lm if m is not None]


def shortfall_table(prob: Problem, ms: list[M.LoopMargins]) -> tuple[F, list[str]]:
    """The normalised shortfall of every requirement (but ``stable``) per case, by the one
    pass rule (:meth:`Requirements.verdicts`): ``> 0`` exactly where the rule fails it.

    A margin's shortfall is ``(limit - margin) / |limit|``, a mode's ``(peak - limit) /
    |limit|`` (dB over dB), or, where the rule lets it be phase-stabilised (peak above 0 dB,
    a phase margin found), the smaller of that and ``(limit_pm - pm) / limit_pm``: each in
    units of its own limit, so 1 dB of gain margin or of mode peak weighs 1/6 (6 dB limits),
    1 deg of phase margin 1/30, 0.01 s of delay margin 1/10.  A margin the rule requires but
    that does not exist: 1 (the whole limit missing); met where it cannot exist: -1."""
    q = prob.st_m.requirements
    dname = M.delay_requirement(prob.st_m)
    names = list(RIGID_REQS[:3]) + [dname] + [f"mode:{m}" for m in prob.mode_names]
    e = np.empty((len(ms), len(names)))
    lims = (q.aero_gain_margin_db, q.rigid_gain_margin_db, q.phase_margin_deg,
            q.delay_margin_s)
    for c, m in enumerate(ms):
        vals = (m.aero_gain_margin, m.rigid_gain_margin, m.phase_margin, m.delay_margin)
        for j, (v, lim) in enumerate(zip(vals, lims, strict=True)):
            if np.isfinite(v):
                e[c, j] = (lim - v) / max(abs(lim), 1e-9)
            elif j == 0 and m.mu_alpha <= 0:
                e[c, j] = _MET_ABSENT
            else:
                e[c, j] = 1.0
        for j, mode in enumerate(prob.mode_names):
            pk = m.mode_peak_gain_db.get(mode, np.nan)
            pm = m.mode_phase_margin_deg.get(mode, np.nan)
            if not np.isfinite(pk):
                e[c, 4 + j] = _MET_ABSENT
                continue
            eg = (pk - q.mode_peak_gain_db) / max(abs(q.mode_peak_gain_db), 1e-9)
            if eg > 0 and pk > 0 and np.isfinite(pm):
                eg = min(eg, (q.mode_phase_margin_deg - pm)
                         / max(abs(q.mode_phase_margin_deg), 1e-9))
            e[c, 4 + j] = eg
    return e, names


def score(prob: Problem, x: F, rigid_weight: float = 0.5) -> Score:
    """Objective of design ``x``: stability (O1, hard), the requirements (O2, O3) and C2.

    ``analyses.filter_opt.objective`` ``weighted_sum``: the requirements' worst-case excess
    over every design case on the batched continuous loop, by a weighted sum;
    ``closest``: the worst normalised shortfall over every design case and requirement,
    judged as ``margins`` judges a case (:func:`judged_margins`, :func:`shortfall_table`).
    ``rigid_weight`` moves the weight between the rigid-body requirements (x 2 w) and the
    modes (x 2 (1 - w))."""
    fo = prob.fo
    wt = fo.weights
    aps = prob.autopilots_for(x)
    if fo.objective == "closest":
        r, ms = judged_margins(prob, aps)
        e, names = shortfall_table(prob, ms)
        worst = e.max(axis=0)
        fac = np.array([2 * rigid_weight if n in RIGID_REQS else 2 * (1 - rigid_weight)
                        for n in names])
        j = float(np.max(fac * worst))
    else:
        r = prob.stack.evaluate(aps)
        e, names = excess_table(prob, r)
        worst = e.max(axis=0)      # an unstable case's margins still guide the search
        per = np.array([getattr(wt, _WEIGHT_OF.get(n, n)) * 2 * rigid_weight
                        if n in RIGID_REQS else wt.modes * 2 * (1 - rigid_weight)
                        for n in names])
        j = float(np.sum(per * (wt.violation * np.maximum(worst, 0.0)
                                + np.maximum(worst, -fo.surplus_cap))))
    unstable = r.n_unstable > 0
    n_bad = int(unstable.sum())
    if n_bad:
        j += wt.stability * (1.0 + n_bad / len(unstable))
    att, rate = prob.space.decode(x)
    wc = r.crossover_omega[np.isfinite(r.crossover_omega)]
    lag = gain = 0.0
    if wc.size:
        for f_ in (att, rate):
            lg, gd = rigid_effect(f_, wc)
            lag, gain = max(lag, float(lg.max())), max(gain, float(np.abs(gd).max()))
    c2 = (max(0.0, lag - fo.max_phase_lag_deg) / max(fo.max_phase_lag_deg, 1e-6)
          + max(0.0, gain - fo.max_gain_change_db) / max(fo.max_gain_change_db, 1e-6))
    j += wt.rigid_effect * c2
    return Score(j, e, names, worst, n_bad, lag, gain, c2, r)


def binding(prob: Problem, s: Score) -> dict[str, Any]:
    """Where a scored design is farthest from meeting a requirement: the requirement, the
    design case and its slice time [s], the normalised shortfall [1] and the shortfall in the
    requirement's own units (the limit's units: dB, degree or s)."""
    c, j = np.unravel_index(int(np.argmax(s.excess)), s.excess.shape)
    k, tag, _ = prob.cases[int(c)]
    name = s.req_names[int(j)]
    q = prob.st_m.requirements
    lim = {"aero_gain_margin": q.aero_gain_margin_db, "rigid_gain_margin":
           q.rigid_gain_margin_db, "phase_margin": q.phase_margin_deg}.get(
        name, q.delay_margin_s if name.endswith("delay_margin") else q.mode_peak_gain_db)
    units = ("dB" if name.endswith("gain_margin") or name.startswith("mode:") else
             "degree" if name == "phase_margin" else "s")
    e = float(s.excess[c, j])
    return {"requirement": name, "time_s": float(prob.points[k].time), "case": tag,
            "shortfall": e, "shortfall_units": e * abs(lim), "units": units,
            "unstable_cases": int(s.n_unstable_cases)}


def binding_line(prob: Problem, s: Score, tag: str) -> str:
    """:func:`binding` as one summary line."""
    b = binding(prob, s)
    return (f"  closest {tag}: worst normalised shortfall {b['shortfall']:+.4f} ({b['requirement']}"
            f", {b['shortfall_units']:+.4g} {b['units']} short of its limit) at t = "
            f"{b['time_s']:g} s, {b['case']}; {b['unstable_cases']} of {len(prob.cases)} "
            "design cases unstable")


# ----------------------------------------------------------------------------- optimiser

@dataclass
class Candidate:
    """One design the optimiser scored, in evaluation order."""

    evaluation: int            # 1-based
    stage: str                 # "initial", "differential_evolution", "slsqp"
    objective: float           # inf: the evaluation could not score it
    feasible: bool             # every requirement and C2 met on every design case
    elapsed_s: float           # wall time since optimise() began [s] (not written)
    x: F = field(default_factory=lambda: np.zeros(0))    # the design (SI per x_names)


@dataclass
class Optimum:
    x: F
    score: Score
    history: list[tuple[str, int, float]]        # (stage, evaluations so far, best objective)
    evaluations: int
    de_message: str
    polish_message: str
    candidates: list[Candidate] = field(default_factory=list)

    @property
    def first_feasible(self) -> Candidate | None:
        """The first candidate meeting every requirement and C2 (None: none did)."""
        return next((c for c in self.candidates if c.feasible), None)


def optimise(prob: Problem, x0: F, progress: Progress | None = None,
             rigid_weight: float = 0.5, global_stage: bool = True,
             maxiter: int | None = None, polish_maxiter: int | None = None) -> Optimum:
    """Differential evolution over the bounds (scaled to [0, 1], seeded, the initial design
    in the first population), then an SLSQP polish with C2 as inequality constraints at the
    design cases' crossovers.  The design returned is the best candidate evaluated, feasible
    before infeasible (a design meeting every requirement and C2 is never traded for a lower
    objective that misses one; Deb's feasibility rule), then by the objective."""
    fo = prob.fo
    lo, span = prob.lo, np.maximum(prob.hi - prob.lo, 1e-300)
    cache: dict[bytes, Score] = {}
    best = [math.inf, np.asarray(x0, dtype=float)]
    best_score: list[Score | None] = [None]     # the candidate behind best (None: none yet)
    count = [0]
    history: list[tuple[str, int, float]] = []
    candidates: list[Candidate] = []
    stage = ["initial"]
    t_start = time.perf_counter()

    u0 = np.clip((np.asarray(x0, dtype=float) - lo) / span, 0.0, 1.0)
    # the start design as given, not lo + u0 span (a last-bit round trip): a run that keeps
    # it (a warm start from a design meeting every requirement) returns it bit for bit
    exact_x = {u0.tobytes(): np.asarray(x0, dtype=float)}

    def sc(u: F) -> Score:
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        key = u.tobytes()
        if key not in cache:
            x = exact_x.get(key, lo + u * span)
            try:
                s = score(prob, x, rigid_weight)
            except (MarginsError, ArithmeticError, np.linalg.LinAlgError, ValueError):
                s = None  # type: ignore[assignment]
            count[0] += 1
            candidates.append(Candidate(count[0], stage[0], math.inf if s is None
                                        else float(s.objective),
                                        s is not None and feasible(s),
                                        time.perf_counter() - t_start, np.array(x)))
            if s is None:
                return Score(1e6, np.zeros((0, 0)), [], np.zeros(0), 0, 0, 0, 0,
                             None)  # type: ignore[arg-type]
            cache[key] = s
            b = best_score[0]
            if (not feasible(s), s.objective) < (b is None or not feasible(b), best[0]):
                best[0], best[1], best_score[0] = s.objective, x, s
        return cache[key]

    def f(u: F) -> float:
        return sc(u).objective

    f(u0)
    history.append(("initial", count[0], best[0]))
    n_de = fo.maxiter if maxiter is None else maxiter
    n_pol = fo.polish_maxiter if polish_maxiter is None else polish_maxiter
    total = (n_de if global_stage else 0) + n_pol
    de_msg = "skipped"
    if global_stage and n_de > 0 and len(u0):
        stage[0] = "differential_evolution"
        gen = [0]

        def cb(intermediate_result: Any) -> bool:
            gen[0] += 1
            history.append(("differential_evolution", count[0], best[0]))
            if progress:
                progress(gen[0], total, f"filter-opt: generation {gen[0]}, best objective "
                         f"{best[0]:.4g}")
            b = best_score[0]
            return bool(fo.stop_when_feasible and b is not None and feasible(b))

        de = differential_evolution(f, [(0.0, 1.0)] * len(u0), maxiter=n_de,
                                    popsize=fo.popsize, tol=fo.tol, rng=fo.seed,
                                    polish=False, init="latinhypercube", x0=u0, callback=cb,
                                    updating="deferred")
        de_msg = str(de.message)
    u_best = np.clip((best[1] - lo) / span, 0.0, 1.0)
    pol_msg = "skipped"
    if n_pol > 0 and len(u0):
        stage[0] = "slsqp"
        s0 = sc(u_best)
        wc = s0.batch.crossover_omega
        wc = wc[np.isfinite(wc)]

        def c2(u: F) -> F:
            att, rate = prob.space.decode(lo + np.clip(u, 0, 1) * span)
            out = []
            for f_ in (att, rate):
                lg, gd = rigid_effect(f_, wc)
                out += [fo.max_phase_lag_deg - lg, fo.max_gain_change_db - np.abs(gd)]
            return np.concatenate(out) if wc.size else np.zeros(1)

        it = [0]

        def cbp(xk: F) -> None:
            it[0] += 1
            history.append(("slsqp", count[0], best[0]))
            if progress:
                progress((n_de if global_stage else 0) + it[0], total,
                         f"filter-opt: polish {it[0]}, best objective {best[0]:.4g}")

        pol = minimize(f, u_best, method="SLSQP", bounds=[(0.0, 1.0)] * len(u0),
                       constraints=[{"type": "ineq", "fun": c2}], callback=cbp,
                       options={"maxiter": n_pol, "eps": 1e-4, "ftol": 1e-6})
        pol_msg = str(pol.message)
    history.append(("final", count[0], best[0]))
    x_best = np.asarray(best[1], dtype=float)
    return Optimum(x_best, sc((x_best - lo) / span), history, count[0], de_msg, pol_msg,
                   candidates)


# ----------------------------------------------------------------------------- the analysis

@dataclass
class FilterOptResult:
    problem: Problem
    x0: F
    optimum: Optimum
    initial: Score
    before: M.MarginsResult
    after: M.MarginsResult
    attitude: tuple[Section, ...]
    rate: tuple[Section, ...]
    exact: list[Any]                          # per design case: MarginReport (final design)
    exact_pass: NDArray[np.bool_]             # (n_cases, n_req)
    checks: list[tuple[str, dict[str, float], NDArray[np.bool_]]]   # (name, values, pass)
    pareto: list[dict[str, Any]]
    misses: list[str]
    nichols: dict[str, tuple[str, F, NDArray[np.complex128]]]
    source: str
    gains: dict[str, list[float]] | None = None     # the designed schedule (free gains)
    front: ParetoFront | None = None                # NSGA-II (analyses.filter_opt.pareto)


def with_design(loaded: LoadedConfig, att: tuple[Section, ...], rate: tuple[Section, ...],
                  gains: dict[str, list[float]] | None = None) -> LoadedConfig:
    """The config with the designed filters (and gain schedule, if free)."""
    cfg = loaded.config
    v = cfg.vehicle
    assert v is not None
    filt = v.autopilot.filters.model_validate(filters_dict(att, rate))
    upd: dict[str, Any] = {"filters": filt}
    if gains is not None:
        assert v.autopilot.gains is not None
        upd["gains"] = v.autopilot.gains.model_validate(gains)
    ap = v.autopilot.model_copy(update=upd)
    return replace(loaded, config=cfg.model_copy(update={"vehicle": v.model_copy(
        update={"autopilot": ap})}))


def filters_dict(att: tuple[Section, ...], rate: tuple[Section, ...]) -> dict[str, Any]:
    def one(s: Section) -> dict[str, float]:
        return {"wn_rad_s": float(s.wn), "zeta_n": float(s.zeta_n), "wd_rad_s": float(s.wd),
                "zeta_d": float(s.zeta_d)}
    return {"attitude": [one(s) for s in att], "rate": [one(s) for s in rate]}


def gains_dict(prob: Problem, x: F) -> dict[str, list[float]] | None:
    """The gain schedule of design ``x`` in ``vehicle.autopilot.gains`` form (None: the gains
    are not free)."""
    if not prob.free_gains:
        return None
    g = prob.schedule_for(x)
    d = {"time_s": [float(t) for t in prob.gain_times],
         "attitude": [float(a) for a in g[:, 0]], "rate": [float(a) for a in g[:, 1]]}
    if any(n.endswith(".integral") for n in prob.space.names) or np.any(g[:, 2]):
        d["integral"] = [float(a) for a in g[:, 2]]
    return d


def gains_yaml(gains: dict[str, list[float]], header: str) -> str:
    flow = yaml.safe_dump(gains, default_flow_style=True, width=10_000).strip()
    lines = [f"# {h}" for h in header.splitlines()]
    lines += ["# include it as  vehicle.autopilot.gains: gains.yaml  or pass",
              f"#   --set 'vehicle.autopilot.gains={flow}'"]
    return "\n".join(lines) + "\n" + yaml.safe_dump(gains, sort_keys=False,
                                                     default_flow_style=None)


def filters_yaml(att: tuple[Section, ...], rate: tuple[Section, ...], header: str) -> str:
    d = filters_dict(att, rate)
    flow = yaml.safe_dump(d, default_flow_style=True, width=10_000).strip()
    lines = [f"# {h}" for h in header.splitlines()]
    lines += ["# include it as  vehicle.autopilot.filters: filters.yaml  or pass",
              f"#   --set 'vehicle.autopilot.filters={flow}'"]
    return "\n".join(lines) + "\n" + yaml.safe_dump(d, sort_keys=False)


def pareto_metrics(s: Score) -> dict[str, float]:
    rig = [i for i, n in enumerate(s.req_names) if n in RIGID_REQS]
    mod = [i for i, n in enumerate(s.req_names) if n not in RIGID_REQS]
    bend = [i for i, n in enumerate(s.req_names) if n.startswith("mode:bending")]
    pk = s.batch.mode_peak_gain_db
    nb = len(bend)
    return {"rigid_excess": float(np.max(s.worst[rig])),
            "mode_excess": float(np.max(s.worst[mod])) if mod else math.nan,
            "worst_phase_margin_deg": float(np.nanmin(s.batch.phase_margin)) if np.isfinite(
                s.batch.phase_margin).any() else math.nan,
            "worst_bending_peak_db": float(np.nanmax(pk[:, :nb])) if nb and np.isfinite(
                pk[:, :nb]).any() else math.nan,
            "feasible": float(feasible(s))}


def pareto_objectives(s: Score, names: list[str]) -> F:
    """The minimised objectives of :mod:`.pareto` for a scored design."""
    b = s.batch
    out = []
    for n in names:
        if n == "rigid_phase_margin":
            pm = np.nan_to_num(b.phase_margin, nan=0.0)
            out.append(-float(np.min(pm)) if pm.size else 0.0)
        elif n == "bending_attenuation":
            bend = [i for i, r in enumerate(s.req_names) if r.startswith("mode:bending")]
            pk = b.mode_peak_gain_db[:, :len(bend)]
            out.append(float(np.nanmax(pk)) if np.isfinite(pk).any() else -100.0)
        else:
            out.append(float(s.phase_lag_deg))
    return np.array(out)


def pareto_front(prob: Problem, names: list[str], pop_size: int, n_gen: int,
                 seed: int) -> ParetoFront:
    """The NSGA-II front of ``names`` over the problem's design variables (its bounds), each
    candidate scored by :func:`score`; a candidate the evaluation cannot score gets 1e6."""
    def fun(x: F) -> F:
        try:
            return pareto_objectives(score(prob, x), names)
        except (MarginsError, ArithmeticError, np.linalg.LinAlgError, ValueError):
            return np.full(len(names), 1e6)
    return nsga2_front(fun, prob.space.lower, prob.space.upper, len(names), pop_size, n_gen,
                       seed, list(names))


def shared_slices(design_s: list[float], verify_s: list[float],
                  tol_s: float = 1e-3) -> list[float]:
    """The design slices [s] within ``tol_s`` [s] of a verification slice [s] (the flight
    conditions at two times 1 ms apart differ by about 1e-3 of their change over a second:
    the same vehicle to the accuracy the slices are given in)."""
    v = np.asarray(verify_s, dtype=float)
    return [float(t) for t in design_s if v.size and np.min(np.abs(v - t)) <= tol_s]


def feasible(s: Score) -> bool:
    """Every design case closed-loop stable, every requirement met, C2 met."""
    return bool(s.batch is not None and s.worst.size > 0 and s.n_unstable_cases == 0
                and np.all(s.worst <= 0) and s.c2_excess <= 0)


def compute(loaded: LoadedConfig, progress: Progress | None = None,
            trajectory: Path | None = None) -> FilterOptResult:
    """``trajectory``: the flight points from that trajectory results file (as ``margins
    --trajectory``) instead of flying the ascent again."""
    cfg = loaded.config
    v = require_vehicle(cfg, loaded.path, "filter-opt")
    check(loaded)                                # bad input before any flight is flown
    fo = cfg.analyses.filter_opt
    own = fo is not None and fo.times_s is not None
    st = cfg.analyses.margins
    # as margins.conditions_for takes them, from one source (the ascent flown once): the
    # design slices, and below the verdict's slices to keep them apart
    key = ("analyses", "filter_opt" if own else "margins", "times_s")
    ts = fo.times_s if own else st.times_s
    if trajectory is not None or st.flight_points is None:
        check_times(loaded, ts, *key)
    src = conditions_source(loaded, trajectory, st.flight_points, progress=progress)
    if ts is None and isinstance(src, TableSource):
        conds = src.rows()
    else:
        conds = src.at(ts if ts is not None else
                       src.fin_phase(loaded, st.slice_spacing_s, st.start_speed_m_s),
                       f"{loaded.where(*key)}: {'.'.join(key)}")
    source = src.description
    prob = build_problem(loaded, conds)
    if prob.free_gains and (own or fo.gain_points_s):
        # the verdict's slices: margins' own (its times_s, its table, or the fin-phase grid
        # of the same ascent); a gain design judged on them would be its own verdict
        grid = (list(st.times_s) if st.times_s is not None else
                [c.time for c in src.rows()] if isinstance(src, TableSource) else
                src.fin_phase(loaded, st.slice_spacing_s, st.start_speed_m_s))
        shared = shared_slices([c.time for c in conds], grid)
        if shared:
            raise ConfigError(f"{loaded.where('analyses', 'filter_opt', 'times_s')}: analyses."
                              f"filter_opt.times_s: {', '.join(f'{t:g}' for t in shared)} s "
                              f"{'also' if own else '(margins slices, no times_s given)'} a "
                              "margins slice (the verdict's): a gain design with its own "
                              "slices or new schedule points is designed off the verdict's "
                              "slices (offset them, e.g. by half of analyses.margins."
                              "slice_spacing_s)")
    x0 = prob.space.encode(prob.space.attitude, prob.space.rate)
    initial = score(prob, x0)
    opt = optimise(prob, x0, progress)
    att, rate = prob.space.decode(opt.x)
    # before: the start design (analyses.filter_opt.initial, or the vehicle's filters)
    att0, rate0 = prob.space.decode(x0)
    before = M.compute_margins(with_design(loaded, att0, rate0, gains_dict(prob, x0)),
                               conditions=(conds, source))
    gains = gains_dict(prob, opt.x)
    if (att, rate, gains) == (att0, rate0, gains_dict(prob, x0)):
        after = before                 # the design kept the start: the same margins
    else:
        after = M.compute_margins(with_design(loaded, att, rate, gains),
                                  conditions=(conds, source))
    st = cfg.analyses.margins
    # every design case of the final design judged as margins judges its cases
    aps = prob.autopilots_for(opt.x)
    exact, exact_pass = [], []
    judged: list[M.LoopMargins] = []
    # the design cases, then every slice of each check case (M.evaluate_all: in
    # $LVDYN_MARGINS_WORKERS processes if set)
    # judged as margins judges: the sampled loop (st.discrete), the rigid-body margins of the
    # bending-truncated loop, the one pass rule (M.Requirements.judge)
    reqs = M.requirement_table(st, prob.mode_names)
    # on the batched engines, as margins judges its cases (one call per slice: the design
    # cases of that slice, then each check case)
    checks_vals = [dict(vals) for vals in cfg.analyses.filter_opt.check_cases]
    by_slice: dict[int, list[int]] = {}
    for c, (k, _, _) in enumerate(prob.cases):
        by_slice.setdefault(k, []).append(c)
    case_ev: dict[int, M.Evaluation] = {}
    check_ev: dict[tuple[int, int], M.Evaluation] = {}
    for k, fp in enumerate(prob.points):
        idx = by_slice.get(k, [])
        vals = [prob.cases[c][2] for c in idx] + checks_vals
        if not vals:
            continue
        try:
            bs = evaluate_batch(fp, aps[k], vals, prob.length, st, prob.mode_names,
                                st.drift, st.discrete)
        except (ArithmeticError, np.linalg.LinAlgError, ValueError) as exc:
            raise AnalysisError(f"filter-opt: final design at t = {fp.time:g} s (batched "
                                f"engine): {exc}") from None
        for j, c in enumerate(idx):
            case_ev[c] = bs.evaluations[j]
        for j in range(len(checks_vals)):
            check_ev[(j, k)] = bs.evaluations[len(idx) + j]
    for c, (k, _name, vals) in enumerate(prob.cases):
        ev = case_ev[c]
        exact.append(ev.report)
        fpd = disperse(prob.points[k], vals, prob.length)
        judged.append(ev.margins(fpd, st))
        exact_pass.append(reqs.judge(judged[-1]))
    ep = np.array(exact_pass, dtype=bool)
    checks = []
    for j, vals in enumerate(checks_vals):
        rows = [check_ev[(j, k)].judged(disperse(fp, vals, prob.length), st, reqs)
                for k, fp in enumerate(prob.points)]
        checks.append((", ".join(f"{key}={x:+g}" for key, x in vals.items()), vals,
                       np.array(rows, dtype=bool)))
    # Pareto: the weighted-sum sweep, each point polished from the chosen design
    pareto = []
    for lam in cfg.analyses.filter_opt.pareto_weights:
        o = optimise(prob, opt.x, None, rigid_weight=float(lam), global_stage=False)
        s = score(prob, o.x)            # the metrics at the common (0.5) weighting
        pareto.append({"weight": float(lam), "x": o.x, **pareto_metrics(s)})
    pset = cfg.analyses.filter_opt.pareto
    front = (pareto_front(prob, list(pset.objectives), pset.pop_size, pset.n_gen,
                          cfg.analyses.filter_opt.seed) if pset is not None else None)
    misses = _misses(prob, opt, after, ep, judged)
    nichols = {}
    for tag, sco, ap_list in (("before", initial, prob.autopilots),
                              ("after", opt.score, aps)):
        e = np.where(sco.batch.n_unstable[:, None] > 0, np.inf, sco.excess)
        c = int(np.argmax(np.max(e, axis=1)))
        k, name, vals = prob.cases[c]
        ev = M.evaluate(prob.points[k], ap_list[k], vals, prob.length, st, st.drift, False)
        omega = np.geomspace(0.3, 300.0, 2500)
        nichols[tag] = (f"t = {prob.points[k].time:g} s, {name}", omega,
                        ev.loop.response(omega))
    del v
    return FilterOptResult(prob, x0, opt, initial, before, after, att, rate, exact, ep, checks,
                           pareto, misses, nichols, source, gains, front)


def _misses(prob: Problem, opt: Optimum, after: M.MarginsResult, ep: NDArray[np.bool_],
            exact: list[Any]) -> list[str]:
    """Each requirement the final design misses: where, and by how much (exact margins)."""
    out = []
    reqs = M.requirement_table(prob.st_m, prob.mode_names)
    for j, (name, lim, units) in enumerate(reqs):
        bad = np.nonzero(~ep[:, j])[0]
        if bad.size:
            k, tag, _ = prob.cases[bad[0]]
            worst = _worst_value(name, [_value(exact[c], name) for c in bad])
            out.append(f"{name} (limit {lim:g} {units}): missed in {bad.size} of "
                       f"{len(prob.cases)} design cases, worst {worst}; first at t = "
                       f"{prob.points[k].time:g} s, {tag}")
    s = opt.score
    fo = prob.fo
    if s.phase_lag_deg > fo.max_phase_lag_deg + 1e-9:
        out.append(f"C2 phase lag {s.phase_lag_deg:.2f} deg at a rigid crossover (limit "
                   f"{fo.max_phase_lag_deg:g} deg)")
    if s.gain_change_db > fo.max_gain_change_db + 1e-9:
        out.append(f"C2 gain change {s.gain_change_db:.2f} dB at a rigid crossover (limit "
                   f"{fo.max_gain_change_db:g} dB)")
    nfail = int((~after.passed.all(axis=2)).sum())
    if nfail:
        out.append(f"margins cases: {nfail} of {after.passed.shape[0] * after.passed.shape[1]}"
                   " slice-cases miss a requirement (margins_after/pass)")
    return out


def _value(rep: Any, name: str) -> float:
    if isinstance(rep, M.LoopMargins) and name.endswith("delay_margin"):
        return float(rep.delay_margin)        # the margin the delay requirement judges
    if name == "stable":
        return float(rep.stable)
    if name.startswith("mode:"):
        m = name[5:]
        return float(rep.mode_peak_gain_db.get(m, math.nan))
    return float(getattr(rep, name))


def _worst_value(name: str, vals: list[float]) -> str:
    v = np.array(vals, dtype=float)
    if not np.isfinite(v).any():
        return "n/a (margin absent)"
    if name == "stable":
        return "closed loop unstable"
    if name.startswith("mode:"):
        return f"peak {np.nanmax(v):.2f} dB"
    return f"{np.nanmin(v):.3g}"


def infeasible(result: AnalysisResult) -> list[str]:
    """The requirements the optimised design still misses (empty: it meets every one)."""
    return list(result.payload.misses)


def check(loaded: LoadedConfig) -> None:
    """Before computing (``lvdyn validate`` runs it too): the design space and the design
    slices' times inside the solid ascent (:func:`launcher_cli.model.conditions.check_times`)."""
    design_space(loaded)
    fo = loaded.config.analyses.filter_opt
    if fo is not None and loaded.config.analyses.margins.flight_points is None:
        check_times(loaded, fo.times_s, "analyses", "filter_opt", "times_s")


def run(loaded: LoadedConfig, progress: Progress | None = None,
        trajectory: Path | None = None) -> AnalysisResult:
    res = compute(loaded, progress, trajectory)
    out = AnalysisResult("filter-opt", payload=res)
    _write(res, out, loaded)
    return out


def _write(res: FilterOptResult, out: AnalysisResult, loaded: LoadedConfig) -> None:
    g = "/filter-opt"
    prob, opt = res.problem, res.optimum
    out.add(f"{g}/x", opt.x, "1", "free parameters (SI: rad s-1, 1, s or rad rad-1, see names)")
    out.add(f"{g}/x_initial", res.x0, "1", "initial design")
    out.add(f"{g}/x_names", list(prob.space.names), "1", "free parameter")
    out.add(f"{g}/x_lower", prob.space.lower, "1", "lower bounds x_l")
    out.add(f"{g}/x_upper", prob.space.upper, "1", "upper bounds x_u")
    for which, secs in (("attitude", res.attitude), ("rate", res.rate)):
        z, p = roots(secs)
        out.add(f"{g}/{which}/zeros", z, "rad s-1", f"zeros of F_{which}")
        out.add(f"{g}/{which}/poles", p, "rad s-1", f"poles of F_{which}")
        out.add(f"{g}/{which}/sections", np.array([[s.wn, s.zeta_n, s.wd, s.zeta_d]
                                                    for s in secs]).reshape(-1, 4), "1",
                "Eq. 20 sections (wn [rad s-1], zeta_n, wd [rad s-1], zeta_d)")
        omega = np.geomspace(0.1, 1000.0, 800)
        for tag, ss in (("before", prob.space.attitude if which == "attitude"
                         else prob.space.rate), ("after", secs)):
            from launcher_cli.physics.pitch_loop import sections_response
            r = sections_response(ss, omega)
            out.add(f"{g}/{which}/bode_{tag}/omega", omega, "rad s-1", "frequency")
            out.add(f"{g}/{which}/bode_{tag}/gain_db", 20 * np.log10(np.abs(r)), "dB",
                    f"|F_{which}| {tag}")
            out.add(f"{g}/{which}/bode_{tag}/phase_deg", np.degrees(np.unwrap(np.angle(r))),
                    "degree", f"arg F_{which} {tag}")
    _write_sections(designed_sections(res), out, f"{g}/sections")
    cand = opt.candidates
    hc = f"{g}/history/candidates"
    out.add(f"{hc}/evaluation", np.array([c.evaluation for c in cand], dtype=np.int64), "1",
            "objective evaluation (1-based, in order)")
    out.add(f"{hc}/objective", np.array([c.objective for c in cand]), "1",
            "objective of the candidate (inf: not scorable)")
    out.add(f"{hc}/feasible", np.array([c.feasible for c in cand], dtype=bool), "1",
            "every requirement and C2 met on every design case (batched evaluation)")
    out.add(f"{hc}/stage", [c.stage for c in cand], "1", "optimiser stage")
    out.add(f"{hc}/x", np.array([c.x for c in cand]).reshape(len(cand), len(prob.space.names)),
            "1", "design of each candidate (SI per x_names)")
    ff = opt.first_feasible
    out.attributes[hc] = {"first_feasible_evaluation": ff.evaluation if ff else 0}
    hist = opt.history
    out.add(f"{g}/history/objective", np.array([h[2] for h in hist]), "1",
            "best objective so far")
    out.add(f"{g}/history/evaluations", np.array([h[1] for h in hist], dtype=np.int64), "1",
            "objective evaluations so far")
    out.add(f"{g}/history/stage", [h[0] for h in hist], "1", "optimiser stage")
    M.write_margins(res.before, out, f"{g}/margins_before")
    M.write_margins(res.after, out, f"{g}/margins_after")
    # design cases (slices x vertices x bending sweep): batch before/after, exact after
    dc = f"{g}/design_cases"
    out.add(f"{dc}/slice", np.array([c[0] for c in prob.cases], dtype=np.int64), "1",
            "flight slice index (margins_* time)")
    out.add(f"{dc}/case_names", [c[1] for c in prob.cases], "1", "design case")
    out.add(f"{dc}/requirement_names", res.initial.req_names, "1", "requirement")
    for tag, s in (("before", res.initial), ("after", opt.score)):
        out.add(f"{dc}/excess_{tag}", s.excess, "1",
                "normalised requirement excess (> 0 missed), batched evaluation")
        out.add(f"{dc}/stable_{tag}", s.batch.n_unstable == 0, "1",
                "closed loop stable (eigenvalues, Pade of the delay)")
        out.add(f"{dc}/crossover_frequency_{tag}", s.batch.crossover_omega, "rad s-1",
                "rigid-body crossover")
        out.add(f"{dc}/phase_margin_{tag}", s.batch.phase_margin, "degree",
                "rigid-body phase margin (batched)")
        out.add(f"{dc}/mode_peak_gain_{tag}", s.batch.mode_peak_gain_db, "dB",
                "peak |L| near each mode (batched)")
    ex = res.exact
    for name, (units, ln) in M.MARGIN_NAMES.items():
        out.add(f"{dc}/exact_after/{name}", np.array([getattr(r, name) for r in ex]), units,
                "final design, judged as margins judges a case: " + ln)
    out.add(f"{dc}/exact_after/stable", np.array([r.stable for r in ex]), "1",
            "closed loop stable (poles, cross-checked by the Nyquist count)")
    out.add(f"{dc}/exact_after/crossover_frequency", np.array([r.crossover_omega for r in ex]),
            "rad s-1", "rigid-body crossover")
    out.add(f"{dc}/exact_after/mode_peak_gain", np.array(
        [[r.mode_peak_gain_db.get(m, np.nan) for m in prob.mode_names] for r in ex]), "dB",
        "peak |L| near each mode")
    out.add(f"{dc}/exact_after/pass", res.exact_pass, "1", "requirement met (margins rule)")
    out.add(f"{dc}/mode_names", prob.mode_names, "1", "bending and slosh modes")
    # check cases
    if res.checks:
        out.add(f"{g}/check_cases/names", [c[0] for c in res.checks], "1", "check case")
        out.add(f"{g}/check_cases/pass", np.array([c[2] for c in res.checks]), "1",
                "requirement met (n_check, n_t, n_req)")
    # Pareto sweep
    if res.pareto:
        pg = f"{g}/pareto"
        for k, units, ln in (("weight", "1", "weight on the rigid-body requirements"),
                             ("rigid_excess", "1", "worst normalised rigid-body excess"),
                             ("mode_excess", "1", "worst normalised mode excess"),
                             ("worst_phase_margin_deg", "degree", "worst rigid phase margin"),
                             ("worst_bending_peak_db", "dB", "worst bending peak |L|"),
                             ("feasible", "1", "every requirement and C2 met")):
            out.add(f"{pg}/{k}", np.array([p[k] for p in res.pareto]), units, ln)
        out.add(f"{pg}/x", np.array([p["x"] for p in res.pareto]), "1", "design of each point")
        chosen = pareto_metrics(opt.score)
        for k in ("rigid_excess", "mode_excess", "worst_phase_margin_deg",
                  "worst_bending_peak_db"):
            out.attributes.setdefault(pg, {})[f"chosen_{k}"] = chosen[k]
    if res.front is not None:
        fg = f"{g}/pareto_front"
        out.add(f"{fg}/objective_names", res.front.names, "1", "minimised objectives")
        out.add(f"{fg}/objective_units", [OBJECTIVES[n][0] for n in res.front.names], "1",
                "units of each objective")
        out.add(f"{fg}/f", res.front.f, "1", "objectives of each front point (units per "
                "objective_units)")
        out.add(f"{fg}/x", res.front.x, "1", "design of each front point (SI per x_names)")
        out.attributes[fg] = {"method": "pymoo NSGA-II", "evaluations":
                              res.front.n_evaluations}
    for tag, (label, omega, resp) in res.nichols.items():
        ng = f"{g}/nichols/{tag}"
        out.add(f"{ng}/omega", omega, "rad s-1", "frequency")
        out.add(f"{ng}/gain_db", 20 * np.log10(np.abs(resp)), "dB", f"|L| worst case {tag}")
        out.add(f"{ng}/phase_deg", np.degrees(np.unwrap(np.angle(resp))), "degree",
                f"arg L worst case {tag}")
        out.attributes[ng] = {"case": label}
    for tag, sc_ in (("before", res.initial), ("after", opt.score)):
        out.add(f"{g}/worst_{tag}", sc_.worst, "1", f"worst normalised excess ({prob.fo.objective}"
                " objective; closest: shortfall over |limit|) per requirement over the design "
                f"cases, {tag} (names: design_cases/requirement_names)")
    out.attributes[g] = {"feasible": int(not res.misses), "evaluations": opt.evaluations,
                         "objective": prob.fo.objective,
                         "differential_evolution": opt.de_message, "slsqp": opt.polish_message,
                         "source": res.source, "pade_order_batch": prob.stack.pade_order}
    header = (f"lvdyn filter-opt on {loaded.path}: N = {prob.fo.n_sections}, seed "
              f"{prob.fo.seed}, objective {res.initial.objective:.4g} -> "
              f"{opt.score.objective:.4g}, "
              + ("meets every requirement" if not res.misses else "MISSES requirements"))
    out.files["filters.yaml"] = filters_yaml(res.attitude, res.rate, header)
    if res.gains is not None:
        out.files["gains.yaml"] = gains_yaml(res.gains, header)
        gg = f"{g}/gains"
        g0 = prob.space.gains
        out.add(f"{gg}/time_s", np.array(res.gains["time_s"]), "s", "schedule time")
        for j, (k, units) in enumerate((("attitude", "rad rad-1"), ("rate", "s"),
                                        ("integral", "s-1"))):
            if k in res.gains or j < 2:
                out.add(f"{gg}/{k}", np.array(res.gains.get(k, [0.0] * len(g0))), units,
                        f"designed {k} gain per schedule point")
                out.add(f"{gg}/{k}_before", g0[:, j], units, f"initial {k} gain")
    _summary(res, out)


def designed_sections(res: FilterOptResult) -> list[SectionRow]:
    """The designed filters per Eq. 20 section, each with the mode it serves among the
    nominal modes at the design slices (:mod:`.sections`)."""
    prob = res.problem
    frames = mode_frames([fp.time for fp in prob.points],
                         [M.mode_frequencies(fp) for fp in prob.points])
    return section_rows(res.attitude, res.rate, frames)


def _write_sections(rows: list[SectionRow], out: AnalysisResult, sg: str) -> None:
    out.add(f"{sg}/channel", [r.channel for r in rows], "1",
            "filter of the section: attitude (F_att) or rate (F_rate)")
    out.add(f"{sg}/index", np.array([r.index for r in rows], dtype=np.int64), "1",
            "section index within its filter")
    for k, units, ln in (
            ("natural_frequency", "rad s-1", "w_n, natural frequency of the zeros (Eq. 20)"),
            ("zeta_n", "1", "damping ratio of the zeros"),
            ("damping_frequency", "rad s-1", "w_d, damping frequency: natural frequency of "
             "the poles (Eq. 20)"),
            ("zeta_d", "1", "damping ratio of the poles"),
            ("acting_frequency", "rad s-1", "where the section acts: w_n (notch), w_d (peak), "
             "sqrt(w_n w_d) (low-pass, lead)"),
            ("mode_frequency", "rad s-1", "nominal frequency of the mode served, at "
             "mode_time (NaN: none)"),
            ("mode_time", "s", "design slice of mode_frequency"),
            ("gain_at_mode", "dB", "|section| at mode_frequency (< 0: attenuates)")):
        attr = "gain_at_mode_db" if k == "gain_at_mode" else k
        out.add(f"{sg}/{k}", np.array([getattr(r, attr) for r in rows]), units, ln)
    out.add(f"{sg}/kind", [r.kind for r in rows], "1",
            "notch, peak, low-pass, lead or unit (analyses/filter_opt/sections.py)")
    out.add(f"{sg}/serves", [r.serves for r in rows], "1",
            "mode the section serves (nearest nominal mode at a design slice; none: F = 1)")
    # the section as the loop runs it (from its state-space realisation): numerator
    # b2 s^2 + b1 s + b0, monic denominator s^2 + a1 s + a0
    for k, j, units in (("numerator_b2", 0, "1"), ("numerator_b1", 1, "rad s-1"),
                        ("numerator_b0", 2, "rad2 s-2")):
        out.add(f"{sg}/{k}", np.array([r.numerator[j] for r in rows]), units,
                f"coefficient of s^{2 - j} in the numerator b2 s^2 + b1 s + b0 (realised)")
    for k, j, units in (("denominator_a1", 1, "rad s-1"), ("denominator_a0", 2, "rad2 s-2")):
        out.add(f"{sg}/{k}", np.array([r.denominator[j] / r.denominator[0] for r in rows]),
                units, f"coefficient of s^{2 - j} in the denominator s^2 + a1 s + a0 "
                "(realised)")


def section_lines(rows: list[SectionRow]) -> list[str]:
    """The section table as text lines (the CLI summary)."""
    head = (f"{'filter':<8} {'#':>2} {'w_n rad/s':>10} {'zeta_n':>7} {'w_d rad/s':>10} "
            f"{'zeta_d':>7} {'kind':<8} {'acts at':>8}  serves (nominal mode at a design "
            "slice)")
    out = [head]
    for r in rows:
        srv = ("none (unit section)" if r.serves == "none" else
               f"{r.serves} {r.mode_frequency:.3g} rad/s at {r.mode_time:g} s, "
               f"{r.gain_at_mode_db:+.1f} dB there")
        out.append(f"{r.channel:<8} {r.index:>2} {r.natural_frequency:>10.4g} "
                   f"{r.zeta_n:>7.3g} {r.damping_frequency:>10.4g} {r.zeta_d:>7.3g} "
                   f"{r.kind:<8} {r.acting_frequency:>8.4g}  {srv}")
    return out


def _summary(res: FilterOptResult, out: AnalysisResult) -> None:
    prob, opt = res.problem, res.optimum
    nc, ns = len(prob.cases), len(prob.points)
    out.summary.append(f"filter-opt: {len(prob.space.names)} free parameters, {nc} design "
                       f"cases ({ns} slices x vertices x {len(_sweep_of(prob))} bending "
                       f"frequencies), {opt.evaluations} evaluations")
    out.summary.append(f"  objective {res.initial.objective:.4g} -> {opt.score.objective:.4g}"
                       f" (DE: {opt.de_message}; SLSQP: {opt.polish_message})")
    out.summary.append(f"  C2: phase lag {opt.score.phase_lag_deg:.2f} deg (limit "
                       f"{prob.fo.max_phase_lag_deg:g}), gain change "
                       f"{opt.score.gain_change_db:.2f} dB (limit {prob.fo.max_gain_change_db:g})")
    if res.gains is not None:
        for k in ("attitude", "rate", "integral"):
            if k in res.gains:
                out.summary.append(f"  gains.{k}: " + ", ".join(
                    f"{t:g} s: {a:.3g}" for t, a in zip(res.gains["time_s"], res.gains[k],
                                                          strict=True)))
    out.summary.append("  designed filters, per Eq. 20 section (w_n: zeros, w_d: poles):")
    out.summary += [f"    {line}" for line in section_lines(designed_sections(res))]
    ff = opt.first_feasible
    out.summary.append("  first feasible candidate: " + (
        f"evaluation {ff.evaluation} of {opt.evaluations} ({ff.stage})" if ff else
        f"none of {opt.evaluations} evaluations"))
    for tag, mr in (("before", res.before), ("after", res.after)):
        bad = int((~mr.passed.all(axis=2)).sum())
        tot = mr.passed.shape[0] * mr.passed.shape[1]
        out.summary.append(f"  margins cases {tag}: {bad} of {tot} slice-cases miss a "
                           "requirement")
        for j, (name, lim, units) in enumerate(mr.requirements):
            nb = int((~mr.passed[:, :, j]).sum())
            if nb:
                out.summary.append(f"    {name} (limit {lim:g} {units}): {nb} miss")
    out.summary.append(f"  design cases after (judged as margins judges them): "
                       f"{int((~res.exact_pass.all(axis=1)).sum())} of {nc} miss a requirement")
    out.summary.append("  validation outside the design set (check cases, every slice):")
    reqs = M.requirement_table(prob.st_m, prob.mode_names)
    for name, _, ok in res.checks:
        fails = [reqs[j][0] for j in range(ok.shape[1]) if not ok[:, j].all()]
        out.summary.append(f"    {name}: " + ("PASS" if not fails else
                                              "FAIL " + ", ".join(fails)))
    for p in res.pareto:
        out.summary.append(f"  pareto w = {p['weight']:.2f}: rigid excess "
                           f"{p['rigid_excess']:+.3f}, mode excess {p['mode_excess']:+.3f}, "
                           f"worst PM {p['worst_phase_margin_deg']:.1f} deg, worst bending "
                           f"peak {p['worst_bending_peak_db']:.1f} dB"
                           + (" (feasible)" if p["feasible"] else ""))
    if res.front is not None:
        out.summary.append(f"  pareto front (NSGA-II, {res.front.n_evaluations} evaluations):"
                           f" {len(res.front.f)} non-dominated points of "
                           + " vs ".join(res.front.names))
    if prob.fo.objective == "closest":
        out.summary.append("  optimiser's scoring (objective closest): the worst normalised "
                           "shortfall over filter-opt's own design cases, judged as margins "
                           "judges a case (the sampled loop, Requirements.judge)")
        out.summary.append(binding_line(prob, res.initial, "before"))
        out.summary.append(binding_line(prob, opt.score, "after"))
    else:
        out.summary.append("  optimiser's scoring: the continuous loop (half-sample delay) "
                           "on filter-opt's own design cases; the final check and "
                           "margins_after: the sampled loop (Requirements.judge)")
    if res.misses:
        out.summary.append("the best design still misses:")
        out.summary += [f"  {m}" for m in res.misses]
    else:
        out.summary.append("the optimised filters meet every requirement on every design case")
    out.summary.append("filters: filters.yaml beside the results file"
                       + ("; gain schedule: gains.yaml" if res.gains is not None else ""))
    out.summary.append("verdict: not this run (its design cases are what it was tuned on) but "
                       "`lvdyn margins` with the written filters over the whole fin phase, "
                       "plus `--verify N` on vehicles drawn apart from every design case")


def _sweep_of(prob: Problem) -> list[str]:
    return sorted({c[1].split("/bending")[1] for c in prob.cases})
