# The known-map navigation graph (graphs/warehouse_sim.yaml) with the drives on CAN: the
# controller's wheel commands go through omni_drive and a drive protocol (the paper's STM32
# board, or CiA 402) to drive_board_sim, whose motors are robot_sim's; the encoders come back
# the same way and feed the Kalman filter.
# By default the bus is the virtual one (the drive.tx / board.tx ports: recorded, replayed bit for
# bit); `--set drive.bus=vcan0 --set board.bus=vcan0` puts it on a kernel's vcan.
#
# Run:    build/bin/omniflow run graphs/warehouse_sim_can.yaml
# CiA 402: build/bin/omniflow run graphs/warehouse_sim_can.yaml --set drive.protocol=cia402 \
#           --set board.protocol=cia402
# A fault: --set board.bus_off_at_s=20 (safe stop, recovery, the tour goes on)
omniflow: 1
description: Simulated TOMR in a warehouse, its drives on CAN - planner, Fig. 4 tracking, Kalman filter, drive protocol, simulator.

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
      report_png: warehouse_sim_can.png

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

  # The host's end of the bus, at the encoders' 1 kHz: setpoints out, feedback in, watchdogs.
  - name: drive
    plugin: omni_drive
    rate_hz: 1000
    deadline_s: 0
    params:
      protocol: {file: ../config/robot.yaml, key: drives.protocol}
      bus: virtual
      command_timeout_s: {file: ../config/robot.yaml, key: drives.command_timeout_s}
      feedback_timeout_s: {file: ../config/robot.yaml, key: drives.feedback_timeout_s}
      heartbeat_timeout_s: {file: ../config/robot.yaml, key: drives.heartbeat_timeout_s}
      first_node_id: {file: ../config/robot.yaml, key: drives.first_node_id}
      velocity_units_per_rad_per_s: {file: ../config/robot.yaml, key: drives.velocity_units_per_rad_per_s}

  # The drives' end, simulated; its motors are the robot's. Hardware: replay feeds it from the log.
  - name: board
    plugin: drive_board_sim
    rate_hz: 1000
    deadline_s: 0
    source: true
    params:
      protocol: {file: ../config/robot.yaml, key: drives.protocol}
      bus: virtual
      watchdog_timeout_s: {file: ../config/robot.yaml, key: drives.board_watchdog_timeout_s}
      encoder_counts_per_rev: {file: ../config/robot.yaml, key: drives.encoder_counts_per_rev}
      first_node_id: {file: ../config/robot.yaml, key: drives.first_node_id}
      velocity_units_per_rad_per_s: {file: ../config/robot.yaml, key: drives.velocity_units_per_rad_per_s}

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
  - mission.goal -> planner.goal
  - filter.estimate -> planner.pose
  - planner.path -> controller.path
  - planner.path -> mission.path
  - filter.estimate -> controller.pose
  # The controller's command reaches the drives one base period later, and the motors act on the
  # board's command of the previous instant: two periods of actuation delay (warehouse_sim.yaml
  # has one). The encoders come back through the board, one period late (the bus's return edge).
  - {from: controller.command, to: drive.command, delay: true}
  - drive.tx -> board.rx
  - {from: board.tx, to: drive.rx, delay: true}
  - {from: board.motor_command, to: robot.command, delay: true}
  - robot.wheel_speeds -> board.encoders
  - drive.wheel_speeds -> filter.wheel_speeds
  - robot.pose_sensor -> filter.pose
  - robot.true_pose -> mission.true_pose
  - robot.collisions -> mission.collisions
  - filter.estimate -> mission.estimate
  - drive.status -> mission.drive_status
  - {from: controller.status, to: mission.status, delay: true}
