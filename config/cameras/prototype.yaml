# The prototype's camera (paper section IV: global shutter, 140 degrees, 60 fps), 752x480.
# NOMINAL, NOT CALIBRATED: f from the equidistant model r = f theta with 140 degrees across the
# width (307.76 px), no distortion terms. Replace with the output of `ros2 run camera_calibration
# cameracalibrator --pattern chessboard` (fisheye model) before trusting metric results.
# The undistorted image is pinhole with 100 degrees horizontal field of view (fx = 315.50),
# which keeps the centre sharp and crops the extreme periphery.
image_width: 752
image_height: 480
camera_name: prototype
camera_matrix:
  rows: 3
  cols: 3
  data: [307.7602, 0, 375.5, 0, 307.7602, 239.5, 0, 0, 1]
distortion_model: equidistant
distortion_coefficients:
  rows: 1
  cols: 4
  data: [0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [315.5015, 0.0, 375.5, 0.0, 0.0, 315.5015, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
