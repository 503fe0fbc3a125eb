// The model's weights are its Xavier initialisation: decoding speed does not depend on trained
// values in gt timing (every sentence runs `frames` steps), and free timing here never stops
// early (stop threshold 2), so both modes run exactly `frames` steps per sentence.
#include "experiments/bench/bench_decode.hpp"

#include <cstdio>
#include <fstream>
#include <memory>

#include <nlohmann/json.hpp>

#include "core/config.hpp"
#include "core/error.hpp"
#include "core/host_rng.hpp"
#include "experiments/bench/peak.hpp"
#include "experiments/data/corpus.hpp"
#include "experiments/data/vocabulary.hpp"
#include "experiments/eval/greedy.hpp"
#include "layers/model.hpp"

namespace momp {
namespace {

constexpr size_t kFrameSize = kFrameValues;

/// Random source ids (no specials but the final </s>) and random frames whose counter runs
/// t / frames, as the data gives it.
ModelBatch random_batch(Device& d, const DecodeBenchOptions& o) {
  const size_t B = o.batch, S = o.src_tokens, T = o.frames;
  const std::vector<int32_t> src = random_source_ids(7, B, S, o.src_vocab, "momp bench decode");
  HostRng rng(8);
  std::vector<float> trg = rng.uniform_vector(B * T * kFrameSize, -0.5, 0.5);
  for (size_t b = 0; b < B; ++b)
    for (size_t t = 0; t < T; ++t) trg[(b * T + t) * kFrameSize + kFrameSize - 1] = (float)t / (float)T;
  ModelBatch batch;
  batch.src = Tensor::from_host_i32(d, {B, S}, src);
  batch.src_lengths = Tensor::from_host_i32(d, {B}, std::vector<int32_t>(B, (int32_t)S));
  batch.trg_input = Tensor::from_host(d, {B, T, kFrameSize}, trg);
  batch.trg_lengths = Tensor::from_host_i32(d, {B}, std::vector<int32_t>(B, (int32_t)T));
  return batch;
}

struct BenchModel {
  BuiltModel built;
  std::vector<std::pair<std::string, std::unique_ptr<StepModel>>> step_models;
};

std::unique_ptr<BenchModel> bench_model(Device& d, const std::string& config, const DecodeBenchOptions& o) {
  ConfigNode root = ConfigNode::load_file(config);
  for (const auto& s : o.sets) root.apply_override(s);
  auto m = std::make_unique<BenchModel>();
  m->built =
      build_model(root.section("model"), {o.src_vocab, o.gloss_vocab, kFrameSize, o.batch, o.frames}, &d, 1);
  Model& model = *m->built.model;
  const MixtureRun run = model.default_run();
  m->step_models.emplace_back("cached", model.step_model(run));
  if (o.prefix) m->step_models.emplace_back("prefix", std::make_unique<PrefixStepModel>(model, run));
  return m;
}

/// Real time: the shipped data's 25 frames per second.
constexpr double kRealTimeFps = 25.0;

/// The peer's JSON object for `config`: its version, threads and BLAS, and per step model
/// ("modes") ms per step and frames/s (an Error with its output when it fails).
nlohmann::json decode_torch_peer(const DecodeBenchOptions& o, const std::string& config, int threads) {
  std::string args = "bench-decode --config '" + config + "'";
  for (const auto& s : o.sets) args += " --set '" + s + "'";
  const RunTiming run = o.run.resolved();
  args += " --batch " + std::to_string(o.batch) + " --frames " + std::to_string(o.frames) + " --src-tokens " +
          std::to_string(o.src_tokens) + " --src-vocab " + std::to_string(o.src_vocab) + " --gloss-vocab " +
          std::to_string(o.gloss_vocab) + " --threads " + std::to_string(threads) + " --warmup " +
          std::to_string(run.warmup) + " --min-runs " + std::to_string(run.min_runs) + " --min-time " +
          std::to_string(run.min_time) + (o.prefix ? " --prefix" : "");
  return run_torch_peer("momp bench decode", o.torch_python, args);
}

}  // namespace

int run_decode_bench(const DecodeBenchOptions& o, const DeviceOpener& open_device) {
  if (o.batch < 1 || o.frames < 1 || o.src_tokens < 1)
    throw ConfigError("momp bench decode: --batch, --frames and --src-tokens must be >= 1");
  const BenchContext context = bench_context();
  std::shared_ptr<Device> device = open_device();
  const RunTiming run = o.run.resolved();
  const std::vector<std::string>& configs = o.configs.empty() ? kDefaultDecodeConfigs : o.configs;
  GreedyOptions greedy;
  greedy.timing = parse_timing(o.timing);
  greedy.max_output_length = o.frames;
  greedy.stop_threshold = 2.0f;  // free: never stop early, so every run does `frames` steps

  std::ofstream json = open_json_lines(o.json_path);
  print_bench_header(*device, context);
  const DevicePeaks peaks = measure_peaks(*device);
  std::printf("peak: %.1f GFLOPS, %.1f GB/s copy, %.1f GB/s read (measured now, kernels/peak.cl)\n",
              peaks.gflops, peaks.gbs, peaks.read_gbs);
  std::printf(
      "decode: batch %zu, %zu steps, %zu source tokens, timing %s, vocab %zu/%zu; "
      "%d warm-up, then >= %d runs and >= %.2f s; untrained (Xavier) weights\n\n",
      o.batch, o.frames, o.src_tokens, o.timing.c_str(), o.src_vocab, o.gloss_vocab, run.warmup, run.min_runs,
      run.min_time);
  std::fflush(stdout);

  ModelBatch batch = random_batch(*device, o);
  for (const std::string& config : configs) {
    auto model = bench_model(*device, config, o);
    const size_t params = model->built.groups->count();
    // The peer first, in its own process (its threads gone before momp's runs), so each row's
    // peer line can follow it.
    const nlohmann::json peers =
        o.torch_python.empty() ? nlohmann::json() : decode_torch_peer(o, config, context.threads);
    if (!peers.is_null() && peers.at("params").get<size_t>() != params)
      throw Error("momp bench decode: " + config + ": the torch peer's model has " +
                  peers.at("params").dump() + " parameters, momp's " + std::to_string(params) +
                  ": they would time different models");
    for (auto& [kind, step_model] : model->step_models) {
      GreedyResult last;
      auto once = [&] {
        const auto t0 = bench_clock::now();
        last = greedy_decode(*step_model, batch, greedy);
        device->finish();
        return ms_since(t0);
      };
      const double first_ms = once();  // includes kernel compiles
      for (int i = 0; i < run.warmup; ++i) once();
      const Stats s = stats_of(timed_runs(once, run.min_time, run.min_runs));
      const double steps = (double)last.steps;
      const double per_step = s.median / steps;
      const double fps = 1000.0 * (double)o.batch * steps / s.median;
      const double launches_per_step = (double)last.loop.launches / steps;
      std::printf(
          "%-28s %-6s params=%zu  runs=%zu  first=%.0f ms  median=%.1f ms  min=%.1f  "
          "%.3f ms/step  %.0f frames/s  %.1fx real time  launches/step=%.1f  launches/frame=%.2f  "
          "host syncs=%llu  allocations=%llu\n",
          config.c_str(), kind.c_str(), params, s.runs, first_ms, s.median, s.min, per_step, fps,
          fps / kRealTimeFps, launches_per_step, launches_per_step / (double)o.batch,
          (unsigned long long)last.loop.host_syncs, (unsigned long long)last.loop.buffer_allocations);
      // A step reads its weights (the B operands of its GEMMs, counted at launch) at least once:
      // the memory roofline of one step, at the read-only bandwidth measured in this run.
      const double weight_mb = (double)last.loop.gemm_b_bytes / steps * 1e-6;
      const double roofline_ms = weight_mb * 1e6 / (peaks.read_gbs * 1e9) * 1e3;
      std::printf(
          "%-28s %-6s roofline: the step's GEMMs read %.1f MB of weights, %.3f ms at %.1f GB/s (read peak); "
          "the step takes %.1fx that\n",
          "", "", weight_mb, roofline_ms, peaks.read_gbs, per_step / roofline_ms);
      std::fflush(stdout);
      if (o.profile) {
        device->set_profiling(true);
        const double profiled_ms = once();
        device->set_profiling(false);
        print_profile(device->take_profile(), steps, "step", profiled_ms / steps);
      }
      nlohmann::json peer;
      if (!peers.is_null()) {
        const nlohmann::json& mode = peers.at("modes").at(kind);
        if (peers.at("steps").get<size_t>() != last.steps)
          throw Error("momp bench decode: the torch peer decoded " + peers.at("steps").dump() +
                      " steps, momp " + std::to_string(last.steps));
        peer = peers;
        peer.erase("modes");
        peer.update(mode);
        const double peer_fps = peer.at("frames_per_s").get<double>();
        peer["real_time_factor"] = peer_fps / kRealTimeFps;
        peer["vs_torch"] = fps / peer_fps;
        std::printf(
            "%-28s %-6s torch %s (%d threads, BLAS %s)  %.3f ms/step  %.0f frames/s  %.1fx real time  "
            "vs torch %.2f\n",
            "", "", peer.at("torch").get<std::string>().c_str(), peer.at("threads").get<int>(),
            peer.at("blas").get<std::string>().c_str(), peer.at("ms_per_step").get<double>(), peer_fps,
            peer_fps / kRealTimeFps, peer["vs_torch"].get<double>());
        std::fflush(stdout);
      }
      if (json.is_open()) {
        nlohmann::json j = bench_json(*device, context, run, s, first_ms);
        if (!peer.is_null()) j["torch_peer"] = peer;
        j.update({{"bench", "decode"},
                  {"config", config},
                  {"step_model", kind},
                  {"timing", o.timing},
                  {"batch", o.batch},
                  {"steps", last.steps},
                  {"src_tokens", o.src_tokens},
                  {"params", params},
                  {"ms_per_step", per_step},
                  {"roofline_ms_per_step", roofline_ms},
                  {"weight_mb_per_step", weight_mb},
                  {"peak_read_gbs", peaks.read_gbs},
                  {"frames_per_s", fps},
                  {"real_time_factor", fps / kRealTimeFps},
                  {"launches_per_frame", launches_per_step / (double)o.batch},
                  {"launches", last.loop.launches},
                  {"host_syncs", last.loop.host_syncs},
                  {"buffer_allocations", last.loop.buffer_allocations}});
        json << j.dump() << "\n";
      }
    }
  }
  return 0;
}

}  // namespace momp
