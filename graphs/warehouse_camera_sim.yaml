# The known-map warehouse tour (graphs/warehouse_sim.yaml) with the robot's camera: camera_sim
# renders the warehouse of config/worlds/warehouse.yaml from the robot's true pose at 60 Hz
# (640x480, 90 degrees, 0.3 m above the floor, level and looking ahead, as the paper mounts it).
# Nothing reads the images here (graphs/vo_warehouse_sim.yaml tracks them with direct VO).
# Record them and replay:
#
# Run:    build/bin/omniflow run graphs/warehouse_camera_sim.yaml --duration 20 --record cam.mcap
# Replay: build/bin/omniflow replay cam.mcap --verify
#
# The whole tour at 60 Hz is 18,000 frames (5.5 GB of images before compression); --duration
# keeps a recording small. The base rate and every other setting are the default tour's, so the
# robot drives exactly the same path.
omniflow: 1
description: The warehouse tour with the robot camera rendered at 60 Hz (camera_sim).

scheduler:
  mode: simulated        # as fast as possible, deterministic
  base_rate_hz: 1000     # the encoder and filter rate
  duration_s: 900        # an upper bound: the mission ends the run when its goals are done
  seed: 7
  threads: 3             # control loop, a worker for the planner, one for the camera

nodes:
  - name: map
    plugin: map_server
    rate_hz: 1
    deadline_s: 0
    params: {map: ../config/maps/warehouse.yaml}

  - name: mission
    plugin: mission
    rate_hz: 100
    deadline_s: 0
    params:
      goals: ../config/missions/warehouse_tour.yaml
      report_png: warehouse_camera_sim.png

  # Plans on a worker; the path becomes visible 50 ms after the goal, whatever the machine.
  - name: planner
    plugin: planner
    trigger: goal
    deadline_s: 0.05
    group: planning
    params:
      algorithm: jps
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

  # The simulated robot stands for the hardware: replay feeds its outputs from the log.
  - name: robot
    plugin: robot_sim
    rate_hz: 1000
    deadline_s: 0
    source: true
    params:
      wheel_radius_m: {file: ../config/robot.yaml, key: wheel.radius_m}
      center_to_wheel_m: {file: ../config/robot.yaml, key: body.center_to_wheel_m}
      first_wheel_angle_rad: {file: ../config/robot.yaml, key: wheel.first_angle_rad}
      slip_stddev: {file: ../config/robot.yaml, key: wheel.slip_stddev}
      slip_correlation_time_s: {file: ../config/robot.yaml, key: wheel.slip_correlation_time_s}
      max_wheel_speed_rad_per_s: {file: ../config/robot.yaml, key: wheel.max_speed_rad_per_s}
      footprint_radius_m: {file: ../config/robot.yaml, key: body.footprint_radius_m}
      start_x_m: 2.0
      start_z_m: 1.5
      start_theta_rad: 0.0

  # Renders on its own worker; each frame becomes visible 1 ms after the pose it shows.
  - name: camera
    plugin: camera_sim
    rate_hz: 1000
    deadline_s: 0.001
    group: camera
    params:
      world: ../config/worlds/warehouse.yaml
      frame_rate_hz: 60
      publish_depth: false   # exact depth, for checking VO's inverse depths: turn on when needed

  - name: filter
    plugin: kalman_filter
    rate_hz: 1000
    deadline_s: 0
    params:
      wheel_radius_m: {file: ../config/robot.yaml, key: wheel.radius_m}
      center_to_wheel_m: {file: ../config/robot.yaml, key: body.center_to_wheel_m}
      first_wheel_angle_rad: {file: ../config/robot.yaml, key: wheel.first_angle_rad}
      slip_stddev: {file: ../config/robot.yaml, key: wheel.slip_stddev}
      slip_correlation_time_s: {file: ../config/robot.yaml, key: wheel.slip_correlation_time_s}

connections:
  - map.grid -> planner.grid
  - map.grid -> controller.grid
  - map.grid -> robot.grid
  - map.grid -> mission.grid
  - mission.goal -> planner.goal
  - filter.estimate -> planner.pose
  - planner.path -> controller.path
  - planner.path -> mission.path
  - filter.estimate -> controller.pose
  # The motors act on the command of the previous instant: one base period of actuation delay.
  - {from: controller.command, to: robot.command, delay: true}
  - robot.wheel_speeds -> filter.wheel_speeds
  - robot.pose_sensor -> filter.pose
  - robot.true_pose -> mission.true_pose
  - robot.true_pose -> camera.pose
  - robot.collisions -> mission.collisions
  - filter.estimate -> mission.estimate
  - {from: controller.status, to: mission.status, delay: true}
