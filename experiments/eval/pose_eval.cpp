#include "experiments/eval/pose_eval.hpp"

#include <algorithm>
#include <chrono>

#include "experiments/eval/dtw.hpp"

namespace momp {

namespace {

size_t scored_count(size_t first_n, size_t size) { return first_n == 0 ? size : std::min(first_n, size); }

}  // namespace

PoseEvalResult evaluate_dtw(Device& device, Model& model, const MixtureRun& run, const EncodedSplit& enc,
                            const PoseEvalOptions& o, const Tensor& bos) {
  MOMP_CHECK(enc.split && o.batch_size >= 1, "evaluate_dtw: no split or batch size 0");
  const auto t0 = std::chrono::steady_clock::now();
  const Split& split = *enc.split;
  const size_t n = scored_count(o.first_n, split.sequences.size());
  MOMP_CHECK(n > 0, "evaluate_dtw: split '" << split.name << "' has no sequence to score");
  const size_t F = model.frame_size();
  GreedyOptions greedy;
  greedy.timing = o.timing;
  greedy.max_output_length = o.max_output_length;
  greedy.stop_threshold = o.stop_threshold;
  std::unique_ptr<StepModel> step = model.step_model(run);

  PoseEvalResult r;
  double sum = 0.0;
  for (size_t first = 0; first < n; first += o.batch_size) {
    DeviceBatch batch = upload_batch(device, enc, index_range(first, o.batch_size, n));
    GreedyResult out = greedy_decode(*step, batch.model, greedy, bos);
    const std::vector<float> frames = out.frames.to_host();
    const std::vector<int32_t> lengths = out.lengths.to_host_i32();
    const size_t rows = out.frames.dim(1);
    for (size_t b = 0; b < batch.indices.size(); ++b) {
      const Sequence& ref = split.sequences[batch.indices[b]];
      // Row 0 is the seed frame; PT scores the rest against the reference without frame 0.
      const size_t hyp_frames = (size_t)std::max(lengths[b] - 1, 0);
      const float* hyp = frames.data() + (b * rows + 1) * F;
      if (hyp_frames > 0) sum += metrics::dtw_mje(ref.frame(1), ref.frames - 1, hyp, hyp_frames).score;
      r.frames += hyp_frames;
      if (o.keep_outputs) {
        Sequence s;
        s.id = ref.id;
        s.text = ref.text;
        s.gloss = ref.gloss;
        s.frames = hyp_frames;
        s.values.assign(hyp, hyp + hyp_frames * F);
        r.outputs.push_back(std::move(s));
      }
    }
    r.sequences += batch.indices.size();
  }
  r.dtw = sum / (double)r.sequences;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

std::vector<float> mean_frame(const Split& split) {
  std::vector<double> sum(kFrameValues, 0.0);
  size_t frames = 0;
  for (const Sequence& q : split.sequences)
    for (size_t t = 0; t < q.frames; ++t, ++frames)
      for (int f = 0; f < kFrameValues; ++f) sum[(size_t)f] += q.frame(t)[f];
  MOMP_CHECK(frames > 0, "mean_frame: split '" << split.name << "' has no frames");
  std::vector<float> mean(kFrameValues);
  for (int f = 0; f < kFrameValues; ++f) mean[(size_t)f] = (float)(sum[(size_t)f] / (double)frames);
  return mean;
}

std::vector<float> mean_start_frame(const Split& split) {
  std::vector<double> sum(kFrameValues, 0.0);
  for (const Sequence& q : split.sequences)
    for (int f = 0; f < kFrameValues && q.frames > 0; ++f) sum[(size_t)f] += q.frame(0)[f];
  MOMP_CHECK(!split.sequences.empty(), "mean_start_frame: split '" << split.name << "' is empty");
  std::vector<float> mean(kFrameValues);
  for (int f = 0; f < kFrameValues; ++f)
    mean[(size_t)f] = (float)(sum[(size_t)f] / (double)split.sequences.size());
  mean[kFrameValues - 1] = 0.0f;
  return mean;
}

double mean_pose_dtw(const std::vector<float>& mean, const Split& split, size_t first_n) {
  MOMP_CHECK(mean.size() == (size_t)kFrameValues, "mean_pose_dtw: the mean frame needs 151 values");
  const size_t n = scored_count(first_n, split.sequences.size());
  MOMP_CHECK(n > 0, "mean_pose_dtw: split '" << split.name << "' is empty");
  double sum = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const Sequence& ref = split.sequences[i];
    const size_t T = ref.frames - 1;
    std::vector<float> hyp(T * kFrameValues);
    for (size_t t = 0; t < T; ++t) {
      std::copy(mean.begin(), mean.end(), hyp.begin() + (std::ptrdiff_t)(t * kFrameValues));
      hyp[t * kFrameValues + kFrameValues - 1] = ref.frame(t + 1)[kFrameValues - 1];
    }
    sum += metrics::dtw_mje(ref.frame(1), T, hyp.data(), T).score;
  }
  return sum / (double)n;
}

}  // namespace momp
