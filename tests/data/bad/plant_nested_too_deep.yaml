# 70 levels of nesting (a recursive walker of the tree fails near 1000; the bench stops at 64)
deep: [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]
# Volvo C30 Electric (2011): Brusa 82 kW machine, EnerDel 24 kWh nominal / 22.7 kWh usable pack,
# fixed-ratio reduction. Component files live in ../../../plants/components/ (swap one line to change one part).
format: xev-bench-plant/1
name: C30 Electric (Brusa 82 kW, EnerDel 24 kWh)
components:
  motor: ../../../plants/components/brusa_hsm1_motor.yaml
  inverter: ../../../plants/components/brusa_inverter.yaml
  battery: ../../../plants/components/enerdel_24kwh_battery.yaml
  transmission: ../../../plants/components/c30e_reduction.yaml
  drag: ../../../plants/components/c30e_axle_drag_100c.yaml
chassis:
  mass_curb_kg: 1735          # thesis Table 4.2 (trafikverket.se)
  mass_driver_kg: 155         # thesis A.1.1 simulates the logged car at 1890 kg: 1735 curb + driver and logger
  wheel_radius_m: 0.3067      # 205/55R16 dynamic radius, thesis A.1.1
  wheel_inertia_kgm2: 3.2     # four 16" steel wheels with 205/55 tyres, ~0.8 kg·m² each (ASSUMED)
  brake_force_max_n: 16000    # total friction braking force at full pedal, ~0.9 g at 1890 kg (ASSUMED)
driver:
  kp_per_radps: 1.0           # pedal per rad/s of wheel-speed error
  ki_per_rad: 2.0             # pedal per rad of integrated wheel-speed error
motor:
  torque_scale: 1.0
  regen_soc_full: 0.85        # full regeneration at or below this SOC ...
  regen_soc_none: 0.90        # ... none at or above 90 % (thesis A.2), linear between
battery:
  soc_initial: 0.9
  cell_temp_c: 25             # thesis A.2: cell temperature fixed at 25 °C
