# The paper's SDRE-FOS example (Eqs. 39-41).  Our reading, not a citation: the Mracek and
# Cloutier pitch-plane benchmark (constants in REFERENCES.md, D-SDRE), states
# (alpha [rad], q [rad/s], Mach [1], gamma [rad]), fin deflection input [rad].
# Run: lvdyn sdre-fos-sim configs/sdre_benchmark.yaml
analyses:
  sdre_fos:
    plant: {kind: benchmark}
    initial_state: [0.1, 0.01, 2.5, -0.01]   # Eq. 39
    Q_diag: [100.0, 100.0, 23.0, 100.0]      # Eq. 40
    R: 6.0e3                                 # Eq. 41
    period_s: 0.02                           # T
    subintervals: 4                          # N (the observability index is 2)
    integration_step_s: 0.001                # RK4 step of the truth plant
    duration_s: 4.0
    outputs: [q, mach, gamma]                # rate gyro and navigation; alpha is not measured
    # the paper's law: regulation about the commanded trim (integral: false). For tracking
    # without steady-state error: integral: 1.0e4 (Mach and gamma then leave the Riccati
    # model; every aero case settles to 3e-5 rad, in about 5 s: duration_s: 8.0)
    command:                                 # commanded angle of attack
      time_s:    [0.0, 1.0, 2.5]
      alpha_rad: [0.1, 0.2, 0.05]
    actuator: {natural_frequency_rad_s: 150.0, damping_ratio: 0.7, max_deflection_deg: [20.0],
               max_rate_deg_s: 300.0}
    sensors: {noise_sigma: [1.0e-3, 1.0e-3, 1.0e-4], bias: [0.0, 0.0, 0.0]}
    seed: 1
    cases:                                   # the paper's Fig. 9: aerodynamics x1.5 and x0.5
      nominal: {aero_scale: 1.0}
      aero_150: {aero_scale: 1.5}
      aero_50: {aero_scale: 0.5}
      nominal_noise: {aero_scale: 1.0, noise: true}
