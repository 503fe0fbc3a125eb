# momp: Mixture of Motion Primitives sign language production on OpenCL.
# One CMake library per folder; each names the libraries it may use, and the `layout` ctest
# fails on an #include that runs against those declarations (docs/architecture.md).
cmake_minimum_required(VERSION 3.20)
project(momp VERSION 0.1.0 LANGUAGES CXX)

option(MOMP_WERROR "Treat compiler warnings as errors" OFF)
option(MOMP_BUILD_TESTS "Build the Catch2 test suite" ON)
option(MOMP_CCACHE "Compile through ccache when it is installed" ON)
set(MOMP_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined")
option(MOMP_FUZZ "Build the libFuzzer targets in tests/fuzz (clang only: the fuzz preset)" OFF)
if(MOMP_FUZZ AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "MOMP_FUZZ needs clang (libFuzzer): configure with the fuzz preset, which uses clang++-14")
endif()

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
if(MOMP_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(MOMP_CCACHE_PROGRAM ccache)
  if(MOMP_CCACHE_PROGRAM)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${MOMP_CCACHE_PROGRAM})
  endif()
endif()

# Required packages fail configure loudly (Debian 12 package names in README.md).
find_package(OpenCL REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
# OpenCV (rendering only): cmake/FindOpenCV.cmake also finds the small per-module packages.
list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc videoio imgcodecs)
# gnuplot is run as a child process by the plots (experiments/render/plot.cpp), not linked: a
# missing one is reported here and is an error naming it when a plot is made.
find_program(MOMP_GNUPLOT gnuplot)

include(cmake/MompHelpers.cmake)

# ---- kernels: every kernels/*.cl (with its #include "*.h") embedded at build time ----
file(GLOB MOMP_KERNEL_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/kernels/*.cl
     ${PROJECT_SOURCE_DIR}/kernels/*.h)
set(MOMP_KERNEL_CPP ${PROJECT_BINARY_DIR}/generated/kernel_sources.cpp)
add_custom_command(
  OUTPUT ${MOMP_KERNEL_CPP}
  COMMAND ${CMAKE_COMMAND} -DKERNEL_DIR=${PROJECT_SOURCE_DIR}/kernels -DOUTPUT=${MOMP_KERNEL_CPP}
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${MOMP_KERNEL_FILES} ${PROJECT_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels")
# The source path lives in this one generated file, not in a -D on every compile, so ccache
# hits across clones in other folders (CCACHE_BASEDIR).
configure_file(cmake/source_dir.cpp.in ${PROJECT_BINARY_DIR}/generated/source_dir.cpp @ONLY)
# The commit is read when the build runs (not at configure time, and not at run time, where the
# tree may have moved on from the binary): every build checks it, the file changes only with it.
set(MOMP_BUILD_COMMIT_CPP ${PROJECT_BINARY_DIR}/generated/build_commit.cpp)
add_custom_target(momp_build_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUTPUT=${MOMP_BUILD_COMMIT_CPP}
          -P ${PROJECT_SOURCE_DIR}/cmake/build_commit.cmake
  BYPRODUCTS ${MOMP_BUILD_COMMIT_CPP}
  COMMENT "Reading the source commit")

# ---- the libraries, bottom up ----
# core: device, program cache, tensors, ops, autograd, parameters, layer base, registry, config.
momp_library(core DIR core
  EXTRA_SOURCES ${MOMP_KERNEL_CPP} ${PROJECT_BINARY_DIR}/generated/source_dir.cpp ${MOMP_BUILD_COMMIT_CPP})
add_dependencies(momp_core momp_build_commit)
target_compile_definitions(momp_core PUBLIC CL_TARGET_OPENCL_VERSION=120)
target_link_libraries(momp_core PUBLIC OpenCL::OpenCL yaml-cpp Eigen3::Eigen
                      nlohmann_json::nlohmann_json Threads::Threads ${CMAKE_DL_LIBS})
# layers: every registered model part (OBJECT, so the linker keeps the registrars).
momp_library(layers DIR layers OBJECT USES core)
# data: corpora, loaders, vocabularies, the synthetic signing renderer.
momp_library(data DIR experiments/data USES core)
# eval: metrics, DTW, greedy decoding.
momp_library(eval DIR experiments/eval USES data layers core)
# train: the trainer and its stages (OBJECT: stages self-register).
momp_library(train DIR experiments/train OBJECT USES eval data layers core)
# testing: the op-case harness, host references and the OpenBLAS peer; only tests and
# benchmarks link it (OBJECT: op-case families self-register).
momp_library(testing DIR tests/support OBJECT USES layers core)
# bench: kernel and decoding benchmarks (functions; the `momp bench` command is in app).
momp_library(bench DIR experiments/bench USES testing train eval data layers core)
# render: skeleton videos, frame strips and gnuplot plots; the only user of OpenCV and gnuplot.
momp_library(render DIR experiments/render USES eval data core)
target_link_libraries(momp_render PRIVATE ${OpenCV_LIBS})
# reproduce: the paper's tables (`momp reproduce`): row runs, results/, Markdown tables.
momp_library(reproduce DIR experiments/reproduce USES train eval data layers core)
# app: the `momp` subcommands, the only code that opens the process-wide device.
momp_library(app DIR experiments/app OBJECT EXCLUDE main.cpp USES bench reproduce train render eval data layers core)
target_link_libraries(momp_app PUBLIC CLI11::CLI11)
target_precompile_headers(momp_app PRIVATE <CLI/CLI.hpp> <nlohmann/json.hpp> <yaml-cpp/yaml.h>
                          <vector> <string> <map> <memory> <functional>)

add_executable(momp experiments/app/main.cpp)
# Object libraries are linked directly: their objects (and registrars) are not transitive.
target_link_libraries(momp PRIVATE momp_app momp_bench momp_reproduce momp_testing momp_train momp_render momp_eval
                      momp_data momp_layers momp_core)
momp_target_defaults(momp)

if(MOMP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  momp_layout_test()
  momp_format_test()
endif()
if(MOMP_FUZZ)
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()

message(STATUS "=== momp configuration ===")
message(STATUS "  build type     : ${CMAKE_BUILD_TYPE}")
message(STATUS "  OpenCL         : ${OpenCL_LIBRARY} (headers ${OpenCL_INCLUDE_DIR})")
message(STATUS "  Eigen          : ${Eigen3_VERSION}")
message(STATUS "  yaml-cpp       : ${yaml-cpp_VERSION}")
message(STATUS "  OpenCV         : ${OpenCV_VERSION} (${OpenCV_FIND_DETAILS}; ${OpenCV_LIBS})")
if(MOMP_GNUPLOT)
  message(STATUS "  gnuplot        : ${MOMP_GNUPLOT}")
else()
  message(STATUS "  gnuplot        : not found (plots will fail naming it: install gnuplot-nox)")
endif()
message(STATUS "  kernels        : ${MOMP_KERNEL_FILES}")
message(STATUS "  compiler cache : ${CMAKE_CXX_COMPILER_LAUNCHER}")
message(STATUS "  sanitizers     : ${MOMP_SANITIZE}")
message(STATUS "  tests          : ${MOMP_BUILD_TESTS}")
message(STATUS "  fuzz targets   : ${MOMP_FUZZ}")
