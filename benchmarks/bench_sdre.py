"""Per-control-step cost of the SDRE-FOS update on the benchmark plant, against the obvious
loop, in one run; and throughput of many Monte Carlo cases advanced together.

Ours: ``SdreFosController.update`` (one small-matrix exponential for both rates and the FOS
blocks, Hewer-Newton Riccati warm-started from the extrapolated gain, FOS gains for the
plant's states given the modelled actuator's, the rank test of RANK_TOL).  Obvious: scipy
``expm`` at T and at Delta, ``solve_discrete_are``, the gain, and the same FOS gains.  Both
along the same 200 estimated states of a nominal closed-loop run; gains compared to 1e-9.
Target: >= 10x faster per step.

Each side is timed under the machine's default BLAS threads and under one thread and taken at
its best (``ratio``): the obvious loop is LAPACK calls on 6 x 6 matrices, which a threaded
OpenBLAS can run many times slower than a single thread (thread wake-ups, worse on a loaded
machine); both settings are recorded (``per_threads``), with the BLAS in use
(``environment``, see ``_common.py``).  Ours calls no BLAS in its warm step (the compiled
kernel is explicit loops) but its cold first step does (slycot).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as sla
from _common import best_time, best_time_threads, write

from launcher_cli.analyses.sdre_fos import build_problem
from launcher_cli.config import load_config
from launcher_cli.physics.plants import MissileBenchmark
from launcher_cli.physics.sdre import (
    FosMatrices,
    dare_newton,
    expm_small,
    fos_gains_partial,
    gain,
)
from launcher_cli.physics.sdre_sim import (
    SdreFosController,
    sdrefos_step,
    simulate_sdre_fos,
)

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def obvious_step(a, b, c, q, r, period, n_sub, n_est):
    n, m = a.shape[0], b.shape[1]
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = a, b
    e_slow = sla.expm(aug * period)
    e_fast = sla.expm(aug * period / n_sub)
    gg, hh = e_slow[:n, :n], e_slow[:n, n:]
    g, h = e_fast[:n, :n], e_fast[:n, n:]
    c0 = np.vstack([c @ np.linalg.matrix_power(g, j) for j in range(n_sub)])
    d0 = np.vstack([c @ sum((np.linalg.matrix_power(g, i) @ h for i in range(j)),
                            np.zeros((n, m))) for j in range(n_sub)])
    p = sla.solve_discrete_are(gg, hh, q, r)
    k = np.linalg.solve(r + hh.T @ p @ hh, hh.T @ p @ gg)
    ly, lu, lk = fos_gains_partial(FosMatrices(g, h, gg, hh, c0, d0), n_est)
    return k, ly, lu, lk


def main() -> None:
    pb = build_problem(load_config(ROOT / "configs" / "sdre_benchmark.yaml"))
    # the shipped controller: the actuator in its model, 6 states (alpha, q, M, gamma, delta,
    # delta rate)
    plant = pb.nominal
    rec = simulate_sdre_fos(MissileBenchmark(), plant, pb.x0, 4.0, pb.command, pb.ctl,
                            pb.truth)
    states = rec.estimate
    mats = [plant.sdc(x) for x in states]
    ctl, q, r = pb.ctl, pb.ctl.q, pb.ctl.r

    def ours():
        c = SdreFosController(ctl)
        return np.array([c.update(a, b, q, r)[0] for a, b in mats])

    def obvious():
        n_est = ctl.c.shape[1] if ctl.n_est is None else ctl.n_est
        return np.array([obvious_step(a, b, ctl.c, q, r, ctl.period, ctl.n_sub, n_est)[0]
                         for a, b in mats])

    ours()                                   # warm-up (numba's compiled kernel loaded)
    tim_ours, k_ours = best_time_threads(ours, 15)
    tim_obv, k_obv = best_time_threads(obvious, 3)
    t_ours, t_obv = tim_ours["best_s"], tim_obv["best_s"]
    steps = len(mats)
    agreement = float(np.max(np.abs(k_ours - k_obv) / np.abs(k_obv).max()))

    # Monte Carlo throughput: M cases' controller updates advanced together (batched)
    rng = np.random.default_rng(0)
    through = []
    n, m = len(pb.state_names), 1
    for n_cases in (1, 16, 256):
        xs = states[rng.integers(0, steps, n_cases)] * (1 + 0.05 * rng.standard_normal(
            (n_cases, n)))
        ab = [plant.sdc(x) for x in xs]
        a = np.array([v[0] for v in ab])
        b = np.array([v[1] for v in ab])
        k0 = np.array([sdrefos_step(a[i], b[i], ctl, None, q, r)[0] for i in range(n_cases)])

        def batched(a=a, b=b, k0=k0, n_cases=n_cases):
            aug = np.zeros((n_cases, n + m, n + m))
            aug[:, :n, :n] = a * (ctl.period / ctl.n_sub)
            aug[:, :n, n:] = b * (ctl.period / ctl.n_sub)
            e = expm_small(aug)
            en = np.linalg.matrix_power(e, ctl.n_sub)
            _, kk, ok = dare_newton(en[:, :n, :n], en[:, :n, n:], q, r, k0)
            return kk, ok

        t_b, (kk, ok) = best_time(batched, 5)
        ref = np.array([gain(*_gh(a[i], b[i], ctl), r, sla.solve_discrete_are(
            *_gh(a[i], b[i], ctl), q, r)) for i in range(min(n_cases, 16))])
        through.append({"cases": n_cases, "seconds_per_step": t_b,
                        "case_steps_per_second": n_cases / t_b,
                        "all_converged": bool(ok.all()),
                        "agreement": float(np.max(np.abs(kk[:len(ref)] - ref)) /
                                           np.abs(ref).max())})
        print(through[-1])
    write("sdre", {
        "problem": f"SDRE-FOS update, Mracek-Cloutier benchmark with the actuator modelled, "
                   f"{n} states (FOS rebuilds {ctl.n_est or n}, the actuator's from the "
                   f"commands), 1 input, N = {ctl.n_sub}",
        "steps": steps,
        "time_per_step_ours_s": t_ours / steps,
        "time_per_step_obvious_s": t_obv / steps,
        "ratio": t_obv / t_ours,
        "threads_ours": tim_ours["best_threads"],
        "threads_obvious": tim_obv["best_threads"],
        "per_threads": {lab: {"time_per_step_ours_s": tim_ours["seconds"][lab] / steps,
                              "time_per_step_obvious_s": tim_obv["seconds"][lab] / steps,
                              "ratio": tim_obv["seconds"][lab] / tim_ours["seconds"][lab]}
                        for lab in tim_ours["seconds"]},
        "target": 10.0,
        "agreement": agreement,
        "agreement_target": 1e-9,
        "monte_carlo_throughput": through,
        "met": bool(t_obv / t_ours >= 10.0 and agreement < 1e-9),
        "timestamp": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    })


def _gh(a, b, ctl):
    n, m = a.shape[0], b.shape[1]
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = a * ctl.period, b * ctl.period
    e = sla.expm(aug)
    return e[:n, :n], e[:n, n:]


if __name__ == "__main__":
    main()
