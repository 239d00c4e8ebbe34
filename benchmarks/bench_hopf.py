"""Work-precision of the Hopf locus: continuation versus a brute-force grid + contouring.

Shipped AVUM (configs/avum.yaml).  The grid evaluates max Re(lambda) on N x N points and
interpolates its zero contour (contourpy, as matplotlib's contour); the continuation traces
the branches at several tolerances.  The locus error of either is measured against the
converged curve: each point (a contour vertex, a continuation point) is projected on
Re lambda = 0 by Newton to 1e-13 with the nearby branch's tracked eigenvalue.  The grid's
cost at an error of 1e-7 is extrapolated from its measured error-versus-spacing power law.
Target: at 1e-7, >= 20x fewer eigen-evaluations for the continuation.
"""

from __future__ import annotations

import time

import contourpy
import numpy as np
from _common import write

from launcher_cli.analyses.hopf import build_slosh_vehicle
from launcher_cli.config import load_config
from launcher_cli.physics.continuation import ContinuationError, newton_point
from launcher_cli.physics.hopf import HopfCounter, find_locus, hopf_test_function, max_real

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
TARGET_ERR = 1e-7


def _project_error(g, pts, branches, n_max=150):
    """Max over points of the distance to the union of the exact curves: Newton from the
    point onto each branch (with that branch's nearest tracked eigenvalue), the nearest
    result counts."""
    idx = np.linspace(0, len(pts) - 1, min(n_max, len(pts))).astype(int)
    worst = 0.0
    for p in pts[idx]:
        best = np.inf
        for br in branches:
            bp = np.array(br.points)
            k = int(np.argmin(np.linalg.norm(bp - p, axis=1)))
            if np.linalg.norm(bp[k] - p) > 0.1:
                continue
            try:
                u, _, _, _ = newton_point(g, p, None, br.tokens[k], 1e-13, max_iter=30)
            except ContinuationError:
                continue
            best = min(best, float(np.linalg.norm(u - p)))
        if np.isfinite(best):
            worst = max(worst, best)
    return worst


def main() -> None:
    lc = load_config(ROOT / "configs" / "avum.yaml")
    sv = build_slosh_vehicle(lc.config, lc.where)
    st = lc.config.analyses.hopf
    g = hopf_test_function(sv)
    # reference: the converged continuation
    ref = find_locus(sv, st.seed_grid, 1e-12, st.step, st.max_step, st.min_step, 4000)

    cont = []
    for tol in (1e-5, 1e-7, 1e-9):
        c = HopfCounter()
        t0 = time.perf_counter()
        loc = find_locus(sv, st.seed_grid, tol, st.step, st.max_step, st.min_step, 4000, c)
        wall = time.perf_counter() - t0
        pts = np.concatenate([np.array(b.points) for b in loc.branches])
        err = _project_error(g, pts, ref.branches)
        cont.append({"tolerance": tol, "evaluations": c.evaluations, "wall_s": wall,
                     "locus_error": err, "branches": len(loc.branches)})
        print("continuation", cont[-1])

    grid = []
    for n in (11, 21, 41, 81, 161):
        e = np.linspace(0.0, 1.0, n)
        t0 = time.perf_counter()
        z = np.array([[max_real(sv, np.array([a, b])) for a in e] for b in e])
        wall = time.perf_counter() - t0
        lines = contourpy.contour_generator(e, e, z).lines(0.0)
        pts = np.concatenate([ln for ln in lines if len(ln)]) if lines else np.zeros((0, 2))
        err = _project_error(g, pts, ref.branches)
        grid.append({"n": n, "spacing": 1.0 / (n - 1), "evaluations": n * n,
                     "wall_s": wall, "locus_error": err})
        print("grid", grid[-1])

    h = np.array([r["spacing"] for r in grid])
    err = np.array([r["locus_error"] for r in grid])
    slope, icpt = np.polyfit(np.log(h[1:]), np.log(err[1:]), 1)
    h_need = float(np.exp((np.log(TARGET_ERR) - icpt) / slope))
    n_need = 1.0 / h_need + 1
    grid_evals = n_need**2
    per_eval = grid[-1]["wall_s"] / grid[-1]["evaluations"]
    ok = [r for r in cont if r["locus_error"] <= TARGET_ERR]
    ours = min(ok, key=lambda r: r["evaluations"]) if ok else cont[-1]
    write("hopf", {
        "problem": "Hopf locus of configs/avum.yaml over the (eps1, eps2) square",
        "target_accuracy": TARGET_ERR,
        "continuation": cont, "grid": grid,
        "grid_error_order": float(slope),
        "grid_points_per_axis_needed": n_need,
        "grid_evaluations_needed": grid_evals,
        "continuation_evaluations": ours["evaluations"],
        "evaluation_ratio": grid_evals / ours["evaluations"],
        "ratio": grid_evals * per_eval / ours["wall_s"],
        "target": 20.0,
        "agreement": grid[-1]["locus_error"],
        "met": bool(grid_evals / ours["evaluations"] >= 20.0),
    })


if __name__ == "__main__":
    main()
