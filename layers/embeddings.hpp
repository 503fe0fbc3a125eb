// Input embeddings of the Progressive Transformer (docs/model.md, Progressive Transformer
// architecture): a token lookup table for the source (padding row zeroed, not scaled by sqrt(d)),
// and the sinusoidal positional encoding added to encoder and decoder inputs. The target
// "embedding" is a plain Linear(151 -> d).
#pragma once
#include "layers/sequence_layer.hpp"

namespace momp {

/// ids (int32 [B, S] in a Var) -> [B, S, d]. The vocabulary size comes from the data.
class TokenEmbedding : public SequenceLayer {
 public:
  struct Options {
    size_t dim = 0;
    int padding_index = 1;  ///< <pad> in the source vocabulary (docs/model.md, Source vocabulary)
    static Options from_yaml(const ConfigNode& node);
  };
  TokenEmbedding(const Options& options, LayerBuild& build, const std::string& path);
  std::string type() const override { return "token_embedding"; }
  std::string describe() const override;
  /// The looked-up rows and their gradient (not vocabulary-wide rows, as the default counts).
  double activation_floats(double batch, double length) const override {
    return 2.0 * batch * length * (double)options_.dim;
  }
  Var forward(Tape& tape, const Var& ids, const SeqContext& ctx = {}) override;

 private:
  Options options_;
  size_t vocab_ = 0;
  Param* table_ = nullptr;
};

/// x [B, T, d] -> x + PE[offset : offset + T] (sin on even, cos on odd dimensions, base 10000).
class PositionalEncoding : public Layer {
 public:
  struct Options {
    size_t dim = 0;
    size_t max_len = 2048;
    static Options from_yaml(const ConfigNode& node);
  };
  PositionalEncoding(const Options& options, LayerBuild& build, const std::string& path);
  std::string type() const override { return "positional_encoding"; }
  std::string describe() const override { return "max_len " + std::to_string(options_.max_len); }
  /// The table, built at first use.
  double activation_floats(double, double) const override {
    return (double)options_.max_len * (double)options_.dim;
  }
  /// `offset` is the position of x's first row (KV-cache decoding feeds one row at a time).
  Var forward(Tape& tape, const Var& x, size_t offset = 0);
  /// Builds the table now (one host upload), so a later decode loop does no host transfer.
  void prepare(Device& device);

 private:
  Options options_;
  Tensor table_;  ///< [max_len, dim], built on the device at first use
};

}  // namespace momp
