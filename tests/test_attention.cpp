// Fused attention (core/attention.hpp, core/ag_attention.hpp): op cases against the double
// host reference of the unfused composition, finite-difference gradients, fully masked rows,
// dropout replay, the KV-cache forward, and the autograd op.
#include <catch2/catch.hpp>

#include "tests/opcase_test.hpp"

MOMP_OPCASE_TEST("attention")
MOMP_OPCASE_TEST("attention_backward")
