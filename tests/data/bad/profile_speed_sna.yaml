# Logged-vehicle profile of the Volvo C30 D2 DRIVe (thesis logs N1, N2, S1, S2). Schema: README, section data.
# mass_kg: 1490 kg as logged: thesis 5.1.2 gives F_r = 190 N at f_r = 0.013 on the flat, 190/(0.013*9.81) = 1490 kg
#   (curb 1428 kg, Table 4.1, + driver + logger).
# wheel_radius_m: tyre 195/45R15 (thesis 4.2.2): unloaded 15*25.4/2 + 0.45*195 = 278.3 mm; rolling radius taken
#   at the same 97.07 % of unloaded as the C30 Electric's 0.3067 m of 316.0 mm: 0.2701 m.
# brake_c_nm_per_bar: the same C1-platform brakes as the C30 Electric (see c30_electric.yaml): 64.9 Nm/bar.
# gear_ratios, final_drive: thesis Table 4.1 (B6 D2 manual). There is no gear signal on the bus.
# trans_eff: 0.97, the gearbox losses of thesis Table 5.4 (2.9-3.4 % of engine power); the propulsion-torque
#   signal does not include them.
# The ECM's torque signals (EngTrq, and PropTrq = EngTrq x engine/wheel speed ratio) are crankshaft torque net of the
# alternator and AC (thesis 4.7): every loss after the crank is missing from them, so the profile names them:
# driveline_drag: wheel-axle drag at the wheels (bearings, seals, CV joints, residual pad drag), 1.5 Nm + 0.02 Nm per
#   rad/s, and gearbox_drag: the B6 gearbox's spin (churning) loss at its input shaft while a gear is in,
#   0.5 Nm + 0.002 Nm per rad/s. Source: the C30 D2 of the synthetic logs (bench/synth/diesel.py, the car's data as
#   a spin-down test on a chassis dyno would give it: wheels driven with the engine off, in neutral and in gear).
#   trans_eff (above) stays the load-dependent part (thesis Table 5.4).
# brake_pushout_bar: 0.3 bar, the push-out pressure of the same C1-platform brakes (see c30_electric.yaml).
# No torque_gain: the ECM's crank-torque calibration is not known from any data this profile may use.
# inertia_kgm2: the rotating parts the body mass leaves out (typical values for the parts; ASSUMED): drive: crankshaft
#   + dual-mass flywheel of a 1.6 l diesel, 0.20; wheels: four 195/45R15 wheels with tyres, 0.75 each; gearbox_input:
#   the B6 gearbox's input shaft with the clutch disc, 0.015.
format: xev-bench-profile/1
name: Volvo C30 D2 DRIVe (1.6 diesel, 6-speed manual), thesis logs N1 N2 S1 S2
kind: diesel
dbc: speed_sna.dbc
mass_kg: 1490
wheel_radius_m: 0.2701
brake_c_nm_per_bar: 64.9
inertia_kgm2:
  wheels: 3.0
  drive: 0.20
  gearbox_input: 0.015
gear_ratios: [3.727, 2.048, 1.258, 0.919, 0.738, 0.622]
final_drive: 3.611
trans_eff: 0.97
driveline_drag:
  wheel_speed_radps: [0.0, 150.0]
  torque_nm: [1.5, 4.5]
gearbox_drag:
  input_speed_radps: [0.0, 600.0]
  torque_nm: [0.5, 1.7]
brake_pushout_bar: 0.3
signals:
  speed: ABS_VehSpd.VehSpd
  brake_pressure: ABS_Brake.BrkPress
  prop_torque: ECM_PropTrq.PropTrq
  clutch: ECM_Status.ClutchPedalSw
  engine_speed: ECM_Engine.EngSpd
  engine_torque: ECM_Engine.EngTrq
  fuel: ECM_Fuel.FuelCons
