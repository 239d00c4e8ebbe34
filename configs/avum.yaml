# The upper composite (AVUM with its two tanks and the payload) after fairing jettison and
# stage-3 separation: the vehicle of the slosh-stability analysis.
# Run: lvdyn hopf configs/avum.yaml
vehicle: vehicles/upper_composite.yaml

analyses:
  modes: {times_s: [0.0], n_modes: 3, element_length_m: 0.05}
