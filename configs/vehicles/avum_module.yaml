# AVUM-class liquid upper module (N2O4/UDMH), shared by the full launcher and the upper
# composite.  Stations x [m] from the nose tip of the lift-off vehicle, positive aft.
# Figures: REFERENCES.md, D-AVUM [approx]:
# 370-580 kg propellant, engine 2.2-2.45 kN, Isp ~315 s, dry 0.4-0.7 t; NTO 1440 kg/m^3,
# UDMH 791 kg/m^3.  Two tanks along the axis (our planar reading of the paper's Fig. 3).
name: AVUM
forward_station_m: 5.5
length_m: 1.8
diameter_m: 2.2
dry_mass_kg: 550.0            # = structure (270 kg) + point masses (280 kg), checked to 1 %
engine: {thrust_N: 2450.0, isp_s: 315.0}
structure:
  station_m:            [5.5, 7.3]
  mass_per_length_kg_m: [150.0, 150.0]
  EI_N_m2:              [1.25e+09, 1.25e+09]
  shear_stiffness_N:    [4.0e8, 4.0e8]
tanks:                           # loaded 0.9 full: 345 + 203 = 548 kg
  - name: oxidiser               # NTO, 1440 kg/m^3, capacity 383 kg
    radius_m: 0.55
    height_m: 0.28
    bottom_station_m: 6.4
    density_kg_m3: 1440.0
    kinematic_viscosity_m2_s: 2.9e-7   # N2O4 at 20 C
    fill_fraction: 0.9
  - name: fuel                   # UDMH, 791 kg/m^3, capacity 225 kg
    radius_m: 0.55
    height_m: 0.3
    bottom_station_m: 5.9
    density_kg_m3: 791.0
    kinematic_viscosity_m2_s: 6.2e-7   # UDMH at 20 C
    fill_fraction: 0.9
