# Compile settings every momp target shares: C++17, warnings, optional sanitizers.
function(momp_target_defaults target)
  target_compile_features(${target} PUBLIC cxx_std_17)
  set_target_properties(${target} PROPERTIES CXX_EXTENSIONS OFF)
  target_compile_options(${target} PRIVATE -Wall -Wextra)
  if(MOMP_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(MOMP_SANITIZE)
    target_compile_options(${target} PUBLIC -fsanitize=${MOMP_SANITIZE} -fno-omit-frame-pointer
                           -fno-sanitize-recover=all)
    target_link_options(${target} PUBLIC -fsanitize=${MOMP_SANITIZE})
  endif()
  if(MOMP_FUZZ)  # coverage for libFuzzer in every library the targets reach
    target_compile_options(${target} PUBLIC -fsanitize=fuzzer-no-link)
    target_link_options(${target} PUBLIC -fsanitize=fuzzer-no-link)
  endif()
endfunction()

# momp_library(NAME DIR folder [OBJECT] [EXCLUDE file...] [EXTRA_SOURCES src...] [USES lib...])
# Builds momp_NAME from every .cpp under `folder` (recursively) and records which folders its
# sources may include: its own and those of the libraries it USES, transitively. The layout
# test checks every #include against that record.
set_property(GLOBAL PROPERTY MOMP_LAYOUT "")
function(momp_library name)
  cmake_parse_arguments(L "OBJECT" "DIR" "EXCLUDE;EXTRA_SOURCES;USES" ${ARGN})
  file(GLOB_RECURSE sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/${L_DIR}/*.cpp)
  foreach(ex ${L_EXCLUDE})
    list(REMOVE_ITEM sources ${PROJECT_SOURCE_DIR}/${L_DIR}/${ex})
  endforeach()
  if(L_OBJECT)
    add_library(momp_${name} OBJECT ${sources} ${L_EXTRA_SOURCES})
  else()
    add_library(momp_${name} STATIC ${sources} ${L_EXTRA_SOURCES})
  endif()
  add_library(momp::${name} ALIAS momp_${name})
  target_include_directories(momp_${name} PUBLIC ${PROJECT_SOURCE_DIR})
  set(dirs ${L_DIR})
  foreach(dep ${L_USES})
    target_link_libraries(momp_${name} PUBLIC momp_${dep})
    get_property(dep_dirs GLOBAL PROPERTY MOMP_DIRS_${dep})
    list(APPEND dirs ${dep_dirs})
  endforeach()
  list(REMOVE_DUPLICATES dirs)
  set_property(GLOBAL PROPERTY MOMP_DIRS_${name} ${dirs})
  string(REPLACE ";" "," dirs_csv "${dirs}")
  set_property(GLOBAL APPEND PROPERTY MOMP_LAYOUT "${L_DIR}=${dirs_csv}")
  momp_target_defaults(momp_${name})
endfunction()

# The ctest that reads every #include under the library folders (and tests/) and fails on one
# that reaches a folder its library does not use.
function(momp_layout_test)
  get_property(layout GLOBAL PROPERTY MOMP_LAYOUT)
  # tests/ may include everything.
  set(all_dirs "")
  foreach(entry ${layout})
    string(REGEX REPLACE "=.*" "" dir "${entry}")
    list(APPEND all_dirs ${dir})
  endforeach()
  list(APPEND all_dirs tests)
  string(REPLACE ";" "," all_csv "${all_dirs}")
  list(APPEND layout "tests=${all_csv}")
  set(file ${PROJECT_BINARY_DIR}/generated/layout.txt)
  string(REPLACE ";" "\n" text "${layout}")
  file(WRITE ${file} "${text}\n")
  add_test(NAME "layout: every include follows the declared library dependencies"
           COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DLAYOUT=${file}
                   -P ${PROJECT_SOURCE_DIR}/cmake/check_layout.cmake)
  # The check itself can fail: a two-folder tree whose core/ includes layers/ must be refused.
  set(fixture ${PROJECT_BINARY_DIR}/layout-fixture)
  file(WRITE ${fixture}/core/a.hpp "#include \"layers/b.hpp\"\n")
  file(WRITE ${fixture}/layers/b.hpp "#include \"core/a.hpp\"\n")
  file(WRITE ${fixture}/layout.txt "core=core\nlayers=layers,core\n")
  add_test(NAME "layout: the check refuses core/ including layers/"
           COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${fixture} -DLAYOUT=${fixture}/layout.txt
                   -P ${PROJECT_SOURCE_DIR}/cmake/check_layout.cmake)
  set_tests_properties("layout: the check refuses core/ including layers/" PROPERTIES
                       PASS_REGULAR_EXPRESSION "core/a.hpp: includes layers/b.hpp")
endfunction()

# The ctest that checks every C++ source is as clang-format makes it (.clang-format).
function(momp_format_test)
  find_program(MOMP_CLANG_FORMAT clang-format)
  add_test(NAME "format: every C++ source is clang-formatted"
           COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DCLANG_FORMAT=${MOMP_CLANG_FORMAT}
                   -P ${PROJECT_SOURCE_DIR}/cmake/check_format.cmake)
  set_tests_properties("format: every C++ source is clang-formatted" PROPERTIES SKIP_REGULAR_EXPRESSION "SKIPPED:")
endfunction()
