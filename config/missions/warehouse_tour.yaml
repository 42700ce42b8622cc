# Goals of graphs/warehouse_sim.yaml, in order; world frame, metres and radians.
# The robot starts at the loading bay (2.0, 1.5) facing +x (see the robot_sim node).
goals:
  - {name: aisle 1, x_m: 10.0, z_m: 5.25}
  - {name: aisle 3, x_m: 19.0, z_m: 12.25}
  - {name: staging, x_m: 27.0, z_m: 17.0}
  - {name: home, x_m: 2.0, z_m: 1.5}
