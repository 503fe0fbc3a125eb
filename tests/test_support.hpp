// Helpers shared by the test files: the shared data directory and visible skips.
#pragma once
#include <catch2/catch.hpp>

#include <cstdio>
#include <filesystem>
#include <string>

namespace momp::test {

/// ../shared/data beside the project, or "" when it is missing.
inline std::string shared_data_dir() {
  std::filesystem::path p(MOMP_SHARED_DATA_DIR);
  return std::filesystem::is_directory(p) ? p.lexically_normal().string() : std::string();
}

}  // namespace momp::test

/// Ends the test as skipped (ctest's SKIP_REGULAR_EXPRESSION matches the line): Catch2 v2 has
/// no SKIP, so print the marker and return before any assertion.
#define MOMP_SKIP(reason)                                \
  do {                                                   \
    std::printf("SKIPPED: %s\n", std::string(reason).c_str()); \
    std::fflush(stdout);                                 \
    return;                                              \
  } while (0)

/// The shared data directory, or skip the test with a message naming the expected path.
#define MOMP_REQUIRE_SHARED_DATA(var)                                                        \
  const std::string var = ::momp::test::shared_data_dir();                                   \
  if (var.empty()) MOMP_SKIP(std::string("needs ../shared/data (looked for ") + MOMP_SHARED_DATA_DIR + ")")
