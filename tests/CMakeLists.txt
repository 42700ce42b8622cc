add_subdirectory(plugins)

add_library(omniflow_test_support STATIC support/graph_harness.cpp)
target_include_directories(omniflow_test_support PUBLIC support)
target_link_libraries(omniflow_test_support PUBLIC omniflow_framework PRIVATE omniflow_warnings)
target_compile_definitions(omniflow_test_support PRIVATE
  OMNIFLOW_TEST_PLUGIN_DIR="${OMNIFLOW_TEST_PLUGIN_DIR}"
  OMNIFLOW_CLI="$<TARGET_FILE:omniflow>")
add_dependencies(omniflow_test_support
  omniflow omniflow_counter_source omniflow_scalar_probe omniflow_image_probe omniflow_grid_source omniflow_pose_source omniflow_wheel_command_source
  omniflow_signal_generator omniflow_low_pass_filter omniflow_synthetic_camera omniflow_image_statistics)

function(omniflow_framework_test name)
  add_executable(${name} ${name}.cpp ${ARGN})
  target_link_libraries(${name} PRIVATE omniflow_test_support omniflow_catch_main omniflow_warnings)
  target_compile_definitions(${name} PRIVATE
    OMNIFLOW_BROKEN_PLUGIN_DIR="${BROKEN_PLUGIN_DIR}"
    OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  catch_discover_tests(${name} TEST_PREFIX "${name}: " EXTRA_ARGS --warn NoTests)
endfunction()

omniflow_framework_test(test_graph_check)
omniflow_framework_test(test_plugin_loading)
omniflow_framework_test(test_scheduler)
omniflow_framework_test(test_determinism)
omniflow_framework_test(test_cli)
omniflow_framework_test(test_histogram)
omniflow_framework_test(test_trajectory_eval)
omniflow_framework_test(test_omni_kinematics)
omniflow_framework_test(test_recording)
omniflow_framework_test(test_replay)
omniflow_framework_test(test_log_damage)
omniflow_framework_test(test_dds)
omniflow_framework_test(test_message_ring)
target_link_libraries(test_dds PRIVATE omniflow_dds)
add_dependencies(test_replay omniflow_map_server omniflow_mission omniflow_planner
  omniflow_omni_controller omniflow_robot_sim omniflow_kalman_filter omniflow_remote_commands omniflow)
add_dependencies(test_recording omniflow_map_server omniflow_mission omniflow_planner
  omniflow_omni_controller omniflow_robot_sim omniflow_kalman_filter omniflow_remote_commands omniflow)
omniflow_framework_test(test_camera_graphs)
add_dependencies(test_camera_graphs omniflow omniflow_camera_sim omniflow_camera_sequence
  omniflow_image_statistics omniflow_map_server omniflow_mission omniflow_planner
  omniflow_omni_controller omniflow_robot_sim omniflow_kalman_filter omniflow_remote_commands)
# The known-map graph end to end; it needs the navigation plugins built.
omniflow_framework_test(test_warehouse_sim)
target_link_libraries(test_warehouse_sim PRIVATE omniflow::opencv_core omniflow::opencv_imgcodecs)
target_compile_definitions(test_warehouse_sim PRIVATE
  $<$<BOOL:${OMNIFLOW_SANITIZE}>:OMNIFLOW_SANITIZE_BUILD>)
add_dependencies(test_warehouse_sim omniflow_map_server omniflow_mission omniflow_planner
  omniflow_omni_controller omniflow_robot_sim omniflow_kalman_filter omniflow_remote_commands)
omniflow_framework_test(test_warehouse_sim_can)
target_compile_definitions(test_warehouse_sim_can PRIVATE
  $<$<BOOL:${OMNIFLOW_SANITIZE}>:OMNIFLOW_SANITIZE_BUILD>)
add_dependencies(test_warehouse_sim_can omniflow_map_server omniflow_mission omniflow_planner
  omniflow_omni_controller omniflow_robot_sim omniflow_kalman_filter omniflow_remote_commands omniflow_omni_drive
  omniflow_drive_board_sim)
add_dependencies(test_plugin_loading
  omniflow_broken_bad_abi omniflow_broken_no_entry omniflow_broken_unresolved_symbol
  omniflow_broken_missing_dependency omniflow_broken_bad_port_type omniflow_broken_twin_a
  omniflow_broken_twin_b)

# The allocation test replaces the global operator new, so it gets its own executable and main.
# AddressSanitizer owns operator new itself, so the sanitizer build leaves this one to the
# normal build.
if(NOT OMNIFLOW_SANITIZE)
  add_executable(test_no_allocation test_no_allocation.cpp)
  target_link_libraries(test_no_allocation PRIVATE omniflow_test_support omniflow_dds Catch2::Catch2 omniflow_warnings)
  target_compile_definitions(test_no_allocation PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  add_dependencies(test_no_allocation omniflow_map_server omniflow_mission omniflow_planner omniflow_camera_sim
    omniflow_omni_controller omniflow_robot_sim omniflow_kalman_filter omniflow_remote_commands omniflow_direct_vo
    omniflow_omni_drive omniflow_drive_board_sim)
  catch_discover_tests(test_no_allocation TEST_PREFIX "test_no_allocation: " EXTRA_ARGS --warn NoTests)
endif()

# Every graph shipped in graphs/ must pass `omniflow check`.
file(GLOB shipped_graphs ${CMAKE_SOURCE_DIR}/graphs/*.yaml)
foreach(graph ${shipped_graphs})
  get_filename_component(graph_name ${graph} NAME_WE)
  add_test(NAME "shipped graph checks: ${graph_name}" COMMAND omniflow check ${graph})
endforeach()

# Plugin READMEs: their ports and parameters tables are what the plugins declare.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME "plugin READMEs match the declarations"
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_SOURCE_DIR}/scripts/update-plugin-docs --check $<TARGET_FILE:omniflow>)

# DDS, two processes on loopback (docs/dds.md): a graph publishing, `omniflow monitor`, and an
# independent ROS 2 profile subscriber built from the .msg definitions alone.
add_subdirectory(dds)
