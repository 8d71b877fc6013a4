# found by tests/fuzz: aliases of aliases, 10^9 values to a walker of the tree (hung the loader)
lol0: &l0 [x, x, x, x, x, x, x, x, x, x]
lol1: &l1 [*l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0]
lol2: &l2 [*l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1]
lol3: &l3 [*l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2]
lol4: &l4 [*l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3]
lol5: &l5 [*l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4]
lol6: &l6 [*l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5]
lol7: &l7 [*l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6]
lol8: &l8 [*l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7]
# Logged-vehicle profile of the Volvo C30 Electric (thesis logs N and S). Schema: README, section data.
# mass_kg: 1890 kg as driven (curb 1735 kg + driver + logger), thesis A.1.1; wheel_radius_m 0.3067 m (A.1.1,
#   tyre 205/55R16: 0.316 m unloaded, 0.3067 m is 97.1 % of it).
# brake_c_nm_per_bar: total brake torque of the four wheels per bar of master-cylinder pressure, from the
#   C1-platform brakes (ASSUMED dimensions): front single-piston calipers 57 mm (A = 2.552e-3 m^2), 278 mm discs,
#   effective pad radius 0.114 m; rear 38 mm pistons (1.134e-3 m^2), 280 mm discs, 0.120 m; pad mu = 0.38, two
#   pad faces per disc, no pressure proportioning below the knee:
#   c = 2*(2*0.38*255.2 N*0.114 m) + 2*(2*0.38*113.4 N*0.120 m) = 44.2 + 20.7 = 64.9 Nm/bar
#   (a 1 g stop of 1890 kg at 0.3067 m needs 5.69 kNm = 88 bar, the usual 80-100 bar of a hard stop).
# gear_ratio: 9.3, the single-speed reduction of plants/components/c30e_reduction.yaml (no public source;
#   derived there from the 130 km/h top speed, the machine's speed limit and 0-50 km/h in 4.0 s).
# trans_eff: 0.965, the constant cog efficiency of eq. 4.9 (mean of the reduction's efficiency table 50-120 rad/s).
# trans_eff_curve: the reduction's efficiency vs wheel speed, plants/components/c30e_reduction.yaml (the same car's
#   reduction the plant simulates; lower at crawl, where oil shear dominates); it overrides trans_eff.
# driveline_drag: wheel-axle drag (bearings, seals, CV joints, residual pad drag) downstream of the motor-torque
#   signal, at 100 degC, from plants/components/c30e_axle_drag_100c.yaml (the C30 Electric's axle-drag data; on a
#   car of your own: a spin-down test on a chassis dyno with the motor unpowered).
# brake_pushout_bar: 0.3 bar, the push-out (cut-in) pressure of the C1-platform hydraulic brakes: below it the
#   pistons only take up the pad clearance (0.2-0.5 bar is usual for sliding-caliper disc brakes).
# loss_maps: the Brusa machine's and inverter's loss maps (plants/components), for the self-calibration of the
#   motor-torque signal's gain from the inverter's DC power V*I (bench.estimator.offline.MotorGainCalibrator).
#   No torque_gain here: the gain is fitted from each log, not taken from anywhere else.
# inertia_kgm2: the rotating parts the body mass leaves out. drive: Brusa HSM1 rotor 0.035 + reduction input 0.006
#   (plants/components/brusa_hsm1_motor.yaml, c30e_reduction.yaml); wheels: four 205/55R16 steel wheels with tyres,
#   0.9 each (typical for the size; ASSUMED).
format: xev-bench-profile/1
name: Volvo C30 Electric (Brusa drive), thesis logs N and S
kind: electric
dbc: ../../../dbc/c30_electric.dbc
mass_kg: 1890
wheel_radius_m: 0.3067
brake_c_nm_per_bar: 64.9
inertia_kgm2:
  wheels: 3.6
  drive: 0.041
gear_ratio: 9.3
trans_eff: 0.965
trans_eff_curve:
  wheel_speed_radps: [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0]
  efficiency: [0.912, 0.9538, 0.9651, 0.9676, 0.9676, 0.9669, 0.966, 0.965, 0.964, 0.963, 0.962, 0.961, 0.96, 0.959]
driveline_drag:
  wheel_speed_radps: [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0]
  torque_nm: [0.0, 1.01, 1.24, 1.49, 1.76, 2.05, 2.36, 2.69, 3.04, 3.41, 3.8, 4.21, 4.64, 5.09]
brake_pushout_bar: 0.3
loss_maps:
  motor: ../plants/components/brusa_hsm1_motor.yaml
  inverter: ../plants/components/brusa_inverter.yaml
signals:
  speed: ABS_VehSpd.VehSpd
  brake_pressure: ABS_Brake.BrkPress
  motor_torque: MCU_Torque.EmTrq
  motor_speed: MCU_Torque.EmSpd
  inv_voltage: MCU_DcBus.InvDcVolt
  inv_current: MCU_DcBus.InvDcCurr
  batt_voltage: BMS_Pack.BattVolt
  batt_current: BMS_Pack.BattCurr
  batt_temp: BMS_Pack.BattTempMax
  dcdc_voltage: DCDC_Status.DcdcHvVolt
  dcdc_current: DCDC_Status.DcdcHvCurr
  dcdc_lv_voltage: DCDC_Status.DcdcLvVolt
  soc: BMS_Soc.BattSOC
  dod: BMS_Soc.BattDOD
