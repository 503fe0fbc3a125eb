#include "core/ag_embedding.hpp"

namespace momp {

Var embedding(Tape& tape, const Tensor& ids, const Var& table, int padding_idx) {
  MOMP_REQUIRE(table.shape().size() == 2, ShapeError,
               "embedding: the table has shape " << shape_str(table.shape()) << ", expected [V, D]");
  Shape s = ids.shape();
  s.push_back(table.shape()[1]);
  Tensor y = Tensor::empty(tape.device(), s);
  embedding(ids, table.value(), y);
  Var out = make_output(tape, y, {&table});
  if (out.requires_grad())
    tape.record([ids, table, out, padding_idx] {
      float beta;
      Tensor g = table.grad_target(beta);
      embedding_backward(ids, out.grad(), padding_idx, beta, g);
    });
  return out;
}

}  // namespace momp
