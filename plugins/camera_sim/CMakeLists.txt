omniflow_find_opencv(core imgproc imgcodecs)

# World and renderer are a plain library: the tests and the benchmark drive them directly.
add_library(omniflow_warehouse_renderer STATIC world.cpp renderer.cpp sensor_effects.cpp)
target_include_directories(omniflow_warehouse_renderer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_warehouse_renderer
  PUBLIC omniflow_plugin_api
  PRIVATE omniflow_warnings omniflow_map_file omniflow_camera_driver omniflow::opencv_core
          omniflow::opencv_imgproc omniflow::opencv_imgcodecs yaml-cpp fmt::fmt)

omniflow_add_plugin(camera_sim SOURCES camera_sim.cpp LIBRARIES omniflow_warehouse_renderer fmt::fmt)

omniflow_add_plugin_test(test_camera_sim SOURCES test_camera_sim.cpp PLUGINS camera_sim robot_sim)
if(TARGET test_camera_sim)
  add_dependencies(test_camera_sim omniflow_pose_source)
endif()
if(TARGET test_camera_sim)
  target_link_libraries(test_camera_sim PRIVATE omniflow_warehouse_renderer omniflow_camera_driver
    omniflow::opencv_core omniflow::opencv_imgcodecs)
  target_compile_definitions(test_camera_sim PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
