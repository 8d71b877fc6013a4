# An inverter controller in the loop on a SocketCAN bus (vcan0 here; can0 with allow_tx for a
# real one): the bench sends the torque request (INV_TrqReq) and the rig state (INV_RigState),
# the plant uses the inverter's actual torque, speed and DC current instead of its motor model.
format: xev-bench-session/1
name: inverter controller in the loop
buses:
  rig:
    spec: vcan0
    listen_before_tx_s: 1.0
nodes:
  plant: {bus: rig, plant: ../plants/c30_electric.yaml}
  recorder: {bus: rig, output: ../out/inverter_hil.blf}
  inverter_emulator: {kind: ecu, bus: rig, ecu: inv}
plant:
  battery: simulated
  motor: {source: external, ecu: inv}
ecus:
  inv:
    kind: inverter
    dbc: ../dbc/ecu_inverter.dbc
    bus: rig
    supervision:
      recover_s: 1.0
