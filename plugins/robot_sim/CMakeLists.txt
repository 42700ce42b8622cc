# The models are a plain library, so their tests drive them without the framework.
add_library(omniflow_robot_model STATIC omni_robot_model.cpp)
target_include_directories(omniflow_robot_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_robot_model PUBLIC omniflow_plugin_api PRIVATE omniflow_warnings)

omniflow_add_plugin(robot_sim SOURCES robot_sim.cpp LIBRARIES omniflow_robot_model fmt::fmt)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_omni_robot_model test_omni_robot_model.cpp)
  target_link_libraries(test_omni_robot_model PRIVATE omniflow_robot_model omniflow_catch_main
                        omniflow_warnings)
  catch_discover_tests(test_omni_robot_model TEST_PREFIX "robot_sim: " EXTRA_ARGS --warn NoTests)
endif()
omniflow_add_plugin_test(test_robot_sim_node SOURCES test_robot_sim_node.cpp
                         PLUGINS robot_sim)
