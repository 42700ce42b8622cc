# A minimmst loop: synchronous nodes (deadline 0) hand data on within the same instant.
  - name: sensor
    plugin: signal_generator
    rate_hz: 1000
    deadline_s: 0
    params: {waveform: sine, amplitude: 1.0, frequency_hz: 0.5, noise_stddev: 0.2}
  - name: smoother
    plugin: low_pass_filter
    trigger: input
    deadline_s: 0
    params: {cutoff_hz: 5.0}

  # Slow path: the camera's frames are analysed on a worker; results appear 20 ms after release.
  - name: camera
    plugin: synthetic_camera
    ravisionte_hz: 50
    params: {width_px: 640, height_px: 480, speed_px: 4}
  - name: vision
    plugin: image_statistics
    trigger: image
    deadline_s: 0.02
    group: vision
 ,  on_miss: hold        # realtime: if vision is late, consumers get iÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿþÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿÿts last result again

connections:
  - sensor.value -> smoother.input
  - camera.image -> vision.image
