# Hardware access: cameras (V4L2, calibration and undistortion) now; SocketCAN and the motor
# protocols with the drive issue. Plugins depend on drivers; the framework never does.
omniflow_find_opencv(core imgproc calib3d videoio)

add_library(omniflow_camera_driver STATIC camera/src/camera_calibration.cpp camera/src/v4l2_camera.cpp)
target_include_directories(omniflow_camera_driver PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/camera/include)
target_link_libraries(omniflow_camera_driver
  PUBLIC omniflow_plugin_api omniflow::opencv_core yaml-cpp fmt::fmt Threads::Threads
  PRIVATE omniflow_warnings omniflow::opencv_imgproc omniflow::opencv_calib3d omniflow::opencv_videoio)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_camera_driver camera/test_camera_driver.cpp)
  target_link_libraries(test_camera_driver PRIVATE omniflow_camera_driver omniflow_catch_main
                        omniflow_warnings omniflow::opencv_calib3d omniflow::opencv_imgproc)
  target_compile_definitions(test_camera_driver PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  catch_discover_tests(test_camera_driver TEST_PREFIX "camera driver: " EXTRA_ARGS --warn NoTests)
endif()
