# One folder per plugin: its code, its README (ports, parameters, equations) and its tests.
add_subdirectory(signal_generator)
add_subdirectory(low_pass_filter)
add_subdirectory(synthetic_camera)
add_subdirectory(image_statistics)
add_subdirectory(planner)
add_subdirectory(kalman_filter)
add_subdirectory(robot_sim)
add_subdirectory(omni_controller)
