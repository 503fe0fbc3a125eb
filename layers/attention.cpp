#include "layers/attention.hpp"

#include "core/ag_attention.hpp"

namespace momp {

MultiHeadAttention::Options MultiHeadAttention::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "dim", "heads", "dropout"});
  Options o;
  o.dim = node.require_size("dim");
  o.heads = node.get_size("heads", 1);
  o.dropout = node.get_dropout("dropout", 0.0f);
  if (o.dim % o.heads != 0)
    node.fail("heads",
              "dim " + std::to_string(o.dim) + " must be divisible by heads " + std::to_string(o.heads));
  return o;
}

MultiHeadAttention::MultiHeadAttention(const Options& o, LayerBuild& build, const std::string& path)
    : Layer(path), options_(o) {
  Linear::Options lin{o.dim, o.dim, true};
  q_ = child(std::make_unique<Linear>(lin, build, sub("q_layer")));
  k_ = child(std::make_unique<Linear>(lin, build, sub("k_layer")));
  v_ = child(std::make_unique<Linear>(lin, build, sub("v_layer")));
  out_ = child(std::make_unique<Linear>(lin, build, sub("output_layer")));
}

std::string MultiHeadAttention::describe() const {
  return "d " + std::to_string(options_.dim) + ", " + std::to_string(options_.heads) + " heads";
}

Var MultiHeadAttention::forward(Tape& tape, const Var& query, const Var& key_value, AttentionOptions masks) {
  masks.heads = options_.heads;
  masks.dropout = options_.dropout;
  masks.scale = 0.0f;  // 1/sqrt(d/h), PT's scaling
  Var q = q_->forward(tape, query);
  Var k = k_->forward(tape, key_value);
  Var v = v_->forward(tape, key_value);
  return out_->forward(tape, attention(tape, q, k, v, masks));
}

KVCache MultiHeadAttention::empty_cache(Device& device, size_t batch, size_t max_len) const {
  // Zeroed so no row ever holds pool garbage (the kernel reads only rows <= pos anyway).
  return self_attention_slab(device, {batch, max_len, options_.dim});
}

KVCache MultiHeadAttention::project(Tape& tape, const Var& key_value) {
  MOMP_CHECK(!tape.recording(), path() << ": cached attention is inference-only (tape records)");
  KVCache cache;  // keys and values of the memory; no query rows
  cache.k = k_->forward(tape, key_value).value();
  cache.v = v_->forward(tape, key_value).value();
  return cache;
}

Var MultiHeadAttention::forward_cached(Tape& tape, const PreNormed& x_new, const KVCache& cache, size_t pos,
                                       const Var* residual) {
  MOMP_CHECK(!tape.recording(), path() << ": cached attention is inference-only (tape records)");
  const size_t tn = x_new.x.shape()[1];
  MOMP_REQUIRE(cache.k.rank() == 3 && pos + tn <= cache.k.dim(1), ShapeError,
               path() << ": positions " << pos << ".." << pos + tn << " exceed the cache of "
                      << shape_str(cache.k.shape()));
  // The new rows' queries, keys and values go straight into the slab: one GEMM for all three,
  // no copy (q_, k_ and v_ were declared in that order, so their parameters are evenly spaced).
  const StepQueries q = linear_qkv_into_slab(
      x_new, {q_->weight().var.value(), k_->weight().var.value(), v_->weight().var.value()},
      {q_->bias()->var.value(), k_->bias()->var.value(), v_->bias()->var.value()}, cache, pos);
  AttentionOptions masks;
  masks.causal = true;       // query row i (position pos+i) sees cache rows 0..pos+i;
  masks.query_offset = pos;  // rows beyond are never read
  masks.query_batch_stride = q.batch_stride;
  return attend(tape, Var::constant(q.q), cache, masks, residual);
}

Var MultiHeadAttention::forward_over(Tape& tape, const PreNormed& query, const KVCache& cache,
                                     AttentionOptions masks, const Var* residual) {
  MOMP_CHECK(!tape.recording(), path() << ": cached attention is inference-only (tape records)");
  return attend(tape, q_->forward(tape, query, LinearEpilogue{}), cache, masks, residual);
}

Var MultiHeadAttention::attend(Tape& tape, const Var& q, const KVCache& cache, AttentionOptions masks,
                               const Var* residual) {
  masks.heads = options_.heads;
  masks.dropout = options_.dropout;
  masks.scale = 0.0f;
  return out_->forward(tape, attention(tape, q, Var::constant(cache.k), Var::constant(cache.v), masks),
                       {residual});
}

}  // namespace momp
