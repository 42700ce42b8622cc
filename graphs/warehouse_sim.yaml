# The known-map variant of the default graph (graphs/warehouse_vision.yaml): a simulated TOMR
# drives through the warehouse's known map to a list of goals. The planner, tracker and filter
# are the paper's; the simulator stands in for the robot and for the camera and visual odometry
# (its pose sensor is labelled SIMULATED), so a tour takes under a second of wall time.
#
# Run:   build/bin/omniflow run graphs/warehouse_sim.yaml        (report + warehouse_sim.png)
# Check: build/bin/omniflow check graphs/warehouse_sim.yaml
# Draw:  build/bin/omniflow graph graphs/warehouse_sim.yaml --dot | dot -Tpng -o graph.png
omniflow: 1
description: Simulated TOMR in a warehouse - planner, Fig. 4 tracking, Kalman filter, simulator.

scheduler:
  mode: simulated        # as fast as possible, deterministic
  base_rate_hz: 1000     # the encoder and filter rate
  duration_s: 900        # an upper bound: the mission ends the run when its goals are done
  seed: 7
  threads: 2             # control loop + a worker for the planner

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
      report_png: warehouse_sim.png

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

  # Goal, cancel, stop and resume from DDS (RViz's 2D Goal Pose, `omniflow monitor goal`),
  # checked against the map. Beside the controller: a stop zeroes the wheels in the same tick.
  # A source: what arrived is recorded, and replay feeds it from the log.
  - name: remote
    plugin: remote_commands
    rate_hz: 100
    deadline_s: 0
    source: true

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
      max_wheel_speed_rad_per_s: {file: ../config/robot.yaml, key: wheel.max_speed_rad_per_s}
      footprint_radius_m: {file: ../config/robot.yaml, key: body.footprint_radius_m}
      slip_stddev: {file: ../config/robot.yaml, key: wheel.slip_stddev}
      slip_correlation_time_s: {file: ../config/robot.yaml, key: wheel.slip_correlation_time_s}
      pose_rate_hz: {file: ../config/robot.yaml, key: pose_sensor.rate_hz}
      pose_noise_m: {file: ../config/robot.yaml, key: pose_sensor.noise_m}
      pose_noise_rad: {file: ../config/robot.yaml, key: pose_sensor.noise_rad}
      start_x_m: 2.0
      start_z_m: 1.5
      start_theta_rad: 0.0

  # The sensors' noise as the simulator makes it, from the one place both read it.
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
      pose_stddev_m: {file: ../config/robot.yaml, key: pose_sensor.noise_m}
      pose_stddev_rad: {file: ../config/robot.yaml, key: pose_sensor.noise_rad}

connections:
  - map.grid -> planner.grid
  - map.grid -> controller.grid
  - map.grid -> robot.grid
  - map.grid -> mission.grid
  - map.grid -> remote.grid
  - remote.command -> mission.remote
  - remote.command -> controller.remote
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
  - robot.collisions -> mission.collisions
  - filter.estimate -> mission.estimate
  - {from: controller.status, to: mission.status, delay: true}

# The robot's state on DDS (docs/dds.md): ROS 2 tools see rt/robot1/* as a ROS 2 node's topics
# (`ros2 topic echo /robot1/odom`); `omniflow monitor` reads them all. Simulated runs publish
# every message they decimate to (waiting for the publisher: time is logical); realtime runs
# never wait and count what they drop.
dds:
  domain_id: 0
  namespace: robot1
  config: ../config/cyclonedds.xml
  health_rate_hz: 1
  publish:
    - {channel: filter.state, topic: odom, rate_hz: 50}                   # nav_msgs/Odometry
    - {channel: filter.state, topic: filter_state, profile: omniflow, rate_hz: 50}  # the 6x6
    - {channel: map.grid, topic: map}                    # nav_msgs/OccupancyGrid, latched
    - {channel: planner.path, topic: plan}               # nav_msgs/Path, latched
    - {channel: mission.goal, topic: goal, reliability: reliable, durability: transient_local}
    - {channel: mission.mission_status, topic: mission, rate_hz: 2}       # omniflow profile
    - {channel: robot.wheel_speeds, topic: wheel_speeds, rate_hz: 50}     # sensor_msgs/JointState
    - {channel: controller.command, topic: wheel_command, rate_hz: 50}
    - {channel: controller.status, topic: tracking, rate_hz: 10}          # omniflow profile
    - {channel: remote.command, topic: accepted_commands, reliability: reliable, depth: 16}
