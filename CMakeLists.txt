cmake_minimum_required(VERSION 3.25)
project(omniflow VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(OMNIFLOW_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(OMNIFLOW_BUILD_TESTS "Build the tests" ON)
option(OMNIFLOW_BUILD_BENCH "Build the benchmarks" ON)
option(OMNIFLOW_FUZZ "Build the libFuzzer targets (clang; see tests/fuzz/README.md)" OFF)

include(GNUInstallDirs)

# Everything we write is compiled with these; third-party headers come in as SYSTEM.
add_library(omniflow_warnings INTERFACE)
target_compile_options(omniflow_warnings INTERFACE -Wall -Wextra -Werror -Wpedantic)
if(OMNIFLOW_SANITIZE)
  # -O1 keeps the stack traces readable while making Eigen and the long simulations about ten
  # times faster than -O0, which keeps the sanitizer test run within CI's budget.
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all -O1)
  add_link_options(-fsanitize=address,undefined)
endif()
if(OMNIFLOW_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "OMNIFLOW_FUZZ needs clang (libFuzzer): configure with CXX=clang++")
  endif()
  # Coverage for libFuzzer on everything we compile, and the sanitizers that turn silent
  # corruption into findings. The fuzz targets add the libFuzzer main when they link.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer -g -O1)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(CycloneDDS 0.10 REQUIRED)  # DDS publishing, remote commands, the monitor (cyclonedds-dev)
find_package(Threads REQUIRED)

# OpenCV's CMake package comes only with libopencv-dev, which pulls ~150 packages (Qt, VTK,
# MPI). The modules we use have their own -dev packages, so they are found one by one.
function(omniflow_find_opencv)
  find_path(OMNIFLOW_OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
  foreach(module ${ARGN})
    if(NOT TARGET omniflow::opencv_${module})
      find_library(OMNIFLOW_OPENCV_${module} opencv_${module} REQUIRED)
      add_library(omniflow::opencv_${module} UNKNOWN IMPORTED GLOBAL)
      set_target_properties(omniflow::opencv_${module} PROPERTIES
        IMPORTED_LOCATION ${OMNIFLOW_OPENCV_${module}}
        INTERFACE_SYSTEM_INCLUDE_DIRECTORIES ${OMNIFLOW_OPENCV_INCLUDE_DIR}
        INTERFACE_INCLUDE_DIRECTORIES ${OMNIFLOW_OPENCV_INCLUDE_DIR})
    endif()
  endforeach()
endfunction()

# Where the framework looks for plugins when nothing else is said (see docs/plugins.md).
set(OMNIFLOW_PLUGIN_OUTPUT_DIR ${CMAKE_BINARY_DIR}/lib/omniflow/plugins)
set(OMNIFLOW_PLUGIN_INSTALL_DIR ${CMAKE_INSTALL_FULL_LIBDIR}/omniflow/plugins)

# omniflow_add_plugin(NAME SOURCES...): one plugin = one shared library exporting one entry point.
function(omniflow_add_plugin name)
  cmake_parse_arguments(ARG "" "OUTPUT_DIRECTORY" "SOURCES;LIBRARIES" ${ARGN})
  if(NOT ARG_OUTPUT_DIRECTORY)
    set(ARG_OUTPUT_DIRECTORY ${OMNIFLOW_PLUGIN_OUTPUT_DIR})
  endif()
  add_library(omniflow_${name} MODULE ${ARG_SOURCES})
  target_link_libraries(omniflow_${name} PRIVATE omniflow_plugin_api omniflow_warnings ${ARG_LIBRARIES})
  set_target_properties(omniflow_${name} PROPERTIES
    PREFIX ""
    OUTPUT_NAME omniflow_${name}
    LIBRARY_OUTPUT_DIRECTORY ${ARG_OUTPUT_DIRECTORY}
    CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON)
  if(ARG_OUTPUT_DIRECTORY STREQUAL OMNIFLOW_PLUGIN_OUTPUT_DIR)
    install(TARGETS omniflow_${name} LIBRARY DESTINATION ${OMNIFLOW_PLUGIN_INSTALL_DIR})
  endif()
endfunction()

# omniflow_add_plugin_test(NAME SOURCES... [PLUGINS p...]): a plugin's own Catch2 test, run
# through the framework with the named plugins built first.
function(omniflow_add_plugin_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PLUGINS" ${ARGN})
  if(NOT OMNIFLOW_BUILD_TESTS)
    return()
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE omniflow_test_support omniflow_catch_main omniflow_warnings)
  foreach(plugin ${ARG_PLUGINS})
    add_dependencies(${name} omniflow_${plugin})
  endforeach()
  catch_discover_tests(${name} TEST_PREFIX "${name}: " EXTRA_ARGS --warn NoTests)
endfunction()

if(OMNIFLOW_BUILD_TESTS)
  enable_testing()
  find_package(Catch2 2 REQUIRED)
  include(Catch)
  add_library(omniflow_catch_main STATIC tests/catch_main.cpp)
  target_link_libraries(omniflow_catch_main PUBLIC Catch2::Catch2)
endif()

add_subdirectory(framework)
add_subdirectory(drivers)
add_subdirectory(plugins)
if(OMNIFLOW_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(OMNIFLOW_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(OMNIFLOW_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
