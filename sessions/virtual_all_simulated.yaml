# Everything simulated on one in-process virtual bus: estimator, plant (battery and motor
# simulated), dashboard and recorder. No external ECU, so no supervision.
format: xev-bench-session/1
name: all simulated
buses:
  main: virtual:demo
nodes:
  estimator: {bus: main, profile: ../dbc/c30_electric.yaml}
  plant: {bus: main, plant: ../plants/c30_electric.yaml}
  dashboard: {bus: main, commands: true}
  recorder: {bus: main, output: ../out/demo.blf}
plant:
  battery: simulated
  motor: simulated
