"""Each bending coupling term's effect on the shipped loop (docs/margins.md, "Model terms
and uncertainty"): the first mode's peak gain and the rigid margins of the continuous loop
at one slice with the term off and on, and the one-unit slope error of the blend.

    .venv/bin/python scripts/model_terms_effect.py [configs/launcher.yaml] [51.0]
"""

from __future__ import annotations

import sys
from dataclasses import replace

from launcher_cli.analyses.stability import evaluate, vehicle_length
from launcher_cli.config import load_config
from launcher_cli.model.conditions import conditions_for
from launcher_cli.model.flight_point import flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.pitch_loop import unit_key


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else "configs/launcher.yaml"
    t = float(sys.argv[2]) if len(sys.argv) > 2 else 51.0
    loaded = load_config(path, [f"analyses.margins.times_s=[{t}]"])
    cfg = loaded.config
    st = cfg.analyses.margins
    conds, _ = conditions_for(loaded)
    fp = flight_points(cfg, conds, st.n_modes, st.element_length_m, st.slosh)[0]
    ap = autopilot_at(cfg, fp)
    length = vehicle_length(cfg.vehicle)
    none = dict(thrust_follower=False, bending_aerodynamics=False, slosh_bending=False,
                imu_anti_alias=None, gyro_anti_alias=None)
    rows = [("all four off (the previous model)", replace(fp, **none), {})]
    for key, label in (("thrust_follower", "thrust follower only"),
                       ("bending_aerodynamics", "bending aerodynamics only"),
                       ("slosh_bending", "slosh-bending only")):
        rows.append((label, replace(fp, **{**none, key: True}), {}))
    rows.append(("anti-alias filters only", replace(
        fp, **{**none, "imu_anti_alias": fp.imu_anti_alias,
               "gyro_anti_alias": fp.gyro_anti_alias}), {}))
    rows.append(("all on (shipped)", fp, {}))
    rows.append(("all on, unit imu 1st-mode slope +15 %", fp,
                 {unit_key(fp.imu_units[0], "bending_1"): 0.15}))
    print(f"t = {t:g} s, {path}: continuous loop (sampled in brackets)")
    print("| model | bending_1 peak [dB] | aero GM [dB] | rigid GM [dB] | PM [deg] | stable |")
    print("|---|---|---|---|---|---|")
    for label, f, vals in rows:
        ev = evaluate(f, ap, vals, length, st, st.drift, discrete=True)
        r, d = ev.report, ev.discrete
        def both(get, fmt="{:.1f}", r=r, d=d):
            a = get(r)
            b = get(d) if d is not None else float("nan")
            return f"{fmt.format(a)} ({fmt.format(b)})"
        print(f"| {label} | {both(lambda x: x.mode_peak_gain_db.get('bending_1', float('nan')))}"
              f" | {both(lambda x: x.aero_gain_margin)} | {both(lambda x: x.rigid_gain_margin)}"
              f" | {both(lambda x: x.phase_margin)} | {r.stable} ({d.stable if d else ''}) |")


if __name__ == "__main__":
    main()
