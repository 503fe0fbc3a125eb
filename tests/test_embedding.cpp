// Token embedding: op cases, a finite-difference gradient check through the tape, the padding
// row's zero gradient, and bit-identical backward results across runs.
#include <catch2/catch.hpp>

#include "core/ag_embedding.hpp"
#include "tests/support/opcases/nn_reference.hpp"
#include "tests/nn_grad_util.hpp"
#include "tests/opcase_test.hpp"

using namespace momp;
using namespace momp::test;

MOMP_OPCASE_TEST("embedding")

TEST_CASE("embedding gradient matches finite differences, the padding row gets none", "[embedding][grad]") {
  Device& d = test_device();
  const size_t vocab = 9, dim = 11;
  const int pad = 1;
  std::vector<int32_t> ids = {3, 1, 3, 0, 8, 3, 1, 5, 0, 2, 3, 7};  // repeats and padding
  HostRng rng(41);
  std::vector<float> table = rng.uniform_vector(vocab * dim), w = rng.uniform_vector(ids.size() * dim);
  Tensor tids = Tensor::from_host_i32(d, {3, 4}, ids);
  Tape tape(d);
  Var vt = Var::with_grad(Tensor::from_host(d, {vocab, dim}, table));
  Var y = embedding(tape, tids, vt, pad);
  CHECK(y.shape() == Shape{3, 4, dim});
  tape.backward(weighted_sum(tape, y, w));
  auto grad = vt.grad().to_host();
  // The true derivative of the lookup also reaches the padding row; the op withholds it.
  auto f = [&](const std::vector<double>& t) {
    return weighted_sum(nn_ref::embedding(ids, t, vocab, dim), w);
  };
  auto is_pad = [&](size_t i) { return i / dim == (size_t)pad; };
  // The loss is linear in the table: any eps is exact up to rounding; 1e-6 covers the float
  // sums of at most 4 terms.
  CloseReport r =
      check_gradient(grad, f, as_double(table), 1e-2, vocab * dim, 1e-6, 1e-6, "dL/dtable", is_pad);
  INFO(r.message);
  CHECK(r.ok);
  for (size_t c = 0; c < dim; ++c) CHECK(grad[pad * dim + c] == 0.0f);
  for (size_t c = 0; c < dim; ++c) CHECK(grad[4 * dim + c] == 0.0f);  // id 4 never occurs
}

TEST_CASE("embedding backward is bit-identical across runs", "[embedding]") {
  Device& d = test_device();
  const size_t vocab = 50, dim = 256, tokens = 960;
  HostRng rng(7);
  std::vector<int32_t> ids(tokens);
  for (auto& id : ids) id = (int32_t)(rng.next() % vocab);
  Tensor tids = Tensor::from_host_i32(d, {tokens}, ids);
  Tensor dy = Tensor::from_host(d, {tokens, dim}, rng.uniform_vector(tokens * dim));
  Tensor a = Tensor::empty(d, {vocab, dim}), b = Tensor::empty(d, {vocab, dim});
  embedding_backward(tids, dy, 0, 0.0f, a);
  embedding_backward(tids, dy, 0, 0.0f, b);
  CHECK(a.to_host() == b.to_host());
}

TEST_CASE("embedding rejects float ids and a mismatched output", "[embedding]") {
  Device& d = test_device();
  Tensor table = Tensor::zeros(d, {5, 4});
  CHECK_THROWS_AS(embedding(Tensor::zeros(d, {3}), table, Tensor::zeros(d, {3, 4})), ShapeError);
  CHECK_THROWS_AS(embedding(Tensor::zeros(d, {3}, DType::i32), table, Tensor::zeros(d, {3, 5})), ShapeError);
}
