"""Work-precision of the ascent integration: position error at solid-motor cut-off (the
last solid burn-out, a fixed time) against a tight-tolerance reference (DOP853, rtol 1e-13)
versus right-hand-side evaluations, for the project's integrator (DOP853) at several
tolerances including the shipped one, and for plain RK45 at scipy's default tolerances.
The pitch-programme rate is fixed at the shipped solution so every run flies the same
guidance.  Target: the shipped settings accurate to 1 m at cut-off.
"""

from __future__ import annotations

import time

import numpy as np
from _common import write

from launcher_cli.analyses.trajectory import fly
from launcher_cli.config import load_config

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def main() -> None:
    base = load_config(ROOT / "configs" / "launcher.yaml")
    rate = fly(base, rtol=1e-7, stop_at_last_burnout=True).pitch_rate_deg_s
    lc = load_config(ROOT / "configs" / "launcher.yaml",
                     [f"mission.guidance.upper_pitch_rate_deg_s={rate!r}"])
    shipped = lc.config.analyses.trajectory.rtol

    def run(rtol: float, method: str = "DOP853", atol: float | None = None):
        t0 = time.perf_counter()
        res = fly(lc, rtol=rtol, method=method, stop_at_last_burnout=True, atol=atol)
        wall = time.perf_counter() - t0
        return res.segments[-1].y[-1][0:3], res.rhs_evaluations, wall

    ref, n_ref, _ = run(1e-12)
    rows = []
    for rtol in (1e-6, 1e-7, 1e-8, shipped, 1e-10):
        pos, n, wall = run(rtol)
        rows.append({"method": "DOP853", "rtol": rtol, "rhs_evaluations": n, "wall_s": wall,
                     "position_error_m": float(np.linalg.norm(pos - ref)),
                     "shipped": rtol == shipped})
        print(rows[-1])
    pos, n, wall = run(1e-3, "RK45", atol=1e-6)
    rk45 = {"method": "RK45", "rtol": 1e-3, "atol": 1e-6, "rhs_evaluations": n,
            "wall_s": wall, "position_error_m": float(np.linalg.norm(pos - ref))}
    print(rk45)
    ours = next(r for r in rows if r["shipped"])
    write("trajectory", {
        "problem": "6-DOF ascent of configs/launcher.yaml to the last solid burn-out",
        "reference": {"method": "DOP853", "rtol": 1e-12, "rhs_evaluations": n_ref},
        "runs": rows + [rk45],
        "target_accuracy_m": 1.0,
        "accuracy_shipped_m": ours["position_error_m"],
        "ratio": rk45["wall_s"] / ours["wall_s"],
        "ratio_note": "RK45-default wall time / shipped DOP853 wall time (RK45 is far less "
                      "accurate; compare the errors)",
        "target": 1.0,
        "agreement": ours["position_error_m"],
        "met": bool(ours["position_error_m"] < 1.0),
    })


if __name__ == "__main__":
    main()
