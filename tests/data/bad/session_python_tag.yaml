# found by tests/fuzz: a tag PyYAML's safe loader has no constructor for (a traceback)
# A real (or emulated) BMS on the bench bus: the bench publishes the simulated pack current,
!!python/object:os.system
# voltage and cell temperature (BMS_PackMeas), reads the BMS's SOC and limits (BMS_Status,
# BMS_Limits), and the plant obeys the BMS's limits instead of its own tables.
# Here the BMS is emulated (node bms_emulator) so the session runs without hardware;
# delete that node and set buses.bench.spec to your interface (e.g. pcan:PCAN_USBBUS1,
# allow_tx: true) to put a real BMS in the loop.
format: xev-bench-session/1
name: BMS in the loop (emulated BMS, virtual bus)
step_ms: 10
buses:
  bench:
    spec: virtual:hil
nodes:
  estimator: {bus: bench, profile: ../dbc/c30_electric.yaml}
  plant: {bus: bench, plant: ../plants/c30_electric.yaml}
  dashboard: {bus: bench, commands: true}
  bms_emulator:
    kind: ecu
    bus: bench
    ecu: bms
    faults:
      - {kind: silence, at_s: 30, for_s: 2}
plant:
  battery: {source: external, ecu: bms}
  motor: simulated
ecus:
  bms:
    kind: bms
    dbc: ../dbc/ecu_bms.dbc
    bus: bench
    signals:                        # the shipped DBC's names (these are the defaults)
      soc_pct: BMS_Status.SOC
      max_discharge_w: BMS_Limits.MaxDischargePower
      max_charge_w: BMS_Limits.MaxChargePower
      pack_current_a: BMS_PackMeas.PackCurrent
      pack_voltage_v: BMS_PackMeas.PackVoltage
    supervision:
      recover_s: 2.0
      messages:
        BMS_Status: {timeout_ms: 60}     # 3 x 20 ms, the default made explicit
        BMS_Limits: {timeout_ms: 150}
