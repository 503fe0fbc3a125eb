// The basic kernels' op cases, and the rule that every registered family has a test.
#include "tests/opcase_test.hpp"

MOMP_OPCASE_TEST("elementwise")
MOMP_OPCASE_TEST("bias_add")
MOMP_OPCASE_TEST("reduce")
MOMP_OPCASE_TEST("copy")

TEST_CASE("every registered op case family has a test", "[opcase]") {
  for (const auto& name : momp::Registry<momp::OpCaseFamily>::instance().names()) {
    INFO("op case family '" << name << "' has no MOMP_OPCASE_TEST");
    CHECK(momp::test::tested_families().count(name) == 1);
  }
}
