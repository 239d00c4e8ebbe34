"""filter-opt: time to a design meeting every requirement, lvdyn's batched inner evaluation
versus the same optimisation with python-control's ``stability_margins`` inside.

REDUCED problem (said so in the record): the single-bending-mode loop of
``tests/test_filter_opt.py`` (rigid vehicle, PD gains, a 30 rad/s mode the rate gyro sees at
+9 dB, three bending frequencies over +-5 %), four free filter frequencies, a notch far from
the mode as the start.  The shipped vehicle's full problem (216 design cases) does not reach a
design meeting every requirement with filters alone (README "lvdyn filter-opt"), so "time to a
feasible design" is measured where one exists.

Both runs are the same :func:`launcher_cli.analyses.filter_opt.optimise` (differential
evolution, seed 3, then SLSQP), the same objective (:func:`filter_opt.score`); only
``CaseStack.evaluate`` differs.  The alternative evaluates each design case by
``control.stability_margins(sys, returnall=True)`` for the crossings (classified by the same
rule), ``control.frequency_response`` on 2,000 points per mode band for the peak, and
``control.feedback(sys).poles()`` for stability (the loop has no delay: no Pade needed).
Agreement: same final design (max relative difference of x) and objective.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import control
import numpy as np
from _common import write

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from launcher_cli.analyses import filter_opt as FO  # noqa: E402
from launcher_cli.config.schema import FilterOptSettings  # noqa: E402
from launcher_cli.physics import margins as PM  # noqa: E402
from launcher_cli.physics.filter_design import BatchResult, CaseStack  # noqa: E402
from tests.test_filter_opt import _exact_pass, _single_mode_problem  # noqa: E402

TARGET = 10.0


def _pc_evaluate(self: CaseStack, autopilots) -> BatchResult:
    nc, nm = len(self.plants), self.mode_omega.shape[1]
    nan = np.full(nc, np.nan)
    res = BatchResult(np.zeros(nc, np.int64), nan.copy(), nan.copy(), nan.copy(), nan.copy(),
                      nan.copy(), np.full((nc, nm), np.nan), np.full((nc, nm), np.nan))
    for idx, a, b, c, d, tau in self.loops(autopilots):
        assert not np.any(tau), "the reduced problem has no delay"
        for i, case in enumerate(idx):
            sys_ = control.ss(a[i], b[i], c[i], d[i])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                gm, pm, _, wpc, wgc, _ = control.stability_margins(sys_, returnall=True)
            wg, pmg = np.atleast_1d(np.asarray(wgc, float)), np.atleast_1d(np.asarray(pm, float))
            wp, gmv = np.atleast_1d(np.asarray(wpc, float)), np.atleast_1d(np.asarray(gm, float))
            okg, okp = np.isfinite(wg) & (wg > 0), np.isfinite(wp) & np.isfinite(gmv)
            wg, pmg, wp, gmv = wg[okg], pmg[okg], wp[okp], gmv[okp]
            pmg = (pmg + 180.0) % 360.0 - 180.0
            dm = np.where(pmg >= 0, np.radians(pmg), np.radians(pmg) + 2 * np.pi) / wg
            pad = max(len(wg), len(wp), 1)
            def row(x, n=pad):
                out = np.full((1, n), np.nan)
                out[0, :len(x)] = x
                return out
            cls = PM._classify(row(wg), row(pmg), row(dm), row(wp), row(-20 * np.log10(gmv)),
                               self.mode_omega[case], None, self.band)
            for k in ("aero_gain_margin", "rigid_gain_margin", "phase_margin", "delay_margin",
                      "crossover_omega"):
                getattr(res, k)[case] = cls[k][0]
            for j in range(nm):
                w0 = self.mode_omega[case, j]
                grid = np.geomspace(w0 / (1 + self.band), w0 * (1 + self.band), 2000)
                fr = control.frequency_response(sys_, grid)
                res.mode_peak_gain_db[case, j] = 20 * np.log10(np.abs(
                    np.asarray(fr.complex).ravel()).max())
                sel = [abs(p) for w, p, s in zip(row(wg)[0], row(pmg)[0],
                                                  cls["gain_source"][0], strict=True)
                       if np.isfinite(w) and s == j]
                res.mode_phase_margin_deg[case, j] = min(sel) if sel else np.nan
            cl = control.feedback(sys_, 1).poles()
            res.n_unstable[case] = int((cl.real > 1e-9 * max(1.0, np.abs(cl).max())).sum())
    return res


def _run(evaluate) -> tuple[float, FO.Optimum, FO.Problem]:
    fo = FilterOptSettings(popsize=5, maxiter=15, polish_maxiter=5, seed=3)
    prob = _single_mode_problem(fo)
    old = CaseStack.evaluate
    CaseStack.evaluate = evaluate  # type: ignore[method-assign]
    try:
        x0 = prob.space.encode(prob.space.attitude, prob.space.rate)
        t = time.perf_counter()
        opt = FO.optimise(prob, x0)
        dt = time.perf_counter() - t
    finally:
        CaseStack.evaluate = old  # type: ignore[method-assign]
    return dt, opt, prob


def main() -> None:
    _run(CaseStack.evaluate)                      # compile the kernels once
    t_ours, ours, prob = _run(CaseStack.evaluate)
    t_pc, theirs, _ = _run(_pc_evaluate)
    feasible = bool(_exact_pass(prob, ours.x).all())
    rel = float(np.max(np.abs(ours.x - theirs.x) / np.abs(ours.x)))
    write("filter_opt", {
        "problem": "REDUCED: single bending mode, 1 slice x 3 bending frequencies, 4 free "
                   "filter frequencies (the shipped vehicle has no feasible design with "
                   "filters alone)",
        "seed": 3, "evaluations_ours": ours.evaluations, "evaluations_python_control":
        theirs.evaluations, "time_ours_s": t_ours, "time_python_control_s": t_pc,
        "ratio": t_pc / t_ours, "target": TARGET,
        "agreement": {"max_relative_difference_x": rel,
                      "objective_ours": ours.score.objective,
                      "objective_python_control": theirs.score.objective,
                      "final_design_meets_every_requirement": feasible}})


if __name__ == "__main__":
    main()
