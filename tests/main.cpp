// Catch2 entry point for momp_tests: runs the session, then releases the shared test device while
// PoCL is still loaded (see tests/test_device.hpp).
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>

#include "tests/test_device.hpp"

int main(int argc, char** argv) {
  const int failures = Catch::Session().run(argc, argv);
  momp::test::release_test_device();
  return failures;
}
