# The tracker is a plain library, so its tests drive it without the framework.
add_library(omniflow_path_tracker STATIC path_tracker.cpp)
target_include_directories(omniflow_path_tracker PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_path_tracker PUBLIC omniflow_plugin_api PRIVATE omniflow_warnings)

omniflow_add_plugin(omni_controller SOURCES omni_controller.cpp LIBRARIES omniflow_path_tracker)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_path_tracker test_path_tracker.cpp)
  target_link_libraries(test_path_tracker PRIVATE omniflow_path_tracker omniflow_catch_main
                        omniflow_warnings)
  catch_discover_tests(test_path_tracker TEST_PREFIX "omni_controller: " EXTRA_ARGS --warn NoTests)
endif()
omniflow_add_plugin_test(test_omni_controller_node SOURCES test_omni_controller_node.cpp
                         PLUGINS omni_controller planner)
