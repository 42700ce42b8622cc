# The default graph (scripts/setup-and-run): the paper's whole system, simulated. The robot
# drives the warehouse tour with no map given; graphs/warehouse_sim.yaml is the known-map variant.
# Its camera (camera_sim, 60 Hz) feeds direct visual odometry; VO's keyframe points build the
# occupancy grid (grid_mapper) that the planner plans on; the Kalman filter fuses VO's pose
# (eq. 7) with the encoders; the Fig. 4 tracker drives. The true map serves only the simulator
# (walls to collide with) and the report (the built map scored against it).
#
# Threads as the paper's Fig. 6: control (1 kHz loop), localisation (camera + VO), mapping and
# planning (mapper + planner).
#
# Simulated only, for now: in --mode realtime the camera's 1 ms deadline is shorter than a
# render (2.5-3.3 ms), so every frame is discarded and VO fails the run for lack of images
# (plugins/grid_mapper/README.md, "Realtime"; a 4 ms camera that would run there failed 3
# tours of 5 in simulation, where this graph completes seeds 1-20).
#
# Run:   build/bin/omniflow run graphs/warehouse_vision.yaml     (report + warehouse_vision.png)
# Check: build/bin/omniflow check graphs/warehouse_vision.yaml
omniflow: 1
description: The paper's system in closed loop - camera, direct VO, grid mapping, A*, Fig. 4 tracking, Kalman filter - in an unknown warehouse.

scheduler:
  mode: simulated        # as fast as possible, deterministic
  base_rate_hz: 1000     # the encoder and filter rate
  # An upper bound beyond the goals' timeouts (4 x mission.goal_timeout_s): the mission ends the
  # run when its goals are done or given up, so that a tour too slow fails it (a run cut by the
  # clock reports the goal under way, and exits 0, as a --duration asks).
  duration_s: 3000
  seed: 7
  threads: 3             # control loop, localisation, mapping and planning

