# The real robot: the paper's prototype (section IV) with our drives. One global-shutter camera
# on V4L2, direct VO, the occupancy grid built as it goes, A*, Fig. 4 tracking, the Kalman filter
# fusing VO with the wheel encoders, and the three motors on CAN (can0) through omni_drive.
# Everything comes from config/: the geometry and the drives (robot.yaml), the camera's
# calibration (cameras/prototype.yaml), the goals (missions/).
#
# Check (here, with no camera or CAN): build/bin/omniflow check graphs/prototype.yaml
# Run (on the robot, as a member of the video group, with can0 up at 1 Mbit/s):
#   sudo ip link set can0 up type can bitrate 1000000 restart-ms 100
#   build/bin/omniflow run graphs/prototype.yaml --record run.mcap
# The CAN controller's restart-ms is what brings the bus back after a bus-off; omni_drive then
# resumes on its own (plugins/omni_drive/README.md).
omniflow: 1
description: The prototype TOMR - V4L2 camera, direct VO, grid mapping, A*, Fig. 4 tracking, Kalman filter, drives on can0.

scheduler:
  mode: realtime
  base_rate_hz: 1000     # the drives' and the filter's rate
  duration_s: 0          # until the mission is done, or Ctrl-C
  seed: 7
  threads: 2             # the control loop, and a worker for localisation, mapping and planning

nodes:
  - name: mission
    plugin: mission
    rate_hz: 100
    deadline_s: 0
    params:
      goals: ../config/missions/warehouse_tour.yaml
      report_png: prototype.png
      goal_timeout_s: 600  # as graphs/warehouse_vision.yaml: legs on a map being built are long

  # Goal, cancel, stop and resume from DDS (an operator's RViz or `omniflow monitor`), checked
  # against the map being built; a source, so a steered run replays from its log.
  - name: remote
    plugin: remote_commands
    rate_hz: 100
    deadline_s: 0
    source: true

  - name: camera
    plugin: camera_v4l2
    rate_hz: 100           # at or above the camera's fps, to take every frame
    deadline_s: 0.002
    group: localisation
    params:
      device: /dev/video0
      calibration: ../config/cameras/prototype.yaml
      fps: 60

  - name: vo
    plugin: direct_vo
    trigger: image
    deadline_s: 0.015
    group: localisation
    params:
      planar_motion: true
      # The simulated tour's heading from the building's lines is left off until the real
      # building's axes are measured against the world frame (manhattan_axes_yaw_rad).
      manhattan_heading: false
      camera_height_m: {file: ../config/robot.yaml, key: camera.height_m}
      origin_x_m: 2.0        # where the robot is switched on: the world frame's loading bay
      origin_z_m: 1.5
      origin_theta_rad: 0.0
      wheel_radius_m: {file: ../config/robot.yaml, key: wheel.radius_m}
      center_to_wheel_m: {file: ../config/robot.yaml, key: body.center_to_wheel_m}
      first_wheel_angle_rad: {file: ../config/robot.yaml, key: wheel.first_angle_rad}

  - name: mapper
    plugin: grid_mapper
    rate_hz: 20
    deadline_s: 0.05
    group: mapping
    params:
      resolution_m: 0.1
      max_height_m: {file: ../config/robot.yaml, key: body.height_m}

  - name: planner
    plugin: planner
    rate_hz: 20            # looks at each new map for a path it blocks (replan_blocked_path)
    deadline_s: 0.05
    group: mapping
    params:
      # As graphs/warehouse_vision.yaml, where these were measured (plugins/grid_mapper/README.md).
      algorithm: astar
      replan_blocked_path: true
      replan_lookahead_m: 2.0
      clearance_m: 1.0
      clearance_cost: 1.0
      unknown_is_blocked: false
      unknown_near_blocked_m: 0.5
      unknown_near_blocked_min_cells: 3
      goal_tolerance_m: 0.5
      goal_approach_m: 5.0      # a goal the map blocks: drive toward it, and look again
      start_tolerance_m: 1.0
      inflation_radius_m: {file: ../config/robot.yaml, key: planning.inflation_radius_m}

  - name: controller
    plugin: omni_controller
    rate_hz: 100
    deadline_s: 0
    params:
      wheel_radius_m: {file: ../config/robot.yaml, key: wheel.radius_m}
      center_to_wheel_m: {file: ../config/robot.yaml, key: body.center_to_wheel_m}
      first_wheel_angle_rad: {file: ../config/robot.yaml, key: wheel.first_angle_rad}
      max_wheel_speed_rad_per_s: {file: ../config/robot.yaml, key: wheel.max_speed_rad_per_s}

  # The drives: the hardware, so replay feeds the measured wheel speeds from the log.
  - name: drive
    plugin: omni_drive
    rate_hz: 1000
    deadline_s: 0
    source: true
    params:
      protocol: {file: ../config/robot.yaml, key: drives.protocol}
      bus: can0
      command_timeout_s: {file: ../config/robot.yaml, key: drives.command_timeout_s}
      feedback_timeout_s: {file: ../config/robot.yaml, key: drives.feedback_timeout_s}
      heartbeat_timeout_s: {file: ../config/robot.yaml, key: drives.heartbeat_timeout_s}
      first_node_id: {file: ../config/robot.yaml, key: drives.first_node_id}
      velocity_units_per_rad_per_s: {file: ../config/robot.yaml, key: drives.velocity_units_per_rad_per_s}

  - name: filter
    plugin: kalman_filter
    rate_hz: 1000
    deadline_s: 0
    params:
      start_at_initial_pose: true
      initial_x_m: 2.0
      initial_z_m: 1.5
      initial_theta_rad: 0.0
      wheel_radius_m: {file: ../config/robot.yaml, key: wheel.radius_m}
      center_to_wheel_m: {file: ../config/robot.yaml, key: body.center_to_wheel_m}
      first_wheel_angle_rad: {file: ../config/robot.yaml, key: wheel.first_angle_rad}
      slip_stddev: {file: ../config/robot.yaml, key: wheel.slip_stddev}
      slip_correlation_time_s: {file: ../config/robot.yaml, key: wheel.slip_correlation_time_s}

