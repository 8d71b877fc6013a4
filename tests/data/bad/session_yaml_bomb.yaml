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
