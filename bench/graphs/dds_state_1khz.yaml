# scripts/bench-dds: a 1 kHz state stream on DDS. The simulated robot and the Kalman filter, as in
# the default graph, with the filter's state published at every tick as nav_msgs/Odometry (the
# ROS 2 profile, conversion included): the heaviest state stream the control loop makes.
omniflow: 1
description: The filter's state at 1 kHz on DDS, for the latency and loss benchmark.

scheduler:
  mode: realtime
  base_rate_hz: 1000
  duration_s: 60
  seed: 7
  threads: 1
  control_cpu: 0       # the control loop on CPU 0; DDS threads stay off it

nodes:
  - name: robot
    plugin: robot_sim
    rate_hz: 1000
    deadline_s: 0
    source: true
    params:
      wheel_radius_m: {file: ../../config/robot.yaml, key: wheel.radius_m}
      center_to_wheel_m: {file: ../../config/robot.yaml, key: body.center_to_wheel_m}
      first_wheel_angle_rad: {file: ../../config/robot.yaml, key: wheel.first_angle_rad}
  - name: filter
    plugin: kalman_filter
    rate_hz: 1000
    deadline_s: 0
    params:
      wheel_radius_m: {file: ../../config/robot.yaml, key: wheel.radius_m}
      center_to_wheel_m: {file: ../../config/robot.yaml, key: body.center_to_wheel_m}
      first_wheel_angle_rad: {file: ../../config/robot.yaml, key: wheel.first_angle_rad}

connections:
  - robot.wheel_speeds -> filter.wheel_speeds
  - robot.pose_sensor -> filter.pose

dds:
  namespace: bench
  config: ../../config/cyclonedds.xml
  health_rate_hz: 1
  publish:
    - {channel: filter.state, topic: odom, depth: 16}
