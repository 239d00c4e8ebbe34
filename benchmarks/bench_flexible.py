"""The flexible stage 1 at speed, against scipy's ``solve_ivp`` at equal accuracy.

Problem: the flexible ascent of configs/launcher.yaml (``analyses.trajectory.model:
flexible``: four modes per plane, the two upper-module tanks, the 50 Hz computer) from
lift-off to stage-1 burn-out, the issue's item 4.  "Ours" is the shipped path: the sample
loop compiled whole (``physics.flight.flexible.fly_kernel``: sensors, filters, gains,
probes, delayed command and the RK4 between samples, ``steps_per_sample`` automatic:
h w <= 0.5 on the oscillators, h / tau <= 1 on the lags).  The competitors are scipy's
``solve_ivp`` (DOP853, RK45) on the same compiled right-hand side, one call per half
sample (the held command changes at the delay's fraction of a sample), the same computer.

Accuracy: against the same loop with RK4 at eight times the steps, the position error at
burn-out [m] and the largest fin-deflection difference over the flight [rad].  Equal
accuracy: for each scipy method the largest rtol of 1e-2, 1e-3, ... whose two errors are
both at most ours (atol = rtol times 1 km, 1 m/s, then 1e-2 for every angle and rate),
its time best of three as ours (the rtol search one run each).  The scipy right-hand side
is the same compiled kernel with its arguments built once (``FlexModel.kernel_args``);
At rtol 1e-2 DOP853 already takes about one step per half sample (14 evaluations a
call: the held command's switches restart it each time), so a looser rtol would not make
it cheaper.  ``ratio`` = the best competitor's
integration time at equal accuracy / ours (target 5); the whole flexible stage 1 (the
flight points, modes and pendulums at 23 times, then the loop) warm must take at most 20 s
(the issue's).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from _common import best_time, write

from launcher_cli.config import load_config
from launcher_cli.model import ascent as ASC
from launcher_cli.model.flexible import integrate, prepare_flexible
from launcher_cli.model.flight_model import Flight, ThrustSchedule, build_mission
from launcher_cli.physics.flight.guidance import AscentLaw

ROOT = Path(__file__).resolve().parents[1]
TARGET_RATIO = 5.0
TARGET_WALL_S = 20.0


def problem():
    lc = load_config(ROOT / "configs" / "launcher.yaml", ["analyses.trajectory.model=flexible"])
    cfg = lc.config
    ms = build_mission(cfg, lc.where)
    st = cfg.analyses.trajectory
    fl = Flight(ms, st.rtol, None, "DOP853", st.max_step_s, False)
    g = cfg.mission.guidance
    law = AscentLaw(g.vertical_rise_s, g.vertical_rise_s + g.kick_duration_s,
                    float(np.radians(g.pitch_kick_deg)), ms.y_plane)
    t_rel, y0 = ASC.release(ms)
    fm = fl.model(law, ms.tables, ThrustSchedule(ms.thrust, ms.thrust_table))
    sol, yy = fl.integrate(fm, t_rel, ms.t_bo1, y0)

    def state_of(t: float):
        return np.asarray(sol.sol(t))

    def prepare():
        return prepare_flexible(cfg, fm, state_of, t_rel, ms.t_bo1, y0, lc.where)

    return prepare


def errors(run, ref) -> tuple[float, float]:
    return (float(np.linalg.norm(run.y[-1, 0:3] - ref.y[-1, 0:3])),
            float(np.abs(run.y[:, 13:15] - ref.y[:, 13:15]).max()))


def main() -> None:
    prepare = problem()
    prepare()                                   # warm the numba cache
    t_prep, pb = best_time(prepare, 2)
    t_ours, ours = best_time(lambda: integrate(pb), 3)
    fine = prepare()
    fine.n_sub = 8 * pb.n_sub
    ref = integrate(fine)
    e_ours = errors(ours, ref)
    size = ours.layout.size
    scale = np.full(size, 1e-2)
    scale[0:3], scale[3:6] = 1e3, 1.0
    rows, at_equal = [], {}
    for method in ("DOP853", "RK45"):
        for rtol in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
            t = time.perf_counter()
            run = integrate(pb, method, rtol, rtol * scale)
            dt = time.perf_counter() - t
            e = errors(run, ref)
            row = {"method": method, "rtol": rtol, "seconds": dt, "rhs_evaluations": run.nfev,
                   "position_error_m": e[0], "fin_error_rad": e[1]}
            rows.append(row)
            print(row, flush=True)
            if e[0] <= e_ours[0] and e[1] <= e_ours[1]:
                # timed as ours is: best of three
                dt = min(dt, best_time(lambda m=method, r=rtol: integrate(
                    pb, m, r, r * scale), 2)[0])
                at_equal[method] = row | {"seconds": dt, "best_of": 3}
                break
    best = min(at_equal, key=lambda m: at_equal[m]["seconds"]) if at_equal else None
    ratio = at_equal[best]["seconds"] / t_ours if best else float("inf")
    wall = t_prep + t_ours
    write("flexible", {
        "problem": "flexible stage 1 of configs/launcher.yaml (4 modes per plane, 2 tanks, "
                   "50 Hz computer), lift-off to stage-1 burn-out",
        "samples": len(pb.times), "steps_per_sample": pb.n_sub,
        "ours": {"integration_s": t_ours, "prepare_s": t_prep, "wall_s": wall,
                 "rhs_evaluations": ours.nfev, "position_error_m": e_ours[0],
                 "fin_error_rad": e_ours[1]},
        "reference": {"method": "RK4", "steps_per_sample": fine.n_sub},
        "runs": rows,
        "equal_accuracy": at_equal,
        "ratio": ratio,
        "ratio_note": f"best scipy method at equal accuracy ({best}) integration time / "
                      "ours, the same right-hand side and sample loop",
        "target": TARGET_RATIO,
        "agreement": e_ours[0],
        "met": bool(ratio >= TARGET_RATIO and wall <= TARGET_WALL_S),
    })


if __name__ == "__main__":
    main()
