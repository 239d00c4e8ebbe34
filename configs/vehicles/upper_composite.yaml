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
