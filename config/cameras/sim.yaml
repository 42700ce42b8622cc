# The simulated camera of camera_sim at its defaults: 640x480 pinhole, 90 degrees horizontal field
# of view, square pixels, principal point at the image centre, no distortion. camera_sim derives
# these from its parameters; plugins/camera_sim/test_camera_sim.cpp checks that this file agrees.
image_width: 640
image_height: 480
camera_name: sim
camera_matrix:
  rows: 3
  cols: 3
  data: [320.00000000000006, 0, 319.5, 0, 320.00000000000006, 239.5, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [320.00000000000006, 0.0, 319.5, 0.0, 0.0, 320.00000000000006, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
