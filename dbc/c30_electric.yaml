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
format: xev-bench-profile/1
name: Volvo C30 Electric (Brusa drive), thesis logs N and S
kind: electric
dbc: c30_electric.dbc
mass_kg: 1890
wheel_radius_m: 0.3067
brake_c_nm_per_bar: 64.9
gear_ratio: 9.3
trans_eff: 0.965
signals:
  speed: ABS_VehSpd.VehSpd
  brake_pressure: ABS_Brake.BrkPress
  motor_torque: MCU_Torque.EmTrq
  motor_speed: MCU_Torque.EmSpd
  inv_voltage: MCU_DcBus.InvDcVolt
  inv_current: MCU_DcBus.InvDcCurr
  batt_voltage: BMS_Pack.BattVolt
  batt_current: BMS_Pack.BattCurr
  dcdc_voltage: DCDC_Status.DcdcHvVolt
  dcdc_current: DCDC_Status.DcdcHvCurr
  dcdc_lv_voltage: DCDC_Status.DcdcLvVolt
  soc: BMS_Soc.BattSOC
  dod: BMS_Soc.BattDOD
