# C30 Range Extender (thesis A.1.1): series hybrid, the C30 Electric's drive plus an
# engine-generator set that starts below genset.soc_on and stops above genset.soc_off,
# running at its best-efficiency operating point (components/rex_genset_1l.yaml).
format: xev-bench-plant/1
name: C30 Range Extender (C30 Electric drive + 1.0 l genset)
components:
  motor: components/brusa_hsm1_motor.yaml
  inverter: components/brusa_inverter.yaml
  battery: components/enerdel_24kwh_battery.yaml
  transmission: components/c30e_reduction.yaml
  drag: components/c30e_axle_drag_100c.yaml
  genset: components/rex_genset_1l.yaml
chassis:
  mass_curb_kg: 1735
  mass_driver_kg: 155
  mass_extra_kg: 110          # ASSUMED: 1.0 l engine, generator, 30 l tank, exhaust, mounts
  wheel_radius_m: 0.3067
  wheel_inertia_kgm2: 3.2
  brake_force_max_n: 16000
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
genset:
  soc_on: 0.30
  soc_off: 0.40
