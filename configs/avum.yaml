# The upper composite (AVUM with its two tanks and the payload) after fairing jettison and
# stage-3 separation: the vehicle of the slosh-stability analysis.
# Run: lvdyn hopf configs/avum.yaml
vehicle: vehicles/upper_composite.yaml

analyses:
  modes: {times_s: [0.0], n_modes: 3, element_length_m: 0.05}
  hopf:
    grid: 41
    # the paper's 1-2-3 plan: drain tank 2 (fuel) first, then tank 1 (oxidiser), at the
    # engine's mass flow 2450 N / (315 s g0) = 0.79 kg/s: 203 kg in 256 s, then 230 kg
    # (2/3 of the oxidiser) in 290 s.  1 and 3 are stable; the path crosses the locus twice
    # on its way from 1 to 2 (stable - unstable - stable, the paper's Fig. 6).
    path:
      - {eps: [0.9, 0.9], duration_s: 0.0}      # 1: as loaded
      - {eps: [0.9, 0.0], duration_s: 256.0}    # 2: tank 2 empty
      - {eps: [0.3, 0.0], duration_s: 290.0}    # 3: a third of tank 1 left
    initial_slosh_rad: [0.01, 0.01]
