// Greedy autoregressive decoding (docs/model.md, Greedy decoding and stopping and MOMP inference;
// docs/design.md, Timing modes; docs/decoding.md), batched over sentences, in two timing modes:
//   gt   PT's search.py greedy: before step i the input frame's counter is overwritten with the
//        GT counter trg_input[:, i, -1]; L = trg_input's padded length steps; the output is
//        [GT frame 0, pred_1 .. pred_L] (L+1 rows), per-sentence lengths trg_lengths + 1.
//   free the predicted frame, counter included, is fed back; a sentence stops once its counter
//        reaches stop_threshold (1 - 1/(2 L_max)) or after max_output_length predicted frames;
//        finished sentences keep their length and get zero rows.
// The loop drives a StepModel (input frame at position t plus the model's caches -> next
// output frame; Model::step_model()), so every model shares it. Everything stays on the
// device: gt reads nothing back; free reads the int32 [B] alive flags every sync_every steps
// and the lengths once at the end.
#pragma once
#include <memory>
#include <string>

#include "layers/model.hpp"

namespace momp {

enum class Timing { gt, free };
const char* timing_name(Timing timing);
/// "gt" or "free"; anything else throws Error naming the choices.
Timing parse_timing(const std::string& name);

/// 1 - 1/(2 L_max): no ground-truth counter i/N (N <= L_max frames) reaches it (docs/model.md,
/// Greedy decoding and stopping).
float free_running_threshold(size_t max_train_frames);

/// The reference: PT's own way, the full model on the growing prefix at every step
/// (O(L^2) decoder positions), for tests and the cache benchmark. Any Model works.
class PrefixStepModel : public StepModel {
 public:
  PrefixStepModel(Model& model, MixtureRun run) : model_(model), run_(std::move(run)) {}
  size_t frame_size() const override { return model_.frame_size(); }
  void begin(Tape& tape, const ModelBatch& batch, size_t max_steps) override;
  Var step(Tape& tape, const Var& frame, size_t t) override;
  const Outputs& last() const override { return last_; }
  void end() override { prefix_ = {}; }

 private:
  Model& model_;
  MixtureRun run_;
  ModelBatch batch_;
  Tensor prefix_;  ///< [B, max_steps, F] inputs so far
  Outputs last_;   ///< "frames" of the last step
};

/// A StepModel that passes every call to `inner` and copies each step's "alpha" ([B, 1, K], when
/// the model has one) on the device into row t of a [B, max_steps, K] tensor: the blending
/// coefficients of the frame each position produces, read once after the decode (no host read
/// in the loop). `momp produce` and the expert analysis record alpha this way.
class AlphaRecorder : public StepModel {
 public:
  explicit AlphaRecorder(StepModel& inner) : inner_(inner) {}
  size_t frame_size() const override { return inner_.frame_size(); }
  void begin(Tape& tape, const ModelBatch& batch, size_t max_steps) override;
  Var step(Tape& tape, const Var& frame, size_t t) override;
  const Outputs& last() const override { return inner_.last(); }
  void end() override { inner_.end(); }
  /// [B, max_steps, K] of the last decode; undefined when the model gives no alpha.
  const Tensor& alpha() const { return alpha_; }

 private:
  StepModel& inner_;
  size_t max_steps_ = 0;
  Tensor alpha_;
};

struct GreedyOptions {
  Timing timing = Timing::gt;
  size_t max_output_length = 300;  ///< free: most predicted frames (output rows <= this + 1)
  float stop_threshold = 1.0f;     ///< free: counter >= this stops a sentence
  size_t sync_every = 8;           ///< free: steps between reads of the alive flags (>= 1)
};

struct GreedyResult {
  Tensor frames;          ///< [B, rows, F]; row 0 the seed (GT frame 0 or the BOS frame)
  Tensor lengths;         ///< int32 [B]: valid rows per sentence (row 0 included)
  size_t steps = 0;       ///< model steps run (gt: L; free: until all stopped or the maximum)
  size_t host_reads = 0;  ///< device reads done by the loop (gt: 0)
  DeviceCounters loop;    ///< device counters spent by the step loop alone (after begin)
};

/// Decodes one batch. gt needs batch.trg_input [B, L, F] and trg_lengths. free seeds with
/// trg_input[:, 0] when trg_input is defined, else with `bos` [F] (the training-set mean
/// first frame, counter 0) for every sentence.
GreedyResult greedy_decode(StepModel& model, const ModelBatch& batch, const GreedyOptions& options,
                           const Tensor& bos = {});

}  // namespace momp
