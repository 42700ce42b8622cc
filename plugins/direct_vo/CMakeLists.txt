find_package(Eigen3 3.3 REQUIRED NO_MODULE)

# The method is a plain library: the node, the tests and the benchmark drive it directly.
omniflow_find_opencv(core features2d calib3d)

add_library(omniflow_direct_vo_core STATIC visual_odometry.cpp image_pyramid.cpp
  point_selection.cpp two_view.cpp manhattan_heading.cpp)
target_include_directories(omniflow_direct_vo_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_direct_vo_core PUBLIC omniflow_plugin_api Eigen3::Eigen
  PRIVATE omniflow_warnings omniflow::opencv_core omniflow::opencv_features2d
  omniflow::opencv_calib3d)

omniflow_add_plugin(direct_vo SOURCES direct_vo.cpp LIBRARIES omniflow_direct_vo_core fmt::fmt)

omniflow_add_plugin_test(test_direct_vo SOURCES test_direct_vo.cpp
  PLUGINS direct_vo camera_sim robot_sim synthetic_camera map_server mission planner omni_controller kalman_filter)
if(TARGET test_direct_vo)
  target_link_libraries(test_direct_vo PRIVATE omniflow_direct_vo_core omniflow_warehouse_renderer)
  target_compile_definitions(test_direct_vo PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
