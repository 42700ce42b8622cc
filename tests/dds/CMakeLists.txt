# The ROS 2 profile read by a program with nothing of omniflow's: its types are compiled from the
# .msg definitions in msg/ (msg_to_idl.py), not from framework/idl.
enable_language(C)
find_package(Python3 REQUIRED COMPONENTS Interpreter)
file(GLOB ros2_msg_files ${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg)
set(from_msg_idl ${CMAKE_CURRENT_BINARY_DIR}/ros2_from_msg.idl)
add_custom_command(OUTPUT ${from_msg_idl}
  COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/msg_to_idl.py
          ${CMAKE_CURRENT_SOURCE_DIR}/msg ${from_msg_idl}
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/msg_to_idl.py ${ros2_msg_files}
  COMMENT "ROS 2 .msg -> IDL for the independent subscriber")
add_custom_target(ros2_from_msg_idl DEPENDS ${from_msg_idl})
idlc_generate(TARGET ros2_from_msg_types FILES ${from_msg_idl} DEFAULT_EXTENSIBILITY final)
add_dependencies(ros2_from_msg_types ros2_from_msg_idl)
add_executable(dds_ros2_subscriber ros2_subscriber.c)
target_link_libraries(dds_ros2_subscriber PRIVATE ros2_from_msg_types CycloneDDS::ddsc m)
target_compile_options(dds_ros2_subscriber PRIVATE -Wall -Wextra -Werror)
set_target_properties(dds_ros2_subscriber PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

add_test(NAME "dds: two processes on loopback: monitor, late joiner, ROS 2 subscriber, remote goal, refusals, replay"
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/dds-check $<TARGET_FILE:omniflow>
                 $<TARGET_FILE:dds_ros2_subscriber>)
set_tests_properties("dds: two processes on loopback: monitor, late joiner, ROS 2 subscriber, remote goal, refusals, replay"
                     PROPERTIES TIMEOUT 300)
