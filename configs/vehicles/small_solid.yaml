# A Vega-class small solid launcher: three solid stages in series and a liquid upper module,
# attitude control by grid fins (stage 1) and lateral jets (upper module), as in the paper.
# Public figures from REFERENCES.md, D-VEHICLE ([src] ESA Vega fact sheet: ~30 m,
# 3 m, ~137 t; [approx] stage figures from Avio/encyclopedia sources, one consistent set).
# Axis: x [m] from the nose tip at lift-off, positive aft; z down; pitch positive nose up.
# Stages are listed bottom first (stage1 burns first); stations stay measured from the nose.
name: small solid launcher (Vega-class)

fairing:                        # ~0.5 t, 2.6 m diameter [approx]
  mass_kg: 500.0
  jettison_time_s: 215.0        # near 110 km, during the stage-3 burn
  structure:
    station_m:            [0.0, 1.5, 5.5]
    mass_per_length_kg_m: [40.0, 90.0, 110.0]
    EI_N_m2:              [5e+07, 5e+08, 1e+09]
    shear_stiffness_N:    [5.0e7, 2.0e8, 3.0e8]

payload: {mass_kg: 1500.0, cg_station_m: 4.5, pitch_inertia_kg_m2: 1200.0,
          roll_inertia_kg_m2: 600.0}   # ~1500 kg to 700 km SSO [src: ASI]

upper_module: avum_module.yaml

point_masses:                   # the rest of the AVUM dry mass (550 kg)
  - {name: avum_avionics, part: AVUM, station_m: 5.8, mass_kg: 120.0}
  - {name: avum_jets_and_lines, part: AVUM, station_m: 6.9, mass_kg: 80.0}
  - {name: avum_engine, part: AVUM, station_m: 7.1, mass_kg: 80.0, rotary_inertia_kg_m2: 5.0}

stages:
  - name: stage1                # P80-class [approx]: 3.0 m, 11.7 m, 88 t propellant, 7.4 t inert
    forward_station_m: 18.7
    length_m: 11.7
    diameter_m: 3.0
    inert_mass_kg: 7400.0
    propellant_mass_kg: 88000.0
    grain: {forward_station_m: 19.2, aft_station_m: 29.6}
    motor:
      isp_vac_s: 280.0
      nozzle_exit_area_m2: 2.75   # expansion ratio 16, exit ~1.87 m
      separation_delay_s: 4.0
      thrust_vac_N:               # ~3.0 MN max vacuum, ~2.2 MN mean; impulse = m_p Isp g0
        time_s:   [0.0, 1.0, 10.0, 40.0, 70.0, 95.0, 105.0, 110.0]
        thrust_N: [0.512e6, 2.6627e6, 2.6627e6, 2.3554e6, 2.253e6, 2.0482e6, 1.0241e6, 0.0]
    structure:                  # filament-wound case; the forward metre is the 1.9/3.0 m adapter
      station_m:            [18.7, 19.7, 30.4]
      mass_per_length_kg_m: [500.0, 640.0, 640.0]
      EI_N_m2:              [1e+09, 3.75e+09, 3.75e+09]
      shear_stiffness_N:    [6.0e8, 1.5e9, 1.5e9]
  - name: stage2                # Zefiro-23-class [approx]: 1.9 m, 7.5 m, 24 t, 1.9 t inert
    forward_station_m: 11.2
    length_m: 7.5
    diameter_m: 1.9
    inert_mass_kg: 1900.0
    propellant_mass_kg: 24000.0
    motor: {isp_vac_s: 287.0, burn_time_s: 77.0, nozzle_exit_area_m2: 1.2,
            ignition_delay_s: 1.0, separation_delay_s: 10.0}
    structure:
      station_m:            [11.2, 18.7]
      mass_per_length_kg_m: [253.33, 253.33]
      EI_N_m2:              [8.75e+08, 8.75e+08]
      shear_stiffness_N:    [6.0e8, 6.0e8]
  - name: stage3                # Zefiro-9-class [approx]: 1.9 m, 3.9 m, 10.5 t, 0.9 t inert
    forward_station_m: 7.3
    length_m: 3.9
    diameter_m: 1.9
    inert_mass_kg: 900.0
    propellant_mass_kg: 10500.0
    motor: {isp_vac_s: 295.0, burn_time_s: 119.0, nozzle_exit_area_m2: 0.9,
            ignition_delay_s: 12.0, separation_delay_s: 10.0}
    structure:
      station_m:            [7.3, 11.2]
      mass_per_length_kg_m: [230.77, 230.77]
      EI_N_m2:              [7.5e+08, 7.5e+08]
      shear_stiffness_N:    [5.0e8, 5.0e8]

