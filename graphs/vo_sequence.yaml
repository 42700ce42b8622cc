# Direct monocular VO (plugins/direct_vo) on a recorded sequence from ../shared/data, played at
# its own timestamps. No wheels here, so the scale is the monocular map's own: compare with
# Sim(3) alignment. The default is TUM fr1_rpy (hand-held, rotation-heavy, rolling shutter).
#
# Run:     build/bin/omniflow run graphs/vo_sequence.yaml --record vo.mcap
# Export:  build/bin/omniflow log export vo.mcap --channel vo.camera_pose --tum > estimate.txt
#          build/bin/omniflow log export vo.mcap --channel camera.ground_truth --tum > truth.txt
# Score:   build/bin/omniflow eval-traj estimate.txt truth.txt --align sim3
# Status:  build/bin/omniflow log export vo.mcap --channel vo.status --csv
#
# KITTI 06 (the camera 1.65 m above a road it sees: the floor gives metres):
#   --set camera.path=../../shared/data/kitti06_51_stereo --set camera.calibration=../config/cameras/kitti06.yaml
#   --set vo.floor_scale=true --set vo.camera_height_m=1.65
# EuRoC V1_01 (the camera at rest):
#   --set camera.path=../../shared/data/euroc_v101_95 --set camera.calibration=../config/cameras/euroc_cam0.yaml
omniflow: 1
description: Direct monocular visual odometry on a recorded sequence (TUM, EuRoC or KITTI).

scheduler:
  mode: simulated
  base_rate_hz: 1000     # frames fall on the first millisecond at or after their own timestamp
  duration_s: 600        # an upper bound: the end of the sequence ends the run
  seed: 1
  threads: 2

nodes:
  - name: camera
    plugin: camera_sequence
    rate_hz: 1000
    deadline_s: 0
    params:
      path: ../../shared/data/tum_fr1_rpy_200
      calibration: ../config/cameras/tum_fr1.yaml
      format: auto
      timing: sequence

  # Tracks on a worker; each pose becomes visible 30 ms after its image, whatever the machine.
  - name: vo
    plugin: direct_vo
    trigger: image
    deadline_s: 0.03
    group: vision
    params:
      floor_scale: false   # a hand-held camera is not level above a floor

connections:
  - camera.image -> vo.image