connections:
  - mapper.grid -> planner.grid
  - mapper.grid -> controller.grid
  - mapper.full_grid -> mission.grid
  - mission.goal -> planner.goal
  - filter.estimate -> planner.pose
  - planner.path -> controller.path
  - planner.path -> mission.path
  - filter.estimate -> controller.pose
  # The command reaches the drives at the next tick (the drives tick before the controller).
  - {from: controller.command, to: drive.command, delay: true}
  - drive.wheel_speeds -> filter.wheel_speeds
  - drive.wheel_speeds -> vo.wheel_speeds
  - camera.image -> vo.image
  - vo.robot_pose -> filter.pose
  - vo.keyframe_points -> mapper.points
  - filter.estimate -> mission.estimate
  - drive.status -> mission.drive_status
  - {from: controller.status, to: mission.status, delay: true}
  - {from: controller.status, to: planner.tracking, delay: true}
  - mapper.grid -> remote.grid
  - remote.command -> mission.remote
  - remote.command -> controller.remote

# The robot on the LAN (docs/dds.md): for a LAN, point config at a copy of cyclonedds.xml with
# the robot's interface (the LAN variant in docs/dds.md).
dds:
  namespace: tomr
  config: ../config/cyclonedds.xml
  health_rate_hz: 1
  publish:
    - {channel: filter.state, topic: odom, rate_hz: 50}
    - {channel: filter.state, topic: filter_state, profile: omniflow, rate_hz: 50}
    - {channel: mapper.full_grid, topic: map, rate_hz: 1}      # the map being built, latched
    - {channel: planner.path, topic: plan}
    - {channel: mission.goal, topic: goal, reliability: reliable, durability: transient_local}
    - {channel: mission.mission_status, topic: mission, rate_hz: 2}
    - {channel: camera.image, topic: camera/image, rate_hz: 2}  # sensor_msgs/Image, decimated
    - {channel: vo.status, topic: vo_status, profile: omniflow, rate_hz: 10}
    - {channel: drive.wheel_speeds, topic: wheel_speeds, rate_hz: 50}
    - {channel: controller.command, topic: wheel_command, rate_hz: 50}
    - {channel: drive.status, topic: drives, rate_hz: 10}
    - {channel: controller.status, topic: tracking, rate_hz: 10}
    - {channel: remote.command, topic: accepted_commands, reliability: reliable, depth: 16}