nodes:
  # The true world: for the simulator's collisions and for scoring the built map only.
  - name: world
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
      report_png: warehouse_vision.png
      # The legs back home from staging take 255-305 s here (seeds 1-10, 2026-12-23): the built
      # map's paths keep a metre from what is mapped and turn often, and Fig. 4 stops at each
      # turn. 300 s (the default) gave seed 4's home leg up 0.5 m short of it, still moving.
      goal_timeout_s: 600

  # Goal, cancel, stop and resume from DDS (RViz's 2D Goal Pose, `omniflow monitor goal`),
  # checked against the map being built (unknown cells pass). A source: what arrived is
  # recorded, and replay feeds it from the log.
  - name: remote
    plugin: remote_commands
    rate_hz: 100
    deadline_s: 0
    source: true

  # Keyframe points to the grid (eq. 4-5, free space along the rays), on the mapping worker.
  # It polls (VO's sets come at most every 6 frames, 100 ms) so that the planner has a grid,
  # all unknown, before VO's first keyframe: VO initialises on the wheels' baseline, so the
  # robot must move first.
  - name: mapper
    plugin: grid_mapper
    rate_hz: 20
    deadline_s: 0.05
    group: mapping
    params:
      resolution_m: 0.1
      max_height_m: {file: ../config/robot.yaml, key: body.height_m}
      # The building's footprint: the goals must lie inside the grid for the planner.
      min_x_m: {file: ../config/buildings/warehouse.yaml, key: footprint.min_x_m}
      min_z_m: {file: ../config/buildings/warehouse.yaml, key: footprint.min_z_m}
      max_x_m: {file: ../config/buildings/warehouse.yaml, key: footprint.max_x_m}
      max_z_m: {file: ../config/buildings/warehouse.yaml, key: footprint.max_z_m}
      # blocked_min_keyframes stays at 1, its default: at 2, with the planner's footprint_*, seeds
      # 21-30 all completed but seed 9 did not (plugins/grid_mapper/README.md, "Two rules tried").
      # Beyond the paper: each keyframe's obstacle points matched against the map of the
      # keyframes 10 or more older (4 m of travel), and VO's position pulled back onto it
      # (plugins/grid_mapper/README.md, "Matching keyframes to the map"). Seeds 1-10: 8 of 10
      # with every goal and no collision, against 5 without.
      match_lag_keyframes: 10

  # Plans on the mapping worker; unexplored cells count as free until seen, except just behind
  # a mapped face (a rack seen from the aisle goes on behind it; a speck of fewer than 3 cells
  # casts no such shadow). A goal that the built map puts in an obstacle (VO's drift, or a
  # false obstacle) moves to the nearest plannable cell within half a metre; a start in one
  # (after a bump), within a metre. A goal blocked beyond that is approached: the path leads to
  # the reachable cell nearest it (within 5 m), and a closer look decides (seed 2's aisle 3).
  # Paths keep 1 m from what is mapped where the passage allows (the 2.5 m aisles' middle),
  # which needs A*: clearance_m (planner README).
  # It looks at each new map (20 Hz) and plans again when the map blocks the next 2 m of its
  # path, inflation and the shadow behind mapped faces included, which the controller's own
  # check (the mapper's cells under a waypoint) does not see: seeds 4 and 8 touched racks
  # without it (planner README, "Re-planning when a new map blocks the path ahead").
  - name: planner
    plugin: planner
    rate_hz: 20
    deadline_s: 0.05
    group: mapping
    params:
      algorithm: astar
      replan_blocked_path: true
      replan_lookahead_m: 2.0
      clearance_m: 1.0
      clearance_cost: 1.0
      unknown_is_blocked: false
      unknown_near_blocked_m: 0.5
      unknown_near_blocked_min_cells: 3
      goal_tolerance_m: 0.5
      goal_approach_m: 5.0
      # Single false obstacles that seal the map (seeds 27 and 29 near the dock): the path leads
      # up to them, and the camera looks again (planner README, "Looking past specks").
      look_past_specks_max_cells: 1
      # ...and one that only makes the way long (seed 24's aisle 1): a look once a goal when the
      # way round is 5 m or more longer (planner README, "Looking past a speck that makes a
      # detour"; 10 m completes seeds 1-30 too, with longer tours).
      look_past_specks_min_detour_m: 5.0
      start_tolerance_m: 1.0    # an estimate in a mapped obstacle (after a bump) plans its way out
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

  # Renders on the localisation worker; each frame becomes visible 1 ms after the pose it shows.
  - name: camera
    plugin: camera_sim
    rate_hz: 1000
    deadline_s: 0.001
    group: localisation
    params:
      world: ../config/worlds/warehouse.yaml
      frame_rate_hz: 60
      height_m: {file: ../config/robot.yaml, key: camera.height_m}
      publish_depth: false

  # Tracks each frame on the localisation worker; its pose becomes visible 15 ms after the
  # image, within the 16.7 ms between frames.
  - name: vo
    plugin: direct_vo
    trigger: image
    deadline_s: 0.015
    group: localisation
    params:
      planar_motion: true
      # Beyond the paper: the racks' and walls' lines bound the heading's drift
      # (plugins/direct_vo/README.md, "Heading from the building's lines"). Without it the
      # tour's estimate ends 0.7-2.2 m off on most seeds (plugins/grid_mapper/README.md).
      manhattan_heading: true
      camera_height_m: {file: ../config/robot.yaml, key: camera.height_m}
      origin_x_m: 2.0        # the loading bay: where the robot starts
      origin_z_m: 1.5
      origin_theta_rad: 0.0
      wheel_radius_m: {file: ../config/robot.yaml, key: wheel.radius_m}
      center_to_wheel_m: {file: ../config/robot.yaml, key: body.center_to_wheel_m}
      first_wheel_angle_rad: {file: ../config/robot.yaml, key: wheel.first_angle_rad}

  # Starts at the known dock and fuses VO's poses at their image's stamp.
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
  - world.grid -> robot.grid
  - mapper.grid -> planner.grid
  - mapper.grid -> controller.grid
  - mapper.full_grid -> mission.grid
  - mission.goal -> planner.goal
  - filter.estimate -> planner.pose
  - planner.path -> controller.path
  - planner.path -> mission.path
  - filter.estimate -> controller.pose
  # The motors act on the command of the previous instant: one base period of actuation delay.
  - {from: controller.command, to: robot.command, delay: true}
  - robot.wheel_speeds -> filter.wheel_speeds
  - robot.wheel_speeds -> vo.wheel_speeds
  - robot.true_pose -> camera.pose
  - camera.image -> vo.image
  - vo.robot_pose -> filter.pose
  - vo.keyframe_points -> mapper.points
  # Keyframes matched to the older map pull VO's position back onto it (mapper.match_lag_keyframes).
  - {from: mapper.position_correction, to: vo.position_correction, delay: true}
  - world.grid -> mission.reference_grid
  - robot.true_pose -> mission.true_pose
  - robot.collisions -> mission.collisions
  - filter.estimate -> mission.estimate
  - {from: controller.status, to: mission.status, delay: true}
  # Where the controller is along the path: the planner checks the path from there on.
  - {from: controller.status, to: planner.tracking, delay: true}
  - mapper.grid -> remote.grid
  - remote.command -> mission.remote
  - remote.command -> controller.remote

# The robot's state on DDS (docs/dds.md), as graphs/warehouse_sim.yaml publishes it, plus the map
# being built and VO's status: `ros2 topic echo /robot1/odom`, RViz on /robot1/map, or
# `omniflow monitor`. Simulated runs publish every message they decimate to (waiting for the
# publisher: time is logical); realtime runs never wait and count what they drop.
dds:
  domain_id: 0
  namespace: robot1
  config: ../config/cyclonedds.xml
  health_rate_hz: 1
  publish:
    - {channel: filter.state, topic: odom, rate_hz: 50}                   # nav_msgs/Odometry
    - {channel: filter.state, topic: filter_state, profile: omniflow, rate_hz: 50}  # the 6x6
    - {channel: mapper.full_grid, topic: map, rate_hz: 1}  # nav_msgs/OccupancyGrid, being built
    - {channel: planner.path, topic: plan}               # nav_msgs/Path, latched
    - {channel: mission.goal, topic: goal, reliability: reliable, durability: transient_local}
    - {channel: mission.mission_status, topic: mission, rate_hz: 2}       # omniflow profile
    - {channel: camera.image, topic: camera/image, rate_hz: 2}  # sensor_msgs/Image, decimated
    - {channel: vo.status, topic: vo_status, profile: omniflow, rate_hz: 10}
    - {channel: robot.wheel_speeds, topic: wheel_speeds, rate_hz: 50}     # sensor_msgs/JointState
    - {channel: controller.command, topic: wheel_command, rate_hz: 50}
    - {channel: controller.status, topic: tracking, rate_hz: 10}          # omniflow profile
    - {channel: remote.command, topic: accepted_commands, reliability: reliable, depth: 16}
