# libFuzzer targets (the `fuzz` preset: clang++-14, ASan + UBSan, every library built with
# -fsanitize=fuzzer-no-link). Each target gets a ctest: a fixed-seed, fixed-count run over its
# seed corpus (configs/ and tests/fuzz/corpus/<target>/), new inputs going to a corpus folder
# in the build tree. docs/inputs.md, Fuzzing, has the long run.
set(MOMP_FUZZ_RUNS 8000 CACHE STRING "libFuzzer -runs of each fuzz ctest")
add_library(momp_fuzz_targets OBJECT fuzz_targets.cpp)
target_link_libraries(momp_fuzz_targets PUBLIC momp_train momp_eval momp_data momp_layers momp_core)
momp_target_defaults(momp_fuzz_targets)
set(seeds_config ${PROJECT_SOURCE_DIR}/configs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/config)
set(seeds_pt_files ${CMAKE_CURRENT_SOURCE_DIR}/corpus/pt_files)
set(seeds_score ${CMAKE_CURRENT_SOURCE_DIR}/corpus/score)
foreach(target config pt_files score)
  add_executable(fuzz_${target} fuzz_main.cpp)
  target_compile_definitions(fuzz_${target} PRIVATE MOMP_FUZZ_TARGET=${target})
  target_link_libraries(fuzz_${target} PRIVATE momp_fuzz_targets momp_train momp_eval momp_data momp_layers
                        momp_core)
  momp_target_defaults(fuzz_${target})
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  set(work ${CMAKE_CURRENT_BINARY_DIR}/corpus-${target})
  file(MAKE_DIRECTORY ${work})
  add_test(NAME "fuzz ${target}"
           COMMAND fuzz_${target} -seed=1 -runs=${MOMP_FUZZ_RUNS} -timeout=10 -rss_limit_mb=4096
                   -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/crash-${target}- ${work} ${seeds_${target}})
endforeach()
