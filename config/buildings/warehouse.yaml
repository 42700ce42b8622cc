# The warehouse as its operator knows it before the robot has seen it: the outline of its walls,
# world frame, metres (the frame's origin at the south-west corner, x east, z north). The vision
# graph's mapper (graphs/warehouse_vision.yaml) covers it from the start; the planner's
# footprint_* parameters can keep its paths within it. What is inside (racks, pallets) is for the
# robot to find.
footprint:
  min_x_m: 0
  min_z_m: 0
  max_x_m: 30
  max_z_m: 20