aerodynamics:                   # Atlas-Centaur tables as an analog [approx]
  reference_area_m2: 7.069      # pi (3.0 m)^2 / 4
  mach:                         [0.0, 0.8, 1.1, 2.0, 3.5, 5.0]
  axial_coefficient:            [0.37, 0.40, 0.77, 0.50, 0.30, 0.28]
  normal_force_slope_per_rad:   [3.2, 3.3, 3.8, 4.2, 4.6, 4.6]
  centre_of_pressure_station_m: [12.0, 12.5, 13.0, 12.0, 11.0, 11.0]   # ahead of the CG

effectors:
  grid_fins: {station_m: 29.8, count: 4, area_m2: 2.0, normal_force_slope_per_rad: 3.0,
              max_deflection_deg: 20.0, max_rate_deg_s: 60.0,
              actuator: {natural_frequency_rad_s: 70.0, damping_ratio: 0.7, delay_s: 0.02}}
  lateral_jets: {station_m: 6.9, thrust_N: 300.0, interaction_factor: 0.9, roll_arm_m: 1.0,
                 time_constant_s: 0.02, delay_s: 0.01}

sensors:                        # the fin-phase autopilot's sensors (REFERENCES.md, D-CASES)
  # two inertial units, on stage 1's case (20.25 m, 1.55 m aft of its forward end) and
  # stage 2's forward skirt (11.5 m), blended so that the first bending mode's slopes cancel
  # at every margins slice: w = Z1'(20.25) / (Z1'(20.25) - Z1'(11.5)) from lvdyn modes on
  # this beam. Of the station pairs on the parts attached through the fin phase, this one's
  # blend leaves the least second-mode slope (at most 0.0018 rad/m; a single unit at the
  # first mode's slope node, 17.0 m, saw 0.055 and the first mode at -0.002..+0.020). The
  # flight software blends attitude and rate with the same schedule (the attitude is the
  # integral of the blended rate). The sensors leave with stages 1 and 2: a pitch loop
  # (margins, filter-opt) after stage-1 separation is exit 2.
  imu:
    station_m: 20.25
    blend:
      station_m: 11.5
      time_s: [20.0, 30.0, 40.0, 51.0, 60.0, 72.0, 85.0, 100.0]
      weight: [0.317, 0.324, 0.333, 0.343, 0.353, 0.37, 0.397, 0.46]
  # the rate gyros of the same two units, blended alike
  rate_gyro:
    station_m: 20.25
    bandwidth_rad_s: 300.0
    blend:
      station_m: 11.5
      time_s: [20.0, 30.0, 40.0, 51.0, 60.0, 72.0, 85.0, 100.0]
      weight: [0.317, 0.324, 0.333, 0.343, 0.353, 0.37, 0.397, 0.46]

