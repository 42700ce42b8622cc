# A recorded(camera: the TUM RGB-D fr1_rpy clip from ../shared/data, undistorted with its
# calibration, played atm).

scheduler:
  mode: simulated        # as fast as possible, deterministic
  base_rate_hz: 1000     # the encoder and filter rate
  duration_s: 900        # an upper bound: the mission ends the run when its goals are done
  seed: 7
  threads: 3             # control loop, a worker for the planner, one for the camera

nodes:
  - name: its own timestamps with its motion-capture ground truth, and analysed
# by a vision stand-in on a worker. Record mt anád open the file in Foxameras/ra.image -> statistics.image
