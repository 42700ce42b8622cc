# libFuzzer targets (clang only): configured by scripts/fuzz in build-fuzz with
# -DOMNIFLOW_FUZZ=ON, where everything is compiled with ASan, UBSan and fuzzer coverage.
set(OMNIFLOW_FUZZ_PLUGIN_DIR "${CMAKE_SOURCE_DIR}/build/lib/omniflow/plugins" CACHE PATH
    "Plugins whose descriptors fuzz_graph checks graphs against (the normal build's)")

function(omniflow_fuzz_target name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE omniflow_warnings ${ARGN})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(${name} PRIVATE OMNIFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                             OMNIFLOW_FUZZ_PLUGIN_DIR="${OMNIFLOW_FUZZ_PLUGIN_DIR}")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  add_dependencies(omniflow_fuzz ${name})
endfunction()

add_custom_target(omniflow_fuzz)
omniflow_fuzz_target(fuzz_graph omniflow_framework)
omniflow_fuzz_target(fuzz_mcap omniflow_framework)
omniflow_fuzz_target(fuzz_cdr omniflow_framework)
omniflow_fuzz_target(fuzz_map_yaml omniflow_map_file)
omniflow_fuzz_target(fuzz_movingai omniflow_grid_search)
omniflow_fuzz_target(fuzz_can_frame omniflow_can_driver)

add_executable(omniflow_fuzz_seeds make_seeds.cpp)
target_link_libraries(omniflow_fuzz_seeds PRIVATE omniflow_framework omniflow_warnings)
set_target_properties(omniflow_fuzz_seeds PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
add_dependencies(omniflow_fuzz omniflow_fuzz_seeds)
