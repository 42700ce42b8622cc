# Geometry of the three-wheeled omni-directional robot (TOMR). SI units.
# Wheels numbered as in the paper's eq. 6 (its rows 1, 2, 3; the drives are wired so).
robot:
  name: tomr-prototype
wheel:
  radius_m: 0.03           # r: the paper's 60 mm omni wheel (section IV)
  count: 3
  first_angle_rad: -1.0471975511965976  # alpha_1 = -pi/3; wheels at -60, 60, 180 degrees from x_R
  # Motor limit after the gearbox (318 rpm): r phi'_max = 1 m/s. The paper gives no motor speed.
  max_speed_rad_per_s: 33.333333333333336
  # Slip relative to the wheel's speed, a Gauss-Markov process: the simulator's, and the one the
  # Kalman filter models (plugins/kalman_filter/README.md, "Wheel slip").
  slip_stddev: 0.02
  slip_correlation_time_s: 0.5
body:
  center_to_wheel_m: 0.20  # L: distance from the robot centre to each wheel contact point
  footprint_radius_m: 0.30 # radius of the circle that contains the whole body
  height_m: 0.50           # top of the body above the floor: anything lower is in its way
camera:
  height_m: 0.30           # optical centre above the floor (centre of the disc, level, looking ahead)
planning:
  # Cells closer than this to an obstacle are blocked for the planner: the footprint (0.30 m)
  # plus half a cell's diagonal (0.07 m at 0.1 m cells, since paths run through cell centres)
  # plus a few centimetres for tracking error.
  inflation_radius_m: 0.40
# The simulated pose sensor of graphs/warehouse_sim.yaml (a stand-in for VO): white noise on x, z
# and theta, for robot_sim and for the filter that fuses it.
pose_sensor:
  noise_m: 0.01
  noise_rad: 0.01
  rate_hz: 60.0
# The wheel drives on CAN (plugins/omni_drive, docs/stm32-drive-protocol.md,
# docs/cia402-drive-protocol.md): the paper's STM32 board, or three CiA 402 drives.
drives:
  protocol: stm32          # stm32 | cia402
  encoder_counts_per_rev: 65536
  first_node_id: 1         # CiA 402: wheels 1-3 are nodes 1-3
  velocity_units_per_rad_per_s: 10430.378350470453  # CiA 402: counts/s, 65536 counts per turn
  command_timeout_s: 0.05  # no fresh command from the controller (100 Hz): wheels to zero
  feedback_timeout_s: 0.005  # five missed 1 kHz feedback frames: safe stop
  heartbeat_timeout_s: 0.05  # five missed 10 ms status / heartbeat messages: safe stop
  board_watchdog_timeout_s: 0.05  # the board's own: the host silent this long, motors stop
