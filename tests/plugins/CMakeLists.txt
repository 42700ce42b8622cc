# Test fixture plugins. The good ones share one directory; each broken one gets its own, so it
# only disturbs the tests that point at it.
set(OMNIFLOW_TEST_PLUGIN_DIR ${CMAKE_BINARY_DIR}/tests/fixture_plugins PARENT_SCOPE)
set(FIXTURE_DIR ${CMAKE_BINARY_DIR}/tests/fixture_plugins)
set(BROKEN_DIR ${CMAKE_BINARY_DIR}/tests/broken_plugins)
set(BROKEN_PLUGIN_DIR ${BROKEN_DIR} PARENT_SCOPE)

foreach(fixture counter_source scalar_probe image_probe grid_source pose_source wheel_command_source)
  omniflow_add_plugin(${fixture} SOURCES ${fixture}.cpp OUTPUT_DIRECTORY ${FIXTURE_DIR})
endforeach()

add_library(omniflow_ghost SHARED ghost.cpp)
set_target_properties(omniflow_ghost PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${BROKEN_DIR}/ghost_lib)

set(kinds bad_abi no_entry unresolved_symbol missing_dependency bad_port_type twin_a twin_b)
set(codes 1 2 3 4 5 6 6)
foreach(kind code IN ZIP_LISTS kinds codes)
  omniflow_add_plugin(broken_${kind} SOURCES broken.cpp OUTPUT_DIRECTORY ${BROKEN_DIR}/${kind})
  target_compile_definitions(omniflow_broken_${kind} PRIVATE BROKEN_KIND=${code})
  target_compile_options(omniflow_broken_${kind} PRIVATE -Wno-unused-function)
endforeach()
# The twins must be found under the same file name pattern but be different files.
set_target_properties(omniflow_broken_twin_a PROPERTIES OUTPUT_NAME omniflow_twin)
set_target_properties(omniflow_broken_twin_b PROPERTIES OUTPUT_NAME omniflow_twin)
target_link_libraries(omniflow_broken_missing_dependency PRIVATE omniflow_ghost)
# No RPATH: at load time the ghost library cannot be found, which is the point.
set_target_properties(omniflow_broken_missing_dependency PROPERTIES SKIP_BUILD_RPATH TRUE)
