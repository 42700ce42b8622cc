# The host's protocol logic and watchdogs are a plain library, so tests drive them frame by frame.
add_library(omniflow_drive_link STATIC drive_link.cpp)
target_include_directories(omniflow_drive_link PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_drive_link PUBLIC omniflow_can_driver omniflow_plugin_api
                      PRIVATE omniflow_warnings)
set_target_properties(omniflow_drive_link PROPERTIES POSITION_INDEPENDENT_CODE ON)

omniflow_add_plugin(omni_drive SOURCES omni_drive.cpp LIBRARIES omniflow_drive_link omniflow_can_port
                    fmt::fmt)
omniflow_add_plugin_test(test_omni_drive_node SOURCES test_omni_drive_node.cpp
                         PLUGINS omni_drive drive_board_sim robot_sim)
if(OMNIFLOW_BUILD_TESTS)
  target_link_libraries(test_omni_drive_node PRIVATE omniflow_can_port fmt::fmt)
  target_include_directories(test_omni_drive_node PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()

# On a real vcan0 inside User Mode Linux: the tour on two sockets, and the watchdogs across
# processes that are killed (vcan-check). Release build only (UML's 512 MB cannot hold the
# sanitizer's shadow memory); serial, because UML's timing is what it measures.
if(OMNIFLOW_BUILD_TESTS AND NOT OMNIFLOW_SANITIZE)
  foreach(protocol stm32 cia402)
    add_test(NAME "omni_drive: on a real vcan0 in User Mode Linux, ${protocol}: the tour, a killed board, a killed host"
             COMMAND ${CMAKE_SOURCE_DIR}/scripts/in-uml-vcan ${CMAKE_CURRENT_SOURCE_DIR}/vcan-check
                     $<TARGET_FILE:omniflow> ${CMAKE_BINARY_DIR}/tests/fixture_plugins ${protocol})
    set_tests_properties("omni_drive: on a real vcan0 in User Mode Linux, ${protocol}: the tour, a killed board, a killed host"
                         PROPERTIES RUN_SERIAL TRUE)
  endforeach()
endif()
