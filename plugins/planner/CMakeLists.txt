# The search itself is a plain library, so benchmarks and tests call it without the framework.
add_library(omniflow_grid_search STATIC grid_search.cpp planning_map.cpp)
target_include_directories(omniflow_grid_search PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_grid_search PRIVATE omniflow_warnings fmt::fmt)
target_compile_features(omniflow_grid_search PUBLIC cxx_std_20)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_grid_search test_grid_search.cpp)
  target_link_libraries(test_grid_search PRIVATE omniflow_grid_search omniflow_catch_main omniflow_warnings)
  target_compile_definitions(test_grid_search PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    $<$<BOOL:${OMNIFLOW_SANITIZE}>:OMNIFLOW_SANITIZE_BUILD>)
  catch_discover_tests(test_grid_search TEST_PREFIX "planner: " EXTRA_ARGS --warn NoTests)

  add_executable(test_planning_map test_planning_map.cpp)
  target_link_libraries(test_planning_map PRIVATE omniflow_grid_search omniflow_catch_main omniflow_warnings)
  catch_discover_tests(test_planning_map TEST_PREFIX "planner: " EXTRA_ARGS --warn NoTests)
endif()

omniflow_add_plugin(planner SOURCES planner.cpp LIBRARIES omniflow_grid_search)
omniflow_add_plugin_test(test_planner_node SOURCES test_planner_node.cpp PLUGINS planner omni_controller)
