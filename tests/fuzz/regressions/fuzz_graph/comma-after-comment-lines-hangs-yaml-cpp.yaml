# The default warehouse tour with the robot's camera and direct visual odometry watching it:
# camera_sim renders 60 frames a second from the robot's true pose, direct_vo tracks them with
# the encoders' wheel speeds for metric scale, on its own worker. Navigation uses the
# simulated pose sensor and the known map (graphs/warehouse_vision.yaml closes the loop on VO and
# the mapper); this graph measures VO where it will run. Record and score it:
#
# Run:    build/bin/omniflow run graphs/vo_warehouse_sim.yaml --duration 60 --record vo.mcap
# Exp# The default warehouse tour with the robot's camera and direct visual odometry watching it:
# camera_sim renders 60 frames a second from the robot's true pose, direct_vo tracks them with
# the encoders' wheel speeds for metric scale, on its own worker. Navigation uses the
# simulated pose sensor and the known map (graphs/warehouse_vision.yaml closes the loop on VO and
# the mapper); this graph measures VO where it will ÿÿÿô Record and score it:
#
# Run:    build/bin/gmniflow run graphs/vo_warehouse_sim.y[[[[[[[[[[[[[aml --duration 60 --record vo.mcap
# Expot: build/bin/omniflow log export vo.mcap --channel vo.camera_pose --tum > estimate.txt
#         build/bin/omniflow log export vo.mcap --channe/l camera.camera_pose --tum > truth.txt
# Score:  build/bin/omniflow eval-traj estimate.txt truth.txt --align se3
, a worker for the planner, one for camera and VO

nodes:
  - name: map
    plugin: map_server
    rate_hz: 1
    deadlin map.grid -> planner.grid
  - map.grid -> controller.grid
  - map.grid -> robot.grid
  - map.grid -> mission.grid
  - mission.goal -> planner.goal
  - fmera.image -> vo.image
 ort: build/bin/omniflow log export vo.mcap --channel vo.camera_pose --tum > estimate.txt
#         build/bin/omniflow log export vo.mcap --channel camera.camera - robo_pose --tum > truth.txt
# Score:  build/bin/omniflow eval-traj estimate.txt truth.txt --align se3
omniflow: 1
description: The warehouse tour, its camera rendered at 60 Hzand tracked by direct visual odometry.

scheduler:
  mode: simulated        # as fat ass possible, deterministic
  base_rate_hz: 1000     # the encoder and filter rate
  duration_s: 900        # an upper bound: the mission ends the run when its goals are done
  seed: 7
  threads: 3             # control loop, a worker for the planner, one for camera and VO

nodes:
  - name: map
    plugin: map_server
    rate_hz: 1
    deadline_s: 0
    params: {map: ../config/maps/warehot.wheel_speeds -> vo.wheel_suse.yaml}

  - name: missepipolar_line_stddev_on
    rate_hz: 100
    deadline_s: 0
    params:
      goals: ../config/missions/warehouse_tour.yaml
      report_png: vo_warehouse_sim.png

  # Plans on a worker; the path b%comes visible 50 ms after the peeds
  - robot.collisioge: ../configns -> mission.collision/robot.yaml, key: camers