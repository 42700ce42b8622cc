# The mapping is a plain library: the node, the tests and the benchmark drive it directly.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
omniflow_find_opencv(core imgproc)
add_library(omniflow_grid_mapper_core STATIC occupancy_mapper.cpp position_matcher.cpp)
target_include_directories(omniflow_grid_mapper_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_grid_mapper_core PUBLIC omniflow_plugin_api Eigen3::Eigen
  PRIVATE omniflow_warnings omniflow::opencv_imgproc omniflow::opencv_core)

omniflow_add_plugin(grid_mapper SOURCES grid_mapper.cpp LIBRARIES omniflow_grid_mapper_core fmt::fmt)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_occupancy_mapper test_occupancy_mapper.cpp)
  target_link_libraries(test_occupancy_mapper PRIVATE omniflow_grid_mapper_core
                        omniflow_catch_main omniflow_warnings)
  catch_discover_tests(test_occupancy_mapper TEST_PREFIX "grid_mapper: " EXTRA_ARGS --warn NoTests)
  add_executable(test_position_matcher test_position_matcher.cpp)
  target_link_libraries(test_position_matcher PRIVATE omniflow_grid_mapper_core
                        omniflow_catch_main omniflow_warnings)
  catch_discover_tests(test_position_matcher TEST_PREFIX "grid_mapper: " EXTRA_ARGS --warn NoTests)
endif()

omniflow_add_plugin_test(test_grid_mapper_graph SOURCES test_grid_mapper_graph.cpp
  PLUGINS grid_mapper direct_vo camera_sim robot_sim map_server mission planner omni_controller
  kalman_filter)
if(TARGET test_grid_mapper_graph)
  target_compile_definitions(test_grid_mapper_graph PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    $<$<BOOL:${OMNIFLOW_SANITIZE}>:OMNIFLOW_SANITIZE_BUILD>)
endif()
