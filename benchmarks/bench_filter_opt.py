"""filter-opt on the shipped vehicle: time to a verified design (the first feasible
candidate, then its verification), lvdyn's batched inner evaluation versus the same
optimisation with python-control's ``stability_margins`` inside.

The problem is the shipped one: ``configs/launcher.yaml`` (the design slices
``analyses.filter_opt.times_s``, every dispersion vertex, the bending-frequency sweep, the
shipped ``analyses.filter_opt`` settings, seed included), built by
:func:`filter_opt.build_problem` exactly as ``lvdyn filter-opt`` builds it.  Ours:
:func:`filter_opt.optimise` with ``stop_when_feasible`` (the global stage ends at the first
generation whose best design meets every requirement), every candidate it evaluates
recorded in order (``Optimum.candidates``: objective, feasibility, wall time); timed to the
first candidate that meets every requirement and C2 on every design case.

Then its **verification** (the issue's "time to a verified design"), the verdict of
``lvdyn margins --verify N`` on that candidate's filters and gains: ``compute_margins`` over
margins' own slices (``BENCH_FILTER_OPT_VERIFY_SLICES=phase``, the default: the whole fin
phase, refined; ``design``: filter-opt's design slices only, cheaper) and ``verify`` on N
vehicles drawn apart from every design case (``BENCH_FILTER_OPT_VERIFY``, default 2000;
0: margins only, -1: no verification).  Without a feasible candidate (the shipped problem
has none: the delay margin at the slosh crossings from about 70 s,
``scripts/filter_opt_bound.py``), the
returned design (the closest by the objective) is verified instead, so the record carries
its verdict, and ``reached_a_feasible_design`` is false.  The verification runs the same
code whichever optimiser found the design, so the ratio is that of the optimisations.

python-control run to the end would take hours, so the alternative is MEASURED on the first
``K`` candidates of that same sequence (the same seed gives the same sequence as long as the
objective values agree, which is what is checked) and EXTRAPOLATED: its mean time per
evaluation x the number of evaluations of our run.  Its inner evaluation replaces
``CaseStack.evaluate`` only: each design case's loop ``ss(A, B, C, D)`` in series with a Pade
approximant of the loop delay (``control.pade``, the order ours uses for stability),
``control.stability_margins(returnall=True)`` for every crossing (where its polynomial form
overflows, on the larger loops, its margins of ``control.frd`` on 20,000 points; counted in
``agreement``) (classified by the same rule,
``physics.margins.classify.classify``), ``control.frequency_response`` on 2,000 points per mode band
for the mode peaks, and ``control.feedback(sys).poles()`` for closed-loop stability.
Agreement: the objective of each of the K candidates by both evaluations (max relative
difference), and whether both pick the same best candidate among them.

Environment: ``BENCH_FILTER_OPT_K`` (default 4) candidates for python-control;
``BENCH_FILTER_OPT_VERIFY`` and ``BENCH_FILTER_OPT_VERIFY_SLICES`` (above);
``BENCH_FILTER_OPT_MAXITER`` and ``BENCH_FILTER_OPT_POLISH`` (default: the config's)
differential-evolution generations and SLSQP iterations of our run (fewer: a shorter run,
recorded in the JSON; the ratio is then that of the same problem's evaluations);
``BENCH_FILTER_OPT_FULL=1`` runs the whole budget (no ``stop_when_feasible``, as also with
``BENCH_FILTER_OPT_RESULTS``, so that the run equals the CLI's);
``BENCH_FILTER_OPT_RESULTS`` a ``filter_opt.h5`` of ``lvdyn filter-opt`` on the same config
with the same budgets: our design must equal its ``/filter-opt/x`` (same seed, same result).
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

import control
import numpy as np
from _common import write

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from launcher_cli.analyses import filter_opt as FO  # noqa: E402
from launcher_cli.analyses import margins as M  # noqa: E402
from launcher_cli.config import load_config  # noqa: E402
from launcher_cli.physics.filter_design import BatchResult, CaseStack  # noqa: E402
from launcher_cli.physics.margins.classify import classify  # noqa: E402

TARGET = 10.0
PC_FRD_FALLBACKS = [0]      # design-case loops python-control's polynomial margins fail on
CONFIG = ROOT / "configs" / "launcher.yaml"
#: the benchmark's problem: the paper's weighted sum, scored by CaseStack.evaluate (the
#: batched continuous engine this benchmark times against python-control), from unit
#: filters, at the budget it was measured with; the shipped config's design run is the
#: closest design (objective closest, warm-started, a reduced budget: docs/filter-opt.md)
BENCH_SETS = ["analyses.filter_opt.objective=weighted_sum",
              "analyses.filter_opt.initial={attitude: [], rate: []}",
              "analyses.filter_opt.popsize=6", "analyses.filter_opt.maxiter=25",
              "analyses.filter_opt.polish_maxiter=10",
              "analyses.filter_opt.bending_sweep_points=3",
              "analyses.filter_opt.stop_when_feasible=true"]


def _pc_evaluate(self: CaseStack, autopilots) -> BatchResult:
    """``CaseStack.evaluate`` on python-control (see the module docstring)."""
    nc, nm = len(self.plants), self.mode_omega.shape[1]
    nan = np.full(nc, np.nan)
    res = BatchResult(np.zeros(nc, np.int64), nan.copy(), nan.copy(), nan.copy(), nan.copy(),
                      nan.copy(), nan.copy(), np.full((nc, nm), np.nan),
                      np.full((nc, nm), np.nan))
    for idx, a, b, c, d, tau in self.loops(autopilots):
        for i, case in enumerate(idx):
            sys_ = control.ss(a[i], b[i], c[i], d[i])
            if tau[i] > 0:
                num, den = control.pade(float(tau[i]), self.pade_order)
                sys_ = control.series(sys_, control.ss(control.tf(num, den)))
            lo, hi = self.omega_range[case]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    gm, pm, _, wpc, wgc, _ = control.stability_margins(sys_, returnall=True)
                except np.linalg.LinAlgError:
                    # its polynomial form overflows for the larger loops (slosh, four modes):
                    # python-control's own frequency-response margins on a dense grid
                    PC_FRD_FALLBACKS[0] += 1
                    grid = np.geomspace(lo / 2, hi * 2, 20_000)
                    gm, pm, _, wpc, wgc, _ = control.stability_margins(
                        control.frd(sys_, grid), returnall=True)
            wg, pmg = np.atleast_1d(np.asarray(wgc, float)), np.atleast_1d(np.asarray(pm, float))
            wp, gmv = np.atleast_1d(np.asarray(wpc, float)), np.atleast_1d(np.asarray(gm, float))
            okg = np.isfinite(wg) & (wg > 0) & (wg >= lo) & (wg <= hi)
            okp = np.isfinite(wp) & np.isfinite(gmv) & (wp >= lo) & (wp <= hi) & (gmv > 0)
            wg, pmg, wp, gmv = wg[okg], pmg[okg], wp[okp], gmv[okp]
            pmg = (pmg + 180.0) % 360.0 - 180.0
            dm = np.where(pmg >= 0, np.radians(pmg), np.radians(pmg) + 2 * np.pi) / wg
            pad = max(len(wg), len(wp), 1)

            def row(x: np.ndarray, n: int = pad) -> np.ndarray:
                out = np.full((1, n), np.nan)
                out[0, :len(x)] = x
                return out

            cls = classify(row(wg), row(pmg), row(dm), row(wp), row(-20 * np.log10(gmv)),
                               self.mode_omega[case], None, self.band)
            for k in ("aero_gain_margin", "rigid_gain_margin", "phase_margin", "delay_margin",
                      "rigid_delay_margin", "crossover_omega"):
                getattr(res, k)[case] = cls[k][0]
            for j in range(nm):
                w0 = self.mode_omega[case, j]
                if not np.isfinite(w0):
                    continue
                grid = np.geomspace(w0 / (1 + self.band), w0 * (1 + self.band), 2000)
                fr = control.frequency_response(sys_, grid)
                res.mode_peak_gain_db[case, j] = 20 * np.log10(np.abs(
                    np.asarray(fr.complex).ravel()).max())
                sel = [abs(p) for w, p in zip(wg, pmg, strict=True)
                       if abs(np.log(w / w0)) <= np.log1p(self.band)]
                res.mode_phase_margin_deg[case, j] = min(sel) if sel else np.nan
            cl = control.feedback(sys_, 1).poles()
            res.n_unstable[case] = int((cl.real > 1e-9 * max(1.0, np.abs(cl).max())).sum())
    return res


def _verify(loaded, prob: FO.Problem, x: np.ndarray, slices: str, n: int,
            design_conds) -> dict:
    """The verdict of ``lvdyn margins --verify n`` on design ``x`` (module docstring)."""
    from launcher_cli.analyses.margins.verify import verify

    att, rate = prob.space.decode(x)
    with_x = FO.with_design(loaded, att, rate, FO.gains_dict(prob, x))
    t = time.perf_counter()
    conds = design_conds if slices == "design" else M.conditions_for(with_x)
    res = M.compute_margins(with_x, conditions=conds)
    t_margins = time.perf_counter() - t
    miss = int((~res.passed.all(axis=2)).sum())
    rec = {"slices": slices, "n_slices": len(res.points),
           "slice_cases_missing_a_requirement": miss,
           "slice_cases": int(res.passed.shape[0] * res.passed.shape[1]),
           "time_margins_s": t_margins, "n_verify": n}
    if n > 0:
        st = with_x.config.analyses.margins
        t = time.perf_counter()
        ver = verify(res, with_x.config.vehicle, st, n)
        rec.update({"time_verify_s": time.perf_counter() - t,
                    "verify_failures": ver.n_failures,
                    "verify_upper_95": ver.upper, "verify_limit": ver.max_failure_probability,
                    "verify_ok": bool(ver.ok),
                    "first_failed_requirements": sorted(set(ver.failed_requirement))[:5]})
    rec["time_s"] = t_margins + rec.get("time_verify_s", 0.0)
    rec["verdict_met"] = bool(miss == 0 and rec.get("verify_ok", n == 0))
    return rec


def main() -> None:
    k_pc = int(os.environ.get("BENCH_FILTER_OPT_K", "4"))
    n_verify = int(os.environ.get("BENCH_FILTER_OPT_VERIFY", "2000"))
    v_slices = os.environ.get("BENCH_FILTER_OPT_VERIFY_SLICES", "phase")
    if v_slices not in ("phase", "design"):
        raise SystemExit("BENCH_FILTER_OPT_VERIFY_SLICES: phase or design")
    loaded = load_config(CONFIG, BENCH_SETS)
    fo0 = loaded.config.analyses.filter_opt
    # the design slices, as lvdyn filter-opt takes them (not timed: the same for both)
    design_conds = M.conditions_for(loaded, times=fo0.times_s)
    prob = FO.build_problem(loaded, design_conds[0])
    for key, env in (("maxiter", "BENCH_FILTER_OPT_MAXITER"),
                     ("polish_maxiter", "BENCH_FILTER_OPT_POLISH")):
        if os.environ.get(env):
            prob.fo = prob.fo.model_copy(update={key: int(os.environ[env])})
    x0 = prob.space.encode(prob.space.attitude, prob.space.rate)
    FO.score(prob, x0)                             # compile / warm the kernels once

    if os.environ.get("BENCH_FILTER_OPT_FULL") != "1" and not os.environ.get(
            "BENCH_FILTER_OPT_RESULTS"):
        # the time to a design meeting every requirement: the global stage ends at the first
        # feasible generation (the polish that follows is not timed)
        prob.fo = prob.fo.model_copy(update={"stop_when_feasible": True})
    t = time.perf_counter()
    opt = FO.optimise(prob, x0)
    t_run = time.perf_counter() - t
    seen = opt.candidates
    ff = opt.first_feasible
    # ours: the time (and evaluations) to the first candidate meeting every requirement and
    # C2; without one, the whole run (and the benchmark is not met)
    t_ours, n_eval = (ff.elapsed_s, ff.evaluation) if ff else (t_run, len(seen))

    # its verification (the closest design's when none is feasible)
    x_ver = ff.x if ff else opt.x
    print(f"[bench] ours: {len(seen)} evaluations in {t_run:.1f} s, first feasible: "
          f"{ff.evaluation if ff else None}", file=sys.stderr, flush=True)
    ver = (_verify(loaded, prob, x_ver, v_slices, n_verify, design_conds)
           if n_verify >= 0 else None)
    print(f"[bench] verification: {ver}", file=sys.stderr, flush=True)

    # python-control on the first K candidates of the same sequence
    sub = seen[:k_pc]
    t_ours_k = time.perf_counter()
    for c in sub:
        FO.score(prob, c.x)
    t_ours_k = time.perf_counter() - t_ours_k
    old = CaseStack.evaluate
    CaseStack.evaluate = _pc_evaluate              # type: ignore[method-assign]
    try:
        t = time.perf_counter()
        pc_obj = [FO.score(prob, c.x).objective for c in sub]
        t_pc_k = time.perf_counter() - t
    finally:
        CaseStack.evaluate = old                   # type: ignore[method-assign]
    ours_obj = np.array([c.objective for c in sub])
    pc = np.array(pc_obj)
    rel = np.abs(pc - ours_obj) / np.maximum(np.abs(ours_obj), 1.0)
    per_pc = t_pc_k / len(sub)
    t_pc_extrapolated = per_pc * n_eval
    s = opt.score
    feasible = FO.feasible(s)
    fo = prob.fo
    same_as_cli = None
    if os.environ.get("BENCH_FILTER_OPT_RESULTS"):
        import h5py

        with h5py.File(os.environ["BENCH_FILTER_OPT_RESULTS"]) as f:
            same_as_cli = bool(np.array_equal(f["/filter-opt/x"][()], opt.x))
    t_ver = ver["time_s"] if ver else 0.0
    write("filter_opt", {
        "problem": f"SHIPPED vehicle ({CONFIG.relative_to(ROOT)}): {len(prob.points)} design "
                   f"slices, {len(prob.cases)} design cases, {len(prob.space.names)} free "
                   f"parameters (free_gains {fo.free_gains}), N = {fo.n_sections}",
        "method": "ours: filter_opt.optimise (differential_evolution seed "
                  f"{fo.seed}, popsize {fo.popsize}, maxiter {fo.maxiter}, stop_when_feasible "
                  f"{fo.stop_when_feasible}, then SLSQP {fo.polish_maxiter}), every candidate "
                  "recorded, timed to the FIRST CANDIDATE MEETING EVERY REQUIREMENT and C2 "
                  "(the whole run if none does), then its VERIFICATION (margins over "
                  f"{v_slices} slices + verify {n_verify}; the closest design's if none is "
                  "feasible); python-control: the same "
                  f"objective with CaseStack.evaluate on control.stability_margins (Pade order "
                  f"{prob.stack.pade_order} of the delay), MEASURED on the first {len(sub)} "
                  "candidates of that sequence and EXTRAPOLATED as time per evaluation x our "
                  "number of evaluations to that candidate (a full python-control run would "
                  "take hours); the verification is the same code for both",
        "seed": fo.seed, "evaluations_ours": n_eval, "time_ours_s": t_ours,
        "reached_a_feasible_design": ff is not None,
        "time_to_first_feasible_s": ff.elapsed_s if ff else None,
        "first_feasible_evaluation": ff.evaluation if ff else None,
        "feasible_candidates": int(sum(c.feasible for c in seen)),
        "verification": ver,
        "verified_design": "first feasible candidate" if ff else
                           "closest design (none feasible)",
        "time_to_verified_design_s": (t_ours + t_ver) if ff and ver and ver["verdict_met"]
                                     else None,
        "time_ours_plus_verification_s": t_ours + t_ver,
        "evaluations_ours_whole_run": len(seen), "time_ours_whole_run_s": t_run,
        "time_per_evaluation_ours_s": t_ours / n_eval,
        "time_ours_first_k_s": t_ours_k,
        "k_python_control": len(sub), "time_python_control_first_k_s": t_pc_k,
        "time_per_evaluation_python_control_s": per_pc,
        "time_python_control_extrapolated_s": t_pc_extrapolated,
        "ratio": t_pc_extrapolated / t_ours,
        "ratio_including_verification": (t_pc_extrapolated + t_ver) / (t_ours + t_ver),
        "ratio_per_evaluation_first_k": t_pc_k / t_ours_k,
        "target": TARGET,
        "agreement": {"max_relative_difference_objective_first_k": float(rel.max()),
                      "objectives_ours_first_k": ours_obj.tolist(),
                      "objectives_python_control_first_k": pc.tolist(),
                      "python_control_frd_fallback_loops": PC_FRD_FALLBACKS[0],
                      "same_best_candidate_first_k": bool(np.argmin(pc) == np.argmin(ours_obj)),
                      "design_equals_lvdyn_filter_opt_run": same_as_cli},
        "design": {"objective": s.objective, "feasible": feasible,
                   "unstable_design_cases": s.n_unstable_cases,
                   "worst_excess": dict(zip(s.req_names, s.worst.tolist(), strict=True)),
                   "c2_phase_lag_deg": s.phase_lag_deg, "c2_gain_change_db": s.gain_change_db},
        "met": bool(ff is not None and t_pc_extrapolated / t_ours >= TARGET
                    and rel.max() < 1e-3),
    })


if __name__ == "__main__":
    main()
