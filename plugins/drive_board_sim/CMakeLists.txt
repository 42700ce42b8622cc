# The boards' protocol logic is a plain library, so tests drive it frame by frame.
add_library(omniflow_drive_board_model STATIC board_model.cpp)
target_include_directories(omniflow_drive_board_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(omniflow_drive_board_model PUBLIC omniflow_can_driver PRIVATE omniflow_warnings)
set_target_properties(omniflow_drive_board_model PROPERTIES POSITION_INDEPENDENT_CODE ON)

omniflow_add_plugin(drive_board_sim SOURCES drive_board_sim.cpp
                    LIBRARIES omniflow_drive_board_model omniflow_can_port fmt::fmt)
