// Helpers shared by the test files: the shared data directory and visible skips.
#pragma once
#include <catch2/catch.hpp>

#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "core/source_dir.hpp"

namespace momp::test {
/// Where the built `momp` program and ../shared/data are (tests/test_paths.cpp.in, generated
/// into one file so that no compile command carries a path and ccache hits across clones).
const char* momp_binary();
const char* shared_data_configured();
}  // namespace momp::test

// The names the tests use.
#define MOMP_SOURCE_DIR ::momp::source_dir()
#define MOMP_BINARY ::momp::test::momp_binary()
#define MOMP_SHARED_DATA_DIR ::momp::test::shared_data_configured()

namespace momp::test {

/// ../shared/data beside the project, or "" when it is missing.
inline std::string shared_data_dir() {
  std::filesystem::path p(MOMP_SHARED_DATA_DIR);
  return std::filesystem::is_directory(p) ? p.lexically_normal().string() : std::string();
}

struct RunResult {
  int status = -1;     ///< exit status, -1 when killed by a signal
  std::string output;  ///< stdout (and stderr when the command redirects it)
};

/// Runs a shell command (a CLI test's `momp ...`), returning its exit status and output.
inline RunResult run_command(const std::string& command) {
  RunResult r;
  FILE* pipe = ::popen(command.c_str(), "r");
  REQUIRE(pipe != nullptr);
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) r.output.append(buf, n);
  const int raw = ::pclose(pipe);
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  return r;
}

/// $MOMP_PARITY_PYTHON if set (a venv with a PyPI torch wheel), else the first of python3,
/// /usr/bin/python3 that imports torch, numpy and yaml; "" if none does. Probed once per test
/// process (importing torch takes seconds).
inline std::string torch_python() {
  static const std::string found = [] {
    std::vector<std::string> candidates = {"python3", "/usr/bin/python3"};
    if (const char* chosen = std::getenv("MOMP_PARITY_PYTHON")) candidates = {chosen};
    for (const std::string& py : candidates) {
      std::string cmd = py + " -c 'import torch, numpy, yaml' >/dev/null 2>&1";
      if (std::system(cmd.c_str()) == 0) return py;
    }
    return std::string();
  }();
  return found;
}

/// Single-quotes a path for run_command.
inline std::string quoted(const std::string& s) {
  REQUIRE(s.find('\'') == std::string::npos);
  return "'" + s + "'";
}

}  // namespace momp::test

/// Ends the test as skipped (ctest's SKIP_REGULAR_EXPRESSION matches the line): Catch2 v2 has
/// no SKIP, so print the marker and return before any assertion.
#define MOMP_SKIP(reason)                                      \
  do {                                                         \
    std::printf("SKIPPED: %s\n", std::string(reason).c_str()); \
    std::fflush(stdout);                                       \
    return;                                                    \
  } while (0)

/// The shared data directory, or skip the test with a message naming the expected path.
#define MOMP_REQUIRE_SHARED_DATA(var)                      \
  const std::string var = ::momp::test::shared_data_dir(); \
  if (var.empty()) MOMP_SKIP(std::string("needs ../shared/data (looked for ") + MOMP_SHARED_DATA_DIR + ")")
