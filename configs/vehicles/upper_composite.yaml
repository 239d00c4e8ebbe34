# Upper composite: payload on the AVUM-class module (see avum_module.yaml).  Stations are
# those of the full launcher: x [m] from the lift-off nose tip, positive aft.
name: upper composite (AVUM + payload)
payload: {mass_kg: 1500.0, cg_station_m: 4.5, pitch_inertia_kg_m2: 1200.0,
          roll_inertia_kg_m2: 600.0}
upper_module: avum_module.yaml
point_masses:
  - {name: avum_avionics, part: AVUM, station_m: 5.8, mass_kg: 120.0}
  - {name: avum_jets_and_lines, part: AVUM, station_m: 6.9, mass_kg: 80.0}
  - {name: avum_engine, part: AVUM, station_m: 7.1, mass_kg: 80.0, rotary_inertia_kg_m2: 5.0}
effectors:
  lateral_jets: {station_m: 6.9, thrust_N: 300.0, interaction_factor: 0.9, roll_arm_m: 1.0,
                 time_constant_s: 0.02}
sensors:
  imu: {station_m: 5.8}
autopilot:
  upper_module:                  # jets aft of the CG; lag of pulse modulation and computation
    attitude_gain_N_m_per_rad: 1500.0
    rate_gain_N_m_s_per_rad: 450.0
    actuator_time_constant_s: 0.1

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
