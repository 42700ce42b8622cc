omniflow_find_opencv(core imgcodecs)

# The index readers are a plain library, so their tests need no framework.
add_library(omniflow_sequence_index STATIC sequence_index.cpp)
target_include_directories(omniflow_sequence_index PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_sequence_index PUBLIC fmt::fmt PRIVATE omniflow_warnings)

omniflow_add_plugin(camera_sequence SOURCES camera_sequence.cpp
  LIBRARIES omniflow_sequence_index omniflow_camera_driver omniflow::opencv_imgcodecs fmt::fmt)

omniflow_add_plugin_test(test_camera_sequence SOURCES test_camera_sequence.cpp
  PLUGINS camera_sequence)
if(TARGET test_camera_sequence)
  target_link_libraries(test_camera_sequence PRIVATE omniflow_sequence_index omniflow_camera_driver
    omniflow::opencv_core omniflow::opencv_imgcodecs)
  target_compile_definitions(test_camera_sequence PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
