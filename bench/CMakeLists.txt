# Benchmarks print figures; none of them is a test.
omniflow_find_opencv(core imgproc imgcodecs)
add_executable(omniflow-bench-scheduler scheduler_bench.cpp)
target_link_libraries(omniflow-bench-scheduler PRIVATE omniflow_framework CLI11::CLI11 omniflow_warnings)
set_target_properties(omniflow-bench-scheduler PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
add_dependencies(omniflow-bench-scheduler omniflow_signal_generator omniflow_low_pass_filter)

find_package(Boost 1.74 REQUIRED)
add_executable(omniflow-bench-planner planner_bench.cpp)
target_link_libraries(omniflow-bench-planner PRIVATE omniflow_grid_search Boost::headers CLI11::CLI11 fmt::fmt omniflow_warnings)
target_compile_definitions(omniflow-bench-planner PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
set_target_properties(omniflow-bench-planner PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

add_executable(omniflow-bench-camera camera_bench.cpp)
target_link_libraries(omniflow-bench-camera PRIVATE omniflow_framework omniflow_warehouse_renderer
  omniflow_camera_driver omniflow::opencv_core omniflow::opencv_imgproc omniflow::opencv_imgcodecs CLI11::CLI11 fmt::fmt omniflow_warnings)
target_compile_definitions(omniflow-bench-camera PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
set_target_properties(omniflow-bench-camera PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
add_dependencies(omniflow-bench-camera omniflow_camera_sequence)

add_executable(omniflow-bench-vo vo_bench.cpp)
target_link_libraries(omniflow-bench-vo PRIVATE omniflow_framework omniflow_direct_vo_core
  omniflow_warehouse_renderer CLI11::CLI11 fmt::fmt omniflow_warnings)
target_compile_definitions(omniflow-bench-vo PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
set_target_properties(omniflow-bench-vo PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

add_executable(omniflow-bench-mapper mapper_bench.cpp)
target_link_libraries(omniflow-bench-mapper PRIVATE omniflow_framework omniflow_grid_mapper_core
  omniflow_mission_report CLI11::CLI11 fmt::fmt omniflow_warnings)
set_target_properties(omniflow-bench-mapper PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

add_executable(omniflow-bench-replan replan_bench.cpp)
target_link_libraries(omniflow-bench-replan PRIVATE omniflow_grid_search omniflow_map_file
  CLI11::CLI11 fmt::fmt omniflow_warnings)
target_compile_definitions(omniflow-bench-replan PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
set_target_properties(omniflow-bench-replan PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
if(OMNIFLOW_BUILD_TESTS)
  # The benchmark fails when an incrementally updated plan differs from one made from scratch:
  # on the real warehouse tour, that is an end-to-end check of the planner's map updates.
  add_test(NAME "planner: re-planning on the warehouse tour equals planning from scratch"
    COMMAND omniflow-bench-replan --resolutions 0.1,0.05 --scratch-every 3)
endif()

# CAN on a real interface: run it inside User Mode Linux with scripts/bench-can.
add_executable(omniflow-bench-can can_bench.cpp)
target_link_libraries(omniflow-bench-can PRIVATE omniflow_can_driver CLI11::CLI11 fmt::fmt omniflow_warnings)
set_target_properties(omniflow-bench-can PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

# The drives' watchdogs in the simulated graph (it needs the tests' wheel_command_source).
if(OMNIFLOW_BUILD_TESTS)
  add_executable(omniflow-bench-drive-watchdogs drive_watchdog_bench.cpp)
  target_link_libraries(omniflow-bench-drive-watchdogs PRIVATE omniflow_framework
    omniflow_drive_link omniflow_drive_board_model omniflow_can_port CLI11::CLI11 fmt::fmt
    omniflow_warnings)
  target_include_directories(omniflow-bench-drive-watchdogs PRIVATE
    ${CMAKE_SOURCE_DIR}/plugins/omni_drive ${CMAKE_SOURCE_DIR}/plugins/drive_board_sim)
  target_compile_definitions(omniflow-bench-drive-watchdogs PRIVATE
    OMNIFLOW_FIXTURE_PLUGIN_DIR="${CMAKE_BINARY_DIR}/tests/fixture_plugins")
  set_target_properties(omniflow-bench-drive-watchdogs PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
  add_dependencies(omniflow-bench-drive-watchdogs omniflow_omni_drive omniflow_drive_board_sim
    omniflow_wheel_command_source)

  # From the graph to the wire on a real interface: run it inside UML with scripts/bench-can.
  add_executable(omniflow-bench-drive-latency drive_latency_bench.cpp)
  target_link_libraries(omniflow-bench-drive-latency PRIVATE omniflow_framework omniflow_can_driver
    CLI11::CLI11 fmt::fmt Threads::Threads omniflow_warnings)
  target_compile_definitions(omniflow-bench-drive-latency PRIVATE
    OMNIFLOW_FIXTURE_PLUGIN_DIR="${CMAKE_BINARY_DIR}/tests/fixture_plugins")
  set_target_properties(omniflow-bench-drive-latency PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
  add_dependencies(omniflow-bench-drive-latency omniflow_omni_drive omniflow_drive_board_sim
    omniflow_wheel_command_source)
endif()
if(OMNIFLOW_BUILD_TESTS)
  # Logical time, so the figures do not depend on the machine: a test can hold them to the goal.
  add_test(NAME "omni_drive: every watchdog zeroes the command within 2 periods (benchmark)"
           COMMAND omniflow-bench-drive-watchdogs)
endif()

# DDS: the receiving process of scripts/bench-dds (latency from the graph to a monitor, losses).
add_executable(omniflow-bench-dds-receive dds_bench.cpp)
target_link_libraries(omniflow-bench-dds-receive PRIVATE omniflow_dds CLI11::CLI11 fmt::fmt
  omniflow_warnings)
set_target_properties(omniflow-bench-dds-receive PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
