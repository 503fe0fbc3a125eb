# One Catch2 executable; ctest lists every TEST_CASE. A test that needs ../shared/data (or torch)
# and finds it missing prints "SKIPPED: <reason>", which ctest reports as skipped, never passed.
find_package(Catch2 2 REQUIRED)
include(Catch)

set(MOMP_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data")
configure_file(test_paths.cpp.in ${PROJECT_BINARY_DIR}/generated/test_paths.cpp.in @ONLY)
file(GENERATE OUTPUT ${PROJECT_BINARY_DIR}/generated/test_paths.cpp
     INPUT ${PROJECT_BINARY_DIR}/generated/test_paths.cpp.in)

file(GLOB MOMP_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
# ctest splits a discovered name at ';' into two tests that match nothing and pass: refuse one.
foreach(src ${MOMP_TEST_SOURCES})
  file(STRINGS ${src} bad REGEX "TEST_CASE\\(\"[^\"]*;")
  if(bad)
    message(FATAL_ERROR "${src}: a TEST_CASE name holds ';', which ctest splits into tests that never run: ${bad}")
  endif()
endforeach()
# tests/fuzz/fuzz_targets.cpp: the fuzz targets, replayed over their seeds and regression
# inputs by tests/test_inputs.cpp (the fuzz preset builds them for libFuzzer).
add_executable(momp_tests ${MOMP_TEST_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/fuzz_targets.cpp
                          ${PROJECT_BINARY_DIR}/generated/test_paths.cpp)
target_link_libraries(momp_tests PRIVATE momp_app momp_bench momp_reproduce momp_testing momp_train momp_render momp_eval
                      momp_data momp_layers momp_core Catch2::Catch2)
momp_target_defaults(momp_tests)
target_precompile_headers(momp_tests PRIVATE <catch2/catch.hpp> <nlohmann/json.hpp> <vector> <string>)
# main.cpp defines CATCH_CONFIG_RUNNER before including Catch: it must not see the precompiled copy.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/main.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
add_dependencies(momp_tests momp)

# One PoCL kernel cache for every build of the suite (release and sanitizer passes share it).
set(MOMP_POCL_CACHE_DIR "${PROJECT_BINARY_DIR}/pocl-cache" CACHE PATH "POCL_CACHE_DIR for ctest")
# Test cases tagged [slow] (the training-heavy ones) get the ctest label `slow`: the release
# pass runs them, the sanitizer pass leaves them out (CMakePresets.json).
catch_discover_tests(momp_tests TEST_SPEC "~[slow]"
  PROPERTIES SKIP_REGULAR_EXPRESSION "SKIPPED:"
  ENVIRONMENT "POCL_CACHE_DIR=${MOMP_POCL_CACHE_DIR}"
  DISCOVERY_TIMEOUT 60)
catch_discover_tests(momp_tests TEST_SPEC "[slow]"
  PROPERTIES SKIP_REGULAR_EXPRESSION "SKIPPED:" LABELS slow
  ENVIRONMENT "POCL_CACHE_DIR=${MOMP_POCL_CACHE_DIR}"
  DISCOVERY_TIMEOUT 60)

# The quickstart's tiny variant, as CI runs it (README; experiments/quickstart.sh): renders a
# corpus, trains the back-translation evaluator and MOMP, tests, produces two sentences, and fails
# unless the dev DTW is at most 0.8x the mean-pose baseline's and the evaluator's dev ceiling
# reaches testing.bt_bleu4_floor. About 4 minutes on the shared 2-core machine (README).
add_test(NAME "quickstart --tiny"
         COMMAND bash ${PROJECT_SOURCE_DIR}/experiments/quickstart.sh --tiny --no-install
                 --momp $<TARGET_FILE:momp> --out ${PROJECT_BINARY_DIR}/quickstart-tiny)
set_tests_properties("quickstart --tiny" PROPERTIES LABELS slow TIMEOUT 900
                     ENVIRONMENT "POCL_CACHE_DIR=${MOMP_POCL_CACHE_DIR}")
