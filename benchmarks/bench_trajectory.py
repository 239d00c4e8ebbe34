"""The ascent at Monte Carlo speed, and a work-precision comparison at equal accuracy.

Problem: the 6-DOF ascent of configs/launcher.yaml from lift-off to the last solid burn-out
(a fixed time), the pitch-programme rate fixed at the shipped solution so every run flies
the same guidance.  Accuracy: position error there against DOP853 at rtol 1e-12 (absolute
tolerances always rtol times the per-state scales of ``trajectory.ATOL_SCALE``).

1. Right-hand-side cost: the readable reference (``physics.flight.rhs``, today's
   implementation) and the compiled one (``physics.flight_fast``) on the same states of
   every phase, in one process, three repeats; and one ascent flown with each.
2. Work-precision: DOP853 (shipped) at several tolerances, RK45 at scipy's defaults.
3. Equal accuracy: for DOP853, RK45 and LSODA the rtol that gives 1 m, found by bisection
   on log10(rtol) (decade steps down from 1e-5 until under 1 m, then halving the bracket to
   1/16 decade; the largest rtol under 1 m is kept), with its evaluations and best-of-3
   time.  ``ratio`` = the best competitor's time at 1 m / DOP853's time at 1 m (target 2).
   Radau is left out: implicit, with a finite-difference Jacobian of this non-stiff
   15-state system it costs far more than the explicit methods at any tolerance.
"""

from __future__ import annotations

import time

import numpy as np
from _common import write

from launcher_cli.analyses import trajectory as traj
from launcher_cli.config import load_config
from launcher_cli.physics import flight_fast as traj_fast
from launcher_cli.physics.flight import rhs

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
TARGET_M = 1.0


def rhs_cost(lc, repeats: int = 3) -> dict:
    """Per-evaluation cost [s] of both right-hand sides on the states of one ascent."""
    res = traj.fly(lc, rtol=1e-7, stop_at_last_burnout=True)
    ms = res.mission
    cases = []
    for s in res.segments:
        fm = s.model
        assert isinstance(fm, traj_fast.CompiledFlight)
        law = _law_of(fm)
        ref = traj._model(ms, law.command, ms.tables, ms.thrust,
                          bool(fm.params[traj_fast.I_FINS_ACTIVE]))
        for t in np.linspace(s.t[0], s.t[-1], 20):
            cases.append((float(t), np.asarray(s.sol(t)), ref, fm))  # type: ignore[operator]
    out = {"states": len(cases), "reference_s": [], "compiled_s": [], "ratio": []}
    worst = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        for t, y, ref, _fm in cases:
            rhs(t, y, ref)
        t_ref = (time.perf_counter() - t0) / len(cases)
        t0 = time.perf_counter()
        for _k in range(20):
            for t, y, _ref, fm in cases:
                fm.rhs(t, y)
        t_fast = (time.perf_counter() - t0) / (20 * len(cases))
        out["reference_s"].append(t_ref)
        out["compiled_s"].append(t_fast)
        out["ratio"].append(t_ref / t_fast)
    for t, y, ref, fm in cases:
        a, b = fm.rhs(t, y), rhs(t, y, ref)
        worst = max(worst, float(np.max(np.abs(a - b)) / np.max(np.abs(b))))
    out["max_difference_relative"] = worst
    print("rhs cost", out)
    return out


def _law_of(fm):
    from launcher_cli.physics.guidance import (
        MODE_ASCENT,
        MODE_COAST,
        AscentLaw,
        CircularisationLaw,
        CoastLaw,
        PitchProgramme,
    )

    g = fm.params[traj_fast.I_GUIDANCE:]
    mode = int(fm.params[traj_fast.I_MODE])
    if mode == MODE_ASCENT:
        up = PitchProgramme(g[7], g[8], g[9], g[10:13]) if g[6] else None
        return AscentLaw(g[0], g[1], g[2], g[3:6], up)
    return CoastLaw() if mode == MODE_COAST else CircularisationLaw(g[10:13])


