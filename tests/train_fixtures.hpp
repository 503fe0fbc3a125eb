// Fixtures of the tests that train: a temporary directory and a tiny synth-quickstart corpus
// rendered once per process (24 train / 4 dev / 4 test sentences).
#pragma once
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "tests/test_support.hpp"

namespace momp::test {

/// A temporary directory removed at the end of the test.
struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& tag) {
    path = std::filesystem::temp_directory_path() / ("momp-train-" + tag + "-" + std::to_string(::getpid()));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  std::string operator/(const std::string& name) const { return (path / name).string(); }
};

/// 24 train / 4 dev / 4 test synth-quickstart sentences, rendered once per process.
inline const std::string& tiny_corpus() {
  static const std::string dir = [] {
    const std::filesystem::path d =
        std::filesystem::temp_directory_path() / ("momp-train-corpus-" + std::to_string(::getpid()));
    std::filesystem::remove_all(d);
    const std::string cmd = std::string(MOMP_BINARY) + " synth " + MOMP_SOURCE_DIR +
                            "/configs/synth_quickstart.yaml --out " + d.string() +
                            " --set synth.sizes.train=24 --set synth.sizes.dev=4 --set synth.sizes.test=4 "
                            "--set synth.threads=1 >/dev/null 2>&1";
    REQUIRE(std::system(cmd.c_str()) == 0);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(
          std::filesystem::temp_directory_path() / ("momp-train-corpus-" + std::to_string(::getpid())), ec);
    });
    return d.string();
  }();
  return dir;
}

}  // namespace momp::test
