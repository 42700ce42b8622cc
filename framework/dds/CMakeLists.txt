# omniflow on DDS (docs/dds.md). Cyclone DDS's C API; the types come from idlc, compiled from the
# committed IDL.
#   omniflow_dds_core: type support, CDR bridge, readers and writers. Framework headers only, so
#                      plugins (remote_commands) link it without the framework's library.
#   omniflow_dds:      the publisher `omniflow run` attaches to a graph with a `dds:` section.
enable_language(C)

idlc_generate(TARGET omniflow_dds_types
  FILES ${PROJECT_SOURCE_DIR}/framework/idl/omniflow.idl
        ${PROJECT_SOURCE_DIR}/framework/idl/ros2_messages.idl
  DEFAULT_EXTENSIBILITY final)

find_package(OpenSSL REQUIRED)  # SHA-256 of ROS 2's type hash (libssl-dev)
add_library(omniflow_dds_core STATIC src/dds.cpp src/reader.cpp src/ros2_type_hash.cpp)
target_include_directories(omniflow_dds_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(omniflow_dds_core
  PUBLIC omniflow_plugin_api CycloneDDS::ddsc fmt::fmt Threads::Threads
  PRIVATE omniflow_dds_types OpenSSL::Crypto omniflow_warnings)

add_library(omniflow_dds STATIC src/publisher.cpp)
target_link_libraries(omniflow_dds
  PUBLIC omniflow_dds_core omniflow_framework
  PRIVATE omniflow_warnings)