autopilot:
  upper_module:                 # jets aft of the CG (as in upper_composite.yaml)
    attitude_gain_N_m_per_rad: 1500.0
    rate_gain_N_m_s_per_rad: 450.0
    actuator_time_constant_s: 0.1
  sample_rate_hz: 50.0
  computation_delay_s: 0.01
  # the gain schedule and filters lvdyn filter-opt designed for this vehicle (README "lvdyn
  # filter-opt"): every margins case with four bending modes and every filter-opt design
  # case (slices x dispersion vertices x bending sweep) meets every requirement, and C2
  # holds (0.8 deg of lag at the rigid crossovers, 0.32 dB). The gains come from the
  # free-gains runs (their first start: the pole placement K_a = (w^2 + mu_alpha) / mu_c,
  # K_r = 2 zeta sqrt(K_a mu_c - mu_alpha) / mu_c, w = 2.5 rad/s, zeta = 0.7, on the
  # ascent's mu_alpha(t), mu_c(t), rescaled per slice for bending-filter room:
  # scripts/filter_opt_bound.py, REFERENCES.md C-BODE), the 51 s attitude gain +1 % for the
  # aero gain margin; 105 s (no design slice) holds the 100 s values. The filters are the
  # result of configs/launcher.yaml's analyses.filter_opt design run (lvdyn filter-opt
  # configs/launcher.yaml repeats it). The attitude gain exceeds mu_alpha / mu_c
  # (REFERENCES.md, D-PITCH).
  # 4.5-16 s (issue 23 item 2): the schedule used to hold its 20 s gains from the start of
  # the fin phase (4.48 s, 30 m/s), where mu_c is 20x smaller, and every verdict vehicle
  # failed there (phase margin -24.6 deg). Those four points come from the gain design of
  # docs/filter-opt.md "The gain schedule below 20 s" (filter-opt's closest objective,
  # gain_points_s, design slices 4.6-19 s off margins' grid), rounded to 6 digits: every
  # rigid-body requirement is met in every margins case from 4.48 to 20 s.
  gains:
    time_s:   [4.5, 8.0, 12.0, 16.0, 20.0, 30.0, 40.0, 51.0, 60.0, 72.0, 85.0, 100.0, 105.0]
    attitude: [39.0005, 26.0941, 17.3, 11.5, 7.11897, 6.92723, 7.03286, 6.20145, 6.73172,
               9.10576, 4.86386, 7.4228, 7.4228]
    rate:     [89.9471, 39.2099, 16.7, 10.7, 9.0716, 3.57152, 2.70962, 2.35083, 2.66635,
               3.58513, 6.12706, 8.43142, 8.43142]
  filters:
    attitude: [{wn_rad_s: 143.274, zeta_n: 0.940608, wd_rad_s: 129.897, zeta_d: 0.636259}]
    rate:     [{wn_rad_s: 96.3809, zeta_n: 0.72376, wd_rad_s: 182.04, zeta_d: 1.34744},
               {wn_rad_s: 106.899, zeta_n: 0.975166, wd_rad_s: 28.5894, zeta_d: 0.285725}]

dispersions:                    # the uncertainty model of the field: REFERENCES.md, D-CASES
  # structure (finite-element model): each sensor unit's slope and the effector's
  # displacement of each mode on its own, +-20 % (one draw and vertex per unit and mode:
  # a blend that cancels a mode does not cancel in flight); the bending frequencies +-15 %,
  # searched for their worst value (31 points); damping down to half its value
  sensor_slope:          {kind: uniform, range_fraction: 0.2}
  effector_displacement: {kind: uniform, range_fraction: 0.2}
  bending_frequency:     {kind: search, range_fraction: 0.15, search_points: 31}
  structural_damping:    {kind: uniform, range_fraction: 0.5}
  # mass properties: mass 2 % (1 sigma), CG +-0.5 % of the length, inertia +-5 %
  mass:                  {kind: normal, sigma_fraction: 0.02}
  cg:                    {kind: uniform, range_fraction: 0.005}
  pitch_inertia:         {kind: uniform, range_fraction: 0.05}
  # slosh: frequency +-10 %, damping +-50 %, sloshing mass +-20 %
  slosh_frequency:       {kind: uniform, range_fraction: 0.1}
  slosh_damping:         {kind: uniform, range_fraction: 0.5}
  slosh_mass:            {kind: uniform, range_fraction: 0.2}
  # aerodynamics: C_N_alpha +-30 %, centre of pressure +-1 % of the length, C_A +-20 %
  normal_force_slope:    {kind: uniform, range_fraction: 0.3}
  centre_of_pressure:    {kind: uniform, range_fraction: 0.01}
  axial_force:           {kind: uniform, range_fraction: 0.2}
  # effector and computer: control effectiveness +-30 %, actuator bandwidth +-20 %, the
  # loop's pure delay +-20 %
  control_effectiveness: {kind: uniform, range_fraction: 0.3}
  actuator_bandwidth:    {kind: uniform, range_fraction: 0.2}
  delay:                 {kind: uniform, range_fraction: 0.2}
