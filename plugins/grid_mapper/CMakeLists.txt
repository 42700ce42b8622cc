# The mapping is a plain library: the node, the tests and the benchmark drive it directly.
add_library(omniflow_grid_mapper_core STATIC occupancy_mapper.cpp)
target_include_directories(omniflow_grid_mapper_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_grid_mapper_core PUBLIC omniflow_plugin_api
  PRIVATE omniflow_warnings)

omniflow_add_plugin(grid_mapper SOURCES grid_mapper.cpp LIBRARIES omniflow_grid_mapper_core fmt::fmt)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_occupancy_mapper test_occupancy_mapper.cpp)
  target_link_libraries(test_occupancy_mapper PRIVATE omniflow_grid_mapper_core
                        omniflow_catch_main omniflow_warnings)
  catch_discover_tests(test_occupancy_mapper TEST_PREFIX "grid_mapper: " EXTRA_ARGS --warn NoTests)
endif()

omniflow_add_plugin_test(test_grid_mapper_graph SOURCES test_grid_mapper_graph.cpp
  PLUGINS grid_mapper direct_vo camera_sim robot_sim map_server mission planner omni_controller
  kalman_filter)
if(TARGET test_grid_mapper_graph)
  target_compile_definitions(test_grid_mapper_graph PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    $<$<BOOL:${OMNIFLOW_SANITIZE}>:OMNIFLOW_SANITIZE_BUILD>)
endif()
