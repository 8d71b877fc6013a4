# On a live car during a test drive: estimator, dashboard and recorder listen on the car's
# bus and NOTHING is sent (listen_only: every node's transmit allow-list is empty, and the
# bus object itself refuses to send). The estimator's F_ext frames stay in the process.
format: xev-bench-session/1
name: live car, listen only
buses:
  car:
    spec: pcan:PCAN_USBBUS1
    bitrate: 500000
    listen_only: true
nodes:
  estimator: {bus: car, profile: ../dbc/c30_electric.yaml}
  dashboard: {bus: car}
  recorder: {bus: car, output: ../out/drive.blf}
