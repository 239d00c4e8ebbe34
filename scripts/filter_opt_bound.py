"""Can any PD gains with any bending filter meet the margins requirements on a slice?

A necessary-condition check behind the README's "lvdyn filter-opt" verdict on the shipped
vehicle (not part of the analysis).  Per slice of ``analyses.margins``, over a grid of the
slice's PD gains (multiples of the shipped ``vehicle.autopilot.gains``) with unit filters:

1. the rigid-body requirements no filter can buy (aero GM >= 6 dB, PM >= 30 deg, rigid GM
   >= 6 dB, closed-loop stable), by ``margins.evaluate`` of the rigid loop (no modes, no
   slosh) at the nominal case and the two aerodynamic corners (normal-force slope and control
   effectiveness at -+ their vertex, the cases that bound mu_alpha / mu_c);
2. for the gains that pass, the attenuation |F| the -6 dB bending requirement needs: every
   bending mode's band (``mode_band``) over those cases x the bending sweep (-15, 0, +15 %),
   ``A(w) = max(0, |L_unfiltered| + 6 dB)``;
3. the phase lag at the highest rigid crossover of the ideal minimum-phase filter whose
   gain is exactly ``-A(w)`` (unit elsewhere), by Bode's gain-phase integral
   ``phi(w0) = (1/pi) int d ln|F|/du ln coth(|u|/2) du``, ``u = ln(w/w0)`` (REFERENCES.md,
   C-BODE).  C2 allows 10 deg; what it costs also comes off the phase margin.

Printed: per slice the gains with the most slack ``min(10 - lag, PM - lag - 30)`` [deg].

    .venv/bin/python scripts/filter_opt_bound.py [configs/launcher.yaml] [TIMES e.g. 51,72]
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from launcher_cli.analyses import margins as M
from launcher_cli.config import load_config
from launcher_cli.model.flight_point import flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.pitch_loop import disperse, loop

CORNERS = [{}, {"normal_force_slope": 0.3, "control_effectiveness": -0.3},
           {"normal_force_slope": -0.3, "control_effectiveness": 0.3}]
SWEEP = (-0.15, 0.0, 0.15)


def ideal_lag_deg(need_db: np.ndarray, w: np.ndarray, w0: float) -> float:
    """Lag [deg] at ``w0`` of the minimum-phase filter with gain ``-need_db`` on ``w``."""
    u = np.log(w)
    a = -need_db / 20 * np.log(10)
    kern = np.log(1 / np.tanh(np.abs(u - np.log(w0)) / 2 + 1e-300))
    return float(-np.degrees(np.trapezoid(np.gradient(a, u) * kern, u) / np.pi))


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else "configs/launcher.yaml"
    loaded = load_config(path)
    cfg, st = loaded.config, loaded.config.analyses.margins
    q = st.requirements
    conds, _ = M.conditions_for(loaded)
    only = ({float(x) for x in sys.argv[2].split(",")} if len(sys.argv) > 2 else None)
    conds = [c for c in conds if only is None or c.time in only]
    pts = flight_points(cfg, conds, st.n_modes, st.element_length_m, False)
    rig = flight_points(cfg, conds, 0, st.element_length_m, False)
    assert cfg.vehicle is not None
    length = M.vehicle_length(cfg.vehicle)
    w = np.geomspace(0.05, 2000.0, 20000)
    grid = np.geomspace(0.25, 2.0, 10)
    for fp, fr in zip(pts, rig, strict=True):
        ap0 = replace(autopilot_at(cfg, fp), attitude_filter=(), rate_filter=())
        best = None
        for sa in grid:
            for sr in grid:
                ap = replace(ap0, attitude_gain=ap0.attitude_gain * sa,
                             rate_gain=ap0.rate_gain * sr)
                reps = [M.evaluate(fr, ap, c, length, st, st.drift, False).report
                        for c in CORNERS]
                if not all(r.stable and np.isfinite(r.phase_margin)
                           and r.phase_margin >= q.phase_margin_deg
                           and not (np.isfinite(r.aero_gain_margin)
                                    and r.aero_gain_margin < q.aero_gain_margin_db)
                           and not (np.isfinite(r.rigid_gain_margin)
                                    and r.rigid_gain_margin < q.rigid_gain_margin_db)
                           for r in reps):
                    continue
                pm = min(r.phase_margin for r in reps)
                wc = max(r.crossover_omega for r in reps)
                need = np.zeros_like(w)
                for c in CORNERS:
                    for b in SWEEP:
                        fpd = disperse(fp, {**c, **({"bending_frequency": b} if b else {})},
                                       length)
                        g = 20 * np.log10(np.abs(loop(fpd, ap, st.drift).response(w)))
                        for m in fpd.modes:
                            band = ((w >= m.omega / (1 + st.mode_band))
                                    & (w <= m.omega * (1 + st.mode_band)))
                            need = np.maximum(need, np.where(
                                band, np.maximum(g - q.mode_peak_gain_db, 0.0), 0.0))
                lag = ideal_lag_deg(need, w, wc)
                slack = min(10.0 - lag, pm - lag - q.phase_margin_deg)
                if best is None or slack > best[0]:
                    best = (slack, lag, pm, wc, sa, sr, float(need.max()))
        if best is None:
            print(f"t = {fp.time:5.1f} s: no gains x{grid[0]:.2f}-{grid[-1]:.2f} meet the "
                  "rigid requirements at every corner", flush=True)
            continue
        slack, lag, pm, wc, sa, sr, need = best
        print(f"t = {fp.time:5.1f} s: best slack {slack:+6.1f} deg at ka x{sa:.2f} kr x{sr:.2f}"
              f": crossover up to {wc:.2f} rad/s, rigid PM {pm:.1f} deg, bending needs up to "
              f"{need:.1f} dB, ideal filter lag {lag:.1f} deg", flush=True)


if __name__ == "__main__":
    main()
