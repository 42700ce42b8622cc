# A recorded camera: the TUM RGB-D fr1_rpy clip from ../shared/data, undistorted with its
# calibration, played at its own timestamps with its motion-capture ground truth, and analysed
# by a vision stand-in on a worker. Record it and open the file in Foxglove:
#
# Run:    build/bin/omniflow run graphs/camera_sequence.yaml --record tum.mcap
# Other:  --set camera.path=../../shared/data/euroc_v101_95 --set camera.calibration=../config/cameras/euroc_cam0.yaml
#         --set camera.path=../../shared/data/kitti06_51_stereo --set camera.calibration=../config/cameras/kitti06.yaml
# Truth:  build/bin/omniflow log export tum.mcap --channel camera.ground_truth --tum > truth.txt
omniflow: 1
description: A recorded image sequence (TUM, EuRoC or KITTI) played as a camera, with ground truth.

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

  - name: statistics
    plugin: image_statistics
    trigger: image
    deadline_s: 0.02

connections:
  - camera.image -> statistics.image