def main() -> None:
    base = load_config(ROOT / "configs" / "launcher.yaml")
    rate = traj.fly(base, rtol=1e-7, stop_at_last_burnout=True).pitch_rate_deg_s
    lc = load_config(ROOT / "configs" / "launcher.yaml",
                     [f"mission.guidance.upper_pitch_rate_deg_s={rate!r}"])
    shipped = lc.config.analyses.trajectory.rtol

    def run(rtol: float, method: str = "DOP853", atol: float | None = None,
            reference: bool = False, repeat: int = 1):
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            res = traj.fly(lc, rtol=rtol, method=method, stop_at_last_burnout=True,
                           atol=atol, reference=reference)
            best = min(best, time.perf_counter() - t0)
        return res.segments[-1].y[-1][0:3], res.rhs_evaluations, best

    cost = rhs_cost(lc)
    ref, n_ref, _ = run(1e-12)

    def err(pos) -> float:
        return float(np.linalg.norm(pos - ref))

    # one ascent flown with each right-hand side (the reference is slow: rtol 1e-7)
    pos_f, n_f, wall_f = run(1e-7)
    pos_r, n_r, wall_r = run(1e-7, reference=True)
    ascent = {"rtol": 1e-7, "compiled": {"rhs_evaluations": n_f, "wall_s": wall_f,
                                         "position_error_m": err(pos_f)},
              "reference": {"rhs_evaluations": n_r, "wall_s": wall_r,
                            "position_error_m": err(pos_r)},
              "difference_m": float(np.linalg.norm(pos_f - pos_r)),
              "wall_ratio": wall_r / wall_f}
    print("ascent", ascent)

    rows = []
    for rtol in (1e-6, 1e-7, 1e-8, shipped, 1e-10):
        pos, n, wall = run(rtol)
        rows.append({"method": "DOP853", "rtol": rtol, "rhs_evaluations": n, "wall_s": wall,
                     "position_error_m": err(pos), "shipped": rtol == shipped})
        print(rows[-1])
    pos, n, wall = run(1e-3, "RK45", atol=1e-6)
    rk45 = {"method": "RK45", "rtol": 1e-3, "atol": 1e-6, "rhs_evaluations": n,
            "wall_s": wall, "position_error_m": err(pos)}
    print(rk45)

    at_1m = {}
    for method in ("DOP853", "RK45", "LSODA"):
        tried = []

        def probe(lg: float, method=method, tried=tried) -> float:
            pos, n, wall = run(10.0**lg, method)
            tried.append({"rtol": 10.0**lg, "rhs_evaluations": n, "wall_s": wall,
                          "position_error_m": err(pos)})
            print(method, tried[-1])
            return tried[-1]["position_error_m"]

        hi = -5.0
        if probe(hi) <= TARGET_M:
            lo = hi
            while probe(lo + 1.0) <= TARGET_M and lo < -2.0:
                lo += 1.0
            hi = lo + 1.0
        else:
            lo = hi - 1.0
            while probe(lo) > TARGET_M and lo > -13.0:
                hi, lo = lo, lo - 1.0
        while hi - lo > 1.0 / 16:
            mid = 0.5 * (lo + hi)
            if probe(mid) <= TARGET_M:
                lo = mid
            else:
                hi = mid
        pos, n, wall = run(10.0**lo, method, repeat=3)
        at_1m[method] = {"rtol": 10.0**lo, "rhs_evaluations": n, "wall_s": wall,
                         "position_error_m": err(pos), "bisection": tried}
        print(method, "at 1 m", {k: v for k, v in at_1m[method].items() if k != "bisection"})
    ours = at_1m["DOP853"]["wall_s"]
    best = min((m for m in at_1m if m != "DOP853"), key=lambda m: at_1m[m]["wall_s"])
    shipped_row = next(r for r in rows if r["shipped"])
    write("trajectory", {
        "problem": "6-DOF ascent of configs/launcher.yaml to the last solid burn-out",
        "reference": {"method": "DOP853", "rtol": 1e-12, "rhs_evaluations": n_ref},
        "rhs_cost": cost,
        "ascent_reference_vs_compiled": ascent,
        "runs": rows + [rk45],
        "equal_accuracy": at_1m,
        "target_accuracy_m": TARGET_M,
        "accuracy_shipped_m": shipped_row["position_error_m"],
        "ratio": at_1m[best]["wall_s"] / ours,
        "ratio_note": f"best competitor ({best}) wall time at 1 m / DOP853 wall time at 1 m, "
                      "both on the compiled right-hand side",
        "target": 2.0,
        "agreement": shipped_row["position_error_m"],
        "met": bool(shipped_row["position_error_m"] < TARGET_M and
                    at_1m[best]["wall_s"] / ours >= 2.0 and min(cost["ratio"]) >= 20.0),
    })


if __name__ == "__main__":
    main()
