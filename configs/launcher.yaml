# The four-stage launcher: a mission naming its vehicle.  Run: lvdyn modes configs/launcher.yaml
vehicle: vehicles/small_solid.yaml

mission:
  launch_site: {latitude_deg: 5.236, longitude_deg: -52.775, altitude_m: 0.0,
                azimuth_deg: 352.0}          # Kourou [src: pad coordinates], northward SSO
  target_orbit: {apogee_altitude_m: 700.0e3, perigee_altitude_m: 700.0e3,
                 inclination_deg: 98.2}

analyses:
  modes:
    times_s: [0.0, 72.0, 110.0, 191.0, 320.0]   # lift-off, max qbar, burn-outs
    n_modes: 4
    element_length_m: 0.1
