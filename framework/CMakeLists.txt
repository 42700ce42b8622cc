configure_file(include/omniflow/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/include/omniflow/version.hpp @ONLY)

# What a plugin compiles against: headers only, no link-time dependency on the framework, so a
# plugin can be loaded into any framework build with the same ABI version.
add_library(omniflow_plugin_api INTERFACE)
target_include_directories(omniflow_plugin_api INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>)
target_compile_features(omniflow_plugin_api INTERFACE cxx_std_20)

add_library(omniflow_framework STATIC
  src/diagnostics.cpp
  src/graph.cpp
  src/histogram.cpp
  src/mcap.cpp
  src/message_ring.cpp
  src/message_types.cpp
  src/recorder.cpp
  src/replay.cpp
  src/plugin_registry.cpp
  src/scheduler.cpp
  src/trajectory_eval.cpp)
find_package(Boost 1.74 REQUIRED)  # header-only Boost.CRC for MCAP
find_package(zstd 1.4 REQUIRED CONFIG)  # MCAP chunk compression (libzstd-dev)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)  # trajectory alignment (Umeyama)
target_link_libraries(omniflow_framework
  PUBLIC omniflow_plugin_api yaml-cpp fmt::fmt Threads::Threads Eigen3::Eigen ${CMAKE_DL_LIBS}
  PRIVATE Boost::headers zstd::libzstd_shared
  PRIVATE omniflow_warnings)
target_compile_definitions(omniflow_framework PRIVATE
  OMNIFLOW_BUILD_PLUGIN_DIR="${OMNIFLOW_PLUGIN_OUTPUT_DIR}"
  OMNIFLOW_INSTALL_PLUGIN_DIR="${OMNIFLOW_PLUGIN_INSTALL_DIR}")

omniflow_find_opencv(core imgproc imgcodecs)
add_executable(omniflow cli/main.cpp cli/log_commands.cpp cli/eval_traj.cpp cli/monitor.cpp)
target_link_libraries(omniflow PRIVATE omniflow_framework CLI11::CLI11 omniflow_warnings
  omniflow::opencv_core omniflow::opencv_imgproc omniflow::opencv_imgcodecs)
set_target_properties(omniflow PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
install(TARGETS omniflow RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

add_subdirectory(dds)
target_link_libraries(omniflow PRIVATE omniflow_dds)
