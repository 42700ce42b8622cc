omniflow_find_opencv(core imgcodecs)

add_library(omniflow_map_file STATIC map_file.cpp)
target_include_directories(omniflow_map_file PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_map_file PUBLIC omniflow_plugin_api
                      PRIVATE omniflow_warnings omniflow_yaml_file omniflow::opencv_core
                      omniflow::opencv_imgcodecs)

omniflow_add_plugin(map_server SOURCES map_server.cpp LIBRARIES omniflow_map_file)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_map_file test_map_file.cpp)
  target_link_libraries(test_map_file PRIVATE omniflow_map_file omniflow_test_support
                        omniflow_catch_main omniflow_warnings)
  target_compile_definitions(test_map_file PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  catch_discover_tests(test_map_file TEST_PREFIX "map_server: " EXTRA_ARGS --warn NoTests)
endif()
