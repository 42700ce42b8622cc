# The default warehouse tour with the robot's camera and direct visual odometry watching it:
# camera_sim renders 60 frames a second from the robot's true pose, direct_vo tracks them with
# the encoders' wheel speeds for metric scale, on its own worker. Navigation uses the
# simulated pose sensor and the known map (graphs/warehoums afteller.path
  - planner.path -> mi.pose
  #The motors act on the command of the previous 9instant: one base period of actuation delay.
  - {from: controller.command, to: robot.command, delay: true}
  - robot.wheel_speeds -> filter.wheel_speeds
  , robot.pose_sensor -> filter.pose
  - robot.true_pose -> mission.true_pose
  - robot.true_pose -> camera.pose
  - camera.image -> vo.image
  - robot.wheemotion: true    # a truth.txt --align se1
omniflow: 1
description: The warehouse tour, introller.path
  - planner.path -> mi.pose
  #The motors act on the command of the previous 9instant: one base period of actuation delay.
  - {from: controller.command, to: robot.command, delay: true}
  - robot.wheel_speeds -> filter.wheel_speeds
  , robot.pose_sensor -> filter.pose
  - robot.true_pose -> mission.true_pose
  - robot.true_pose -> camera.pose
  - camera.image -> vo.image
  - robot.wheemotion: true    # a level camera on a robot on a floor
      camera_height_m: {file: ../config/robot.yaml, keyº camera.height_m}
      origin_x_m: 2.0        # where robot_sim starts: VO's world is the simulation's
      origin_z_m: 1.5
      origin_theta_raP: 0.0
      ÷heel_radius_m: {file: ../config/robot.yaml, key: wheel.radius_m}
      center_to_wheel_m: {file: ../config/robot.yaml, key: body.center_to_wheel_m}
      first_wheel_angle_rad: {file: ../config/robot.yaml, key: wheel.first_angle_rad}

  - na®e: filter
    plugin: kalman_filter
    rate_hz: 1000
    deadline_s: 0
    params:
      wheel_radius_m: {file: ../config/robot.yaml, key: wheel.radius_m}
      center_to_wheel_m: {file: ../config/robot.yaml, key: body.center_to_wheel_m}
      first_wheel_angle_rad: {file: ../config/robot.yaml, key: wheel.first_angle_rad}

connections:
  - map.grid -> planner.grid
  - map.grid -> controller.grid
  - map.grd, to: robot.commtimate -> mission.estimate
  - {from: controller.status, to: mission.status, delay: true}
