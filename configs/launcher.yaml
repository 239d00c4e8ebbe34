# The four-stage launcher: a mission naming its vehicle.  Run: lvdyn modes configs/launcher.yaml
vehicle: vehicles/small_solid.yaml

mission:
  launch_site: {latitude_deg: 5.236, longitude_deg: -52.775, altitude_m: 0.0,
                azimuth_deg: 348.3}          # Kourou [src: pad coordinates]; Earth-relative
  # azimuth for i = 98.2 deg: inertial sin(b) = cos(i)/cos(lat) -> 351.8 deg, less the
  # pad's 463 m/s eastward velocity against ~7.5 km/s -> 348.3 deg
  target_orbit: {apogee_altitude_m: 700.0e3, perigee_altitude_m: 700.0e3,
                 inclination_deg: 98.2}
  # pitch-over at 1.09 deg/s: the fin loop (vehicle.autopilot.gains, rate gain 39.2 s at
  # 8 s) peaks at 9.8 deg of the fins' 20 deg at t = 9.0 s (14 deg in 6 s saturated
  # them for 7 s); 24 deg in all gives the gravity turn that reaches the target orbit
  guidance: {vertical_rise_s: 8.0, pitch_kick_deg: 24.0, kick_duration_s: 22.0,
             pitch_rate_bounds_deg_s: [-0.6, 0.1]}   # rate solved for the target apogee
  attitude_control: {natural_frequency_rad_s: 3.0, damping_ratio: 0.8}   # jet phase

analyses:
  margins:                      # the whole fin phase (default slices: every 2 s or closer
    n_modes: 4                  # from 30 m/s to stage-1 burn-out, refined near the limits)
  filter_opt:                   # the design run of the shipped filters (README, lvdyn filter-opt)
    times_s: [20.0, 30.0, 40.0, 51.0, 60.0, 72.0, 85.0, 100.0]   # design slices (max qbar at 51 s)
    # from unit filters (every section w_n = w_d, zeta_n = zeta_d; unfiltered, 73 of the 136
    # margins slice-cases fail, 10 unstable) to the first design meeting every requirement;
    # the filters only are free, so the ascent the design sees is the one the vehicle flies.
    # lvdyn filter-opt (and benchmarks/bench_filter_opt.py) run it as written; make report
    # warm-starts it from its result, the vehicle's filters, with no search (REPORT_SETS in
    # scripts/analyses.py): the shipped filters come back bit for bit, checked on every case
    initial: {attitude: [], rate: []}   # padded with unit sections to N = 1
    popsize: 6
    maxiter: 25
    polish_maxiter: 10
    stop_when_feasible: true      # the design problem: the first design meeting every requirement
  modes:
    times_s: [0.0, 72.0, 110.0, 191.0, 320.0]   # lift-off, max qbar, burn-outs
    n_modes: 4
    element_length_m: 0.1
  sdre_fos:                     # SDRE-FOS on the launcher's rigid pitch plane at max qbar
    plant: {kind: launcher, at: max_qbar}       # flight point from the ascent ('trajectory',
                                                 # or --trajectory FILE); fins, actuator and
                                                 # aerodynamics from the vehicle
    initial_state: [0.0, 15.0, 0.0]             # theta [rad], drift velocity [m/s] (a gust:
                                                 # alpha = z'/V ~ 0.03 rad), q [rad/s]
    Q_diag: [100.0, 1.0e-4, 100.0]
    R: 2000.0
    integral: true                              # integral of the attitude error
    period_s: 0.02                              # T = the fin actuator's 20 ms delay
    subintervals: 4
    integration_step_s: 0.001
    duration_s: 5.0
    outputs: [theta, q]                         # INS attitude and rate gyro
    command: {time_s: [0.0, 2.5], theta_rad: [0.0, 0.01]}
