# A Volvo V60 body with the C30 Electric's powertrain (thesis A.1.1 "V60 with the electric
# powertrain of the C30"). F_ext comes from the log (it already holds the body's aerodynamic,
# rolling and grade loads), so the V60's Cd·A and rolling coefficient are NOT parameters of the
# plant; what the plant uses of the body is its own mass, wheel radius and inertias.
format: xev-bench-plant/1
name: V60 body with the C30 Electric powertrain
components:
  motor: components/brusa_hsm1_motor.yaml
  inverter: components/brusa_inverter.yaml
  battery: components/enerdel_24kwh_battery.yaml
  transmission: components/c30e_reduction.yaml
  drag: components/c30e_axle_drag_100c.yaml
chassis:
  mass_curb_kg: 1865          # ASSUMED: V60 D2 (~1560 kg) plus the C30's electric-conversion delta (1735 - 1428 kg)
  mass_driver_kg: 155         # same driver and logger as the C30 runs
  wheel_radius_m: 0.3120      # 215/55R16 dynamic radius (0.3215 m unloaded, ~3 % tyre deflection)
  wheel_inertia_kgm2: 3.6     # four 16" wheels with 215/55 tyres, ~0.9 kg·m² each (ASSUMED)
  brake_force_max_n: 17000
driver:
  kp_per_radps: 1.0
  ki_per_rad: 2.0
motor:
  torque_scale: 1.0
  regen_soc_full: 0.85
  regen_soc_none: 0.90
battery:
  soc_initial: 0.9
  cell_temp_c: 25
