"""The ascent at Monte Carlo speed, and a work-precision comparison at equal accuracy.

Problem: the 6-DOF ascent of configs/launcher.yaml from lift-off to the last solid burn-out
(a fixed time), the pitch-programme rate fixed at the shipped solution so every run flies
the same guidance.  Accuracy: position error there against the shipped path at rtol 1e-12
(absolute tolerances always rtol times the per-state scales of ``trajectory.ATOL_SCALE``).
"Ours" is the shipped path: the compiled right-hand side (``physics.flight.compiled``) flown
by the compiled DOP853 loop (``physics.flight.integrator``); the competitors are scipy's
``solve_ivp`` on the same compiled right-hand side.

1. Right-hand-side cost: the readable reference (``physics.flight.reference.rhs``, the
   pre-compiled implementation) and the compiled one on the same states of every phase, in
   one process, three repeats; and one ascent flown with each (scipy DOP853, rtol 1e-7).
2. Work-precision: DOP853 compiled and scipy at several tolerances, RK45 at scipy's
   defaults.
3. Equal accuracy: for the compiled DOP853 and scipy's DOP853, RK45 and LSODA the rtol that
   gives 1 m, found by bisection on log10(rtol) (decade steps down from 1e-5 until under
   1 m, then halving the bracket to 1/16 decade; the largest rtol under 1 m is kept), with
   its evaluations and best-of-3 time.  ``ratio`` = the best competitor's time at 1 m /
   ours at 1 m (target 2).  Radau is left out: implicit, with a finite-difference Jacobian
   of this 18-state system it costs far more than the explicit methods at any tolerance
   (the jets' valve, a 0.03 s lag, makes it mildly stiff: the explicit methods' steps
   wherever the jets act are bounded by its stability, not their accuracy).
4. The full ``lvdyn trajectory`` (apogee shooting, coast, circularisation, histories):
   ``analyses.trajectory.run`` in-process (warm, best of 3, split by phase, the shooting's
   flights counted) and the CLI in a new process with an empty numba cache (cold) and again
   (warm).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import best_time, write

from launcher_cli.analyses import trajectory as traj
from launcher_cli.config import load_config
from launcher_cli.model import flight_model as FM
from launcher_cli.physics.flight import compiled as traj_fast
from launcher_cli.physics.flight.guidance import unpack
from launcher_cli.physics.flight.reference import rhs

ROOT = Path(__file__).resolve().parents[1]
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
        ref = FM.reference_model(ms, law.command, ms.tables, ms.thrust,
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
    """The guidance law a compiled model flies, from its parameter vector."""
    return unpack(int(fm.params[traj_fast.I_MODE]),
                  fm.params[traj_fast.I_GUIDANCE:traj_fast.I_GAIN_N])


def _bisect_1m(run, err, method: str, integrator: str, integration_s: list[float]) -> dict:
    """The largest rtol giving <= TARGET_M at the last solid burn-out (module docstring)."""
    tried: list[dict] = []

    def probe(lg: float) -> float:
        pos, n, wall = run(10.0**lg, method, integrator=integrator)
        tried.append({"rtol": 10.0**lg, "rhs_evaluations": n, "wall_s": wall,
                      "position_error_m": err(pos)})
        print(method, integrator, tried[-1])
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
    pos, n, wall = run(10.0**lo, method, integrator=integrator, repeat=3)
    return {"method": method, "integrator": integrator, "rtol": 10.0**lo,
            "rhs_evaluations": n, "wall_s": wall, "integration_s": integration_s[-1],
            "position_error_m": err(pos), "bisection": tried}


def full_run(repeat: int = 3) -> dict:
    """``analyses.trajectory.run`` on configs/launcher.yaml (the shooting included) in this
    process, best of ``repeat`` (warm: compiled code loaded), with the time split by phase
    and the shooting's flights counted; and the CLI (``lvdyn trajectory --no-plots``, a new
    process) with an empty numba cache (cold: everything compiled) and then warm."""
    lc = load_config(ROOT / "configs" / "launcher.yaml")
    calls: list[tuple[float, float, float, float]] = []
    inner = FM._integrate

    def counted(fm, t0, t1, y0, rtol, *a, **k):
        s = time.perf_counter()
        out = inner(fm, t0, t1, y0, rtol, *a, **k)
        calls.append((t0, t1, rtol, time.perf_counter() - s))
        return out

    wall, res = best_time(lambda: traj.run(lc), repeat)
    FM._integrate = counted
    try:
        traj.run(lc)
    finally:
        FM._integrate = inner
    shoot = lc.config.analyses.trajectory.shooting_rtol
    shooting = [c for c in calls if c[2] == shoot]
    t_bo1 = res.payload[0].mission.t_bo1
    split = {"stage1_s": sum(c[3] for c in calls if c[2] != shoot and c[1] <= t_bo1 + 1e-9),
             "shooting_s": sum(c[3] for c in shooting),
             "upper_coast_burn_s": sum(c[3] for c in calls if c[2] != shoot and
                                       c[1] > t_bo1 + 1e-9)}
    n_seg = len({(c[0], c[1]) for c in shooting})
    out: dict = {"in_process_warm_s": wall, "split_s": split,
                 "shooting_flights": len(shooting) // max(n_seg, 1),
                 "shooting_segments_per_flight": n_seg,
                 "rhs_evaluations": res.payload[0].rhs_evaluations,
                 "orbit_km": [res.payload[0].orbit["perigee_altitude_m"] / 1e3,
                              res.payload[0].orbit["apogee_altitude_m"] / 1e3],
                 "inclination_deg": float(np.degrees(res.payload[0].orbit["inclination_rad"]))}
    lvdyn = str(Path(sys.executable).with_name("lvdyn"))
    with tempfile.TemporaryDirectory() as tmp:
        for label, env in (("cli_cold_s", {"NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}),
                           ("cli_warm_s", {"NUMBA_CACHE_DIR": str(Path(tmp) / "numba")})):
            t0 = time.perf_counter()
            subprocess.run([lvdyn, "trajectory", str(ROOT / "configs" / "launcher.yaml"),
                            "--out", str(Path(tmp) / "out"), "--quiet", "--no-plots"],
                           check=True, env={**os.environ, **env})
            out[label] = time.perf_counter() - t0
    print("full run", out)
    return out


def main() -> None:
    base = load_config(ROOT / "configs" / "launcher.yaml")
    rate = traj.fly(base, rtol=1e-7, stop_at_last_burnout=True).pitch_rate_deg_s
    lc = load_config(ROOT / "configs" / "launcher.yaml",
                     [f"mission.guidance.upper_pitch_rate_deg_s={rate!r}"])
    shipped = lc.config.analyses.trajectory.rtol

    spent = [0.0]
    inner = FM._integrate

    def timed(*a, **k):
        t0 = time.perf_counter()
        try:
            return inner(*a, **k)
        finally:
            spent[0] += time.perf_counter() - t0

    def run(rtol: float, method: str = "DOP853", atol: float | None = None,
            reference: bool = False, repeat: int = 1, integrator: str = "compiled"):
        """(position at the last solid burn-out, evaluations, best wall of ``fly``); the
        best time inside the integrators alone goes to ``integration_s[-1]``."""
        best, best_int = np.inf, np.inf
        FM._integrate = timed
        try:
            for _ in range(repeat):
                spent[0] = 0.0
                t0 = time.perf_counter()
                res = traj.fly(lc, rtol=rtol, method=method, stop_at_last_burnout=True,
                               atol=atol, reference=reference, integrator=integrator)
                best = min(best, time.perf_counter() - t0)
                best_int = min(best_int, spent[0])
        finally:
            FM._integrate = inner
        integration_s.append(best_int)
        return res.segments[-1].y[-1][0:3], res.rhs_evaluations, best

    integration_s: list[float] = []

    cost = rhs_cost(lc)
    ref, n_ref, _ = run(1e-12)
    ref_scipy, _, _ = run(1e-12, integrator="scipy")

    def err(pos) -> float:
        return float(np.linalg.norm(pos - ref))

    # one ascent flown with each right-hand side (the reference is slow: rtol 1e-7), both
    # by scipy's DOP853 (the fixed-step test is tests/unit/test_trajectory.py)
    pos_f, n_f, wall_f = run(1e-7, integrator="scipy")
    pos_r, n_r, wall_r = run(1e-7, reference=True, integrator="scipy")
    ascent = {"rtol": 1e-7, "integrator": "scipy DOP853",
              "compiled": {"rhs_evaluations": n_f, "wall_s": wall_f,
                           "position_error_m": err(pos_f)},
              "reference": {"rhs_evaluations": n_r, "wall_s": wall_r,
                            "position_error_m": err(pos_r)},
              "difference_m": float(np.linalg.norm(pos_f - pos_r)),
              "wall_ratio": wall_r / wall_f}
    print("ascent", ascent)

    rows = []
    for integrator in ("compiled", "scipy"):
        for rtol in (1e-6, 1e-7, 1e-8, shipped, 1e-10):
            pos, n, wall = run(rtol, integrator=integrator)
            rows.append({"method": "DOP853", "integrator": integrator, "rtol": rtol,
                         "rhs_evaluations": n, "wall_s": wall, "position_error_m": err(pos),
                         "shipped": rtol == shipped and integrator == "compiled"})
            print(rows[-1])
    pos, n, wall = run(1e-3, "RK45", atol=1e-6, integrator="scipy")
    rk45 = {"method": "RK45", "integrator": "scipy", "rtol": 1e-3, "atol": 1e-6,
            "rhs_evaluations": n, "wall_s": wall, "position_error_m": err(pos)}
    print(rk45)

    at_1m = {"DOP853 compiled": _bisect_1m(run, err, "DOP853", "compiled", integration_s)}
    for method in ("DOP853", "RK45", "LSODA"):
        at_1m[f"{method} scipy"] = _bisect_1m(run, err, method, "scipy", integration_s)
    for k, v in at_1m.items():
        print(k, "at 1 m", {kk: vv for kk, vv in v.items() if kk != "bisection"})
    ours = at_1m["DOP853 compiled"]["wall_s"]
    best = min((m for m in at_1m if m != "DOP853 compiled"), key=lambda m: at_1m[m]["wall_s"])
    shipped_row = next(r for r in rows if r["shipped"])
    whole = full_run()
    ratio = at_1m[best]["wall_s"] / ours
    best_int = min((m for m in at_1m if m != "DOP853 compiled"),
                   key=lambda m: at_1m[m]["integration_s"])
    ratio_int = at_1m[best_int]["integration_s"] / at_1m["DOP853 compiled"]["integration_s"]
    write("trajectory", {
        "problem": "6-DOF ascent of configs/launcher.yaml to the last solid burn-out",
        "reference": {"method": "DOP853", "integrator": "compiled", "rtol": 1e-12,
                      "rhs_evaluations": n_ref,
                      "scipy_at_1e-12_difference_m": err(ref_scipy)},
        "rhs_cost": cost,
        "ascent_reference_vs_compiled": ascent,
        "runs": rows + [rk45],
        "equal_accuracy": at_1m,
        "target_accuracy_m": TARGET_M,
        "accuracy_shipped_m": shipped_row["position_error_m"],
        "full_run": whole,
        "ratio": ratio,
        "ratio_note": f"best competitor ({best}) wall time at 1 m / the shipped path's "
                      "(compiled DOP853 loop) wall time at 1 m, all on the compiled "
                      "right-hand side; wall = the whole fly() to the last solid burn-out "
                      "(mission tables built from the beam model, ~0.1-0.2 s, included)",
        "ratio_integration_only": ratio_int,
        "ratio_integration_only_note": f"best competitor ({best_int}) / ours, the time "
                                       "inside the integrators alone",
        "target": 2.0,
        "agreement": shipped_row["position_error_m"],
        "met": bool(shipped_row["position_error_m"] < TARGET_M and ratio >= 2.0 and
                    min(cost["ratio"]) >= 20.0),
    })


if __name__ == "__main__":
    main()
