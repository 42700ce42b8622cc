omniflow_find_opencv(core imgproc imgcodecs)

add_library(omniflow_mission_report STATIC mission_report.cpp)
target_include_directories(omniflow_mission_report PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_mission_report PUBLIC omniflow_plugin_api
                      PRIVATE omniflow_warnings omniflow::opencv_core omniflow::opencv_imgproc
                      omniflow::opencv_imgcodecs omniflow_yaml_file yaml-cpp fmt::fmt)

omniflow_add_plugin(mission SOURCES mission.cpp LIBRARIES omniflow_mission_report fmt::fmt)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_mission_report test_mission_report.cpp)
  target_link_libraries(test_mission_report PRIVATE omniflow_mission_report omniflow_test_support
                        omniflow_catch_main omniflow_warnings omniflow::opencv_core
                        omniflow::opencv_imgcodecs)
  catch_discover_tests(test_mission_report TEST_PREFIX "mission: " EXTRA_ARGS --warn NoTests)
endif()

omniflow_add_plugin_test(test_mission_node SOURCES test_mission_node.cpp
                         PLUGINS mission planner omni_controller)
