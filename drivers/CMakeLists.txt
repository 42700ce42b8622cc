# Hardware access: cameras (V4L2, calibration and undistortion) now; SocketCAN and the motor
# protocols with the drive issue. Plugins depend on drivers; the framework never does.
omniflow_find_opencv(core imgproc calib3d videoio)

# YAML files with file:line:column errors, for every loader of configuration files.
add_library(omniflow_yaml_file INTERFACE)
target_include_directories(omniflow_yaml_file INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/common/include)
target_link_libraries(omniflow_yaml_file INTERFACE omniflow_plugin_api yaml-cpp fmt::fmt)

add_library(omniflow_camera_driver STATIC camera/src/camera_calibration.cpp camera/src/v4l2_camera.cpp)
target_include_directories(omniflow_camera_driver PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/camera/include)
target_link_libraries(omniflow_camera_driver
  PUBLIC omniflow_plugin_api omniflow_yaml_file omniflow::opencv_core Threads::Threads ${CMAKE_DL_LIBS}
  PRIVATE omniflow_warnings omniflow::opencv_imgproc omniflow::opencv_calib3d)
target_compile_definitions(omniflow_camera_driver PRIVATE
  OMNIFLOW_BACKEND_BUILD_DIR="${CMAKE_BINARY_DIR}/lib/omniflow/backends")

# OpenCV's videoio (and the ~250 libraries behind it) only in a backend that camera_v4l2 opens
# at start(), so that plugin discovery does not load them (camera/src/v4l2_camera.cpp).
add_library(omniflow_v4l2_backend MODULE camera/src/v4l2_backend.cpp)
target_include_directories(omniflow_v4l2_backend PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/camera/include)
target_link_libraries(omniflow_v4l2_backend PRIVATE omniflow_plugin_api omniflow_warnings fmt::fmt
  omniflow::opencv_core omniflow::opencv_imgproc omniflow::opencv_videoio)
set_target_properties(omniflow_v4l2_backend PROPERTIES PREFIX "" OUTPUT_NAME omniflow_v4l2_backend
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib/omniflow/backends CXX_VISIBILITY_PRESET hidden)
install(TARGETS omniflow_v4l2_backend LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/omniflow/backends)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_camera_driver camera/test_camera_driver.cpp)
  target_link_libraries(test_camera_driver PRIVATE omniflow_camera_driver omniflow_catch_main
                        omniflow_warnings omniflow::opencv_calib3d omniflow::opencv_imgproc)
  target_compile_definitions(test_camera_driver PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    OMNIFLOW_BACKEND_BUILD_DIR="${CMAKE_BINARY_DIR}/lib/omniflow/backends"
    $<$<BOOL:${OMNIFLOW_SANITIZE}>:OMNIFLOW_SANITIZE_BUILD>)
  add_dependencies(test_camera_driver omniflow_v4l2_backend)
  catch_discover_tests(test_camera_driver TEST_PREFIX "camera driver: " EXTRA_ARGS --warn NoTests)
endif()

# CAN: frames, the in-process virtual bus and SocketCAN, and the drive protocols' codecs.
add_library(omniflow_can_driver STATIC can/src/virtual_can_bus.cpp can/src/socket_can_bus.cpp
            can/src/stm32_drive_protocol.cpp can/src/cia402_protocol.cpp)
target_include_directories(omniflow_can_driver PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/can/include)
target_link_libraries(omniflow_can_driver PUBLIC fmt::fmt PRIVATE omniflow_warnings)
set_target_properties(omniflow_can_driver PROPERTIES POSITION_INDEPENDENT_CODE ON)
# The CanFrames port as a virtual bus (drivers/can/include/omniflow/drivers/can_port.hpp).
add_library(omniflow_can_port INTERFACE)
target_link_libraries(omniflow_can_port INTERFACE omniflow_can_driver omniflow_plugin_api)

if(OMNIFLOW_BUILD_TESTS)
  add_executable(test_can_driver can/test_can_driver.cpp can/test_cia402_protocol.cpp)
  target_link_libraries(test_can_driver PRIVATE omniflow_can_driver omniflow_catch_main
                        omniflow_warnings)
  catch_discover_tests(test_can_driver TEST_PREFIX "can driver: " EXTRA_ARGS --warn NoTests)
  # The host kernel has no CAN; User Mode Linux's has, and runs the [.vcan] tests on a real
  # vcan0. Not in the sanitizer build: its shadow memory does not fit UML's 512 MB.
  if(NOT OMNIFLOW_SANITIZE)
    add_test(NAME "can driver: SocketCAN on a real vcan inside User Mode Linux"
             COMMAND ${CMAKE_SOURCE_DIR}/scripts/in-uml-vcan $<TARGET_FILE:test_can_driver> [vcan])
    add_test(NAME "can driver: candump sees the documented bytes, cansend's frames are handled"
             COMMAND ${CMAKE_SOURCE_DIR}/scripts/in-uml-vcan
                     ${CMAKE_CURRENT_SOURCE_DIR}/can/candump-check $<TARGET_FILE:test_can_driver>)
  endif()
endif()
