find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED)  # header-only Boost.Math for chi-square quantiles

# The filter itself is a plain library, so its statistical tests drive it without the framework.
add_library(omniflow_planar_kalman_filter STATIC planar_kalman_filter.cpp)
target_include_directories(omniflow_planar_kalman_filter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_planar_kalman_filter PUBLIC Eigen3::Eigen Boost::headers
                      omniflow_plugin_api PRIVATE omniflow_warnings)

omniflow_add_plugin(kalman_filter SOURCES kalman_filter.cpp
                    LIBRARIES omniflow_planar_kalman_filter fmt::fmt)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_planar_kalman_filter test_planar_kalman_filter.cpp)
  target_link_libraries(test_planar_kalman_filter PRIVATE omniflow_planar_kalman_filter
                        omniflow_catch_main omniflow_warnings)
  target_compile_definitions(test_planar_kalman_filter PRIVATE
                             $<$<BOOL:${OMNIFLOW_SANITIZE}>:OMNIFLOW_SANITIZE_BUILD>)
  catch_discover_tests(test_planar_kalman_filter TEST_PREFIX "kalman_filter: "
                       EXTRA_ARGS --warn NoTests)
endif()
omniflow_add_plugin_test(test_kalman_filter_node SOURCES test_kalman_filter_node.cpp
                         PLUGINS kalman_filter)
