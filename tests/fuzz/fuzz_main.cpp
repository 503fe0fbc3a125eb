// libFuzzer entry point of one target (MOMP_FUZZ_TARGET names its function in
// tests/fuzz/fuzz_targets.hpp): a problem the target reports aborts the run, so libFuzzer
// saves the input as a crash.
#include <cstdio>
#include <cstdlib>

#include "tests/fuzz/fuzz_targets.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string problem = momp::fuzz::MOMP_FUZZ_TARGET(data, size);
  if (!problem.empty()) {
    std::fprintf(stderr, "fuzz target found a problem: %s\n", problem.c_str());
    std::abort();
  }
  return 0;
}
