# momp: Mixture of Motion Primitives sign language production on OpenCL.
cmake_minimum_required(VERSION 3.20)
project(momp VERSION 0.1.0 LANGUAGES CXX)

option(MOMP_WERROR "Treat compiler warnings as errors" OFF)
option(MOMP_BUILD_TESTS "Build the Catch2 test suite" ON)
set(MOMP_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Required packages fail configure loudly (Debian 12 package names in README.md).
find_package(OpenCL REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)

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

# ---- core: device, program cache, tensors, ops, autograd, registry, config ----
file(GLOB MOMP_CORE_SOURCES CONFIGURE_DEPENDS core/*.cpp)
add_library(momp_core STATIC ${MOMP_CORE_SOURCES} ${MOMP_KERNEL_CPP})
add_library(momp::core ALIAS momp_core)
target_include_directories(momp_core PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(momp_core PUBLIC CL_TARGET_OPENCL_VERSION=120
                           MOMP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(momp_core PUBLIC OpenCL::OpenCL yaml-cpp Eigen3::Eigen
                      nlohmann_json::nlohmann_json Threads::Threads ${CMAKE_DL_LIBS})
momp_target_defaults(momp_core)

# ---- layers and experiments: OBJECT libraries so self-registering entries are kept ----
file(GLOB MOMP_LAYER_SOURCES CONFIGURE_DEPENDS layers/*.cpp)
file(GLOB_RECURSE MOMP_EXPERIMENT_SOURCES CONFIGURE_DEPENDS experiments/*.cpp)
list(FILTER MOMP_EXPERIMENT_SOURCES EXCLUDE REGEX "experiments/cli/main\\.cpp$")
add_library(momp_objects OBJECT ${MOMP_LAYER_SOURCES} ${MOMP_EXPERIMENT_SOURCES})
target_link_libraries(momp_objects PUBLIC momp_core CLI11::CLI11)
momp_target_defaults(momp_objects)
# CLI11 is header-only and heavy; precompiling it keeps CI's two full builds short.
target_precompile_headers(momp_objects PRIVATE <CLI/CLI.hpp> <nlohmann/json.hpp> <yaml-cpp/yaml.h>
                          <vector> <string> <map> <memory> <functional>)

add_executable(momp experiments/cli/main.cpp)
target_link_libraries(momp PRIVATE momp_objects momp_core)
momp_target_defaults(momp)

if(MOMP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

message(STATUS "=== momp configuration ===")
message(STATUS "  build type     : ${CMAKE_BUILD_TYPE}")
message(STATUS "  OpenCL         : ${OpenCL_LIBRARY} (headers ${OpenCL_INCLUDE_DIR})")
message(STATUS "  Eigen          : ${Eigen3_VERSION}")
message(STATUS "  yaml-cpp       : ${yaml-cpp_VERSION}")
message(STATUS "  kernels        : ${MOMP_KERNEL_FILES}")
message(STATUS "  sanitizers     : ${MOMP_SANITIZE}")
message(STATUS "  tests          : ${MOMP_BUILD_TESTS}")
