# bad: signals.speed has cycle_ms -20
format: xev-bench-profile/1
name: Volvo C30 Electric, cycle_ms -20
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
signals:
  speed: {message: ABS_VehSpd, signal: VehSpd, cycle_ms: -20}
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
