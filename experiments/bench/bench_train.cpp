// Random data, untrained (Xavier) weights: a step's work does not depend on the values, only on
// the shapes. With gaussian_noise on, the noise runs as it does from the second epoch on (a
// constant scale) and the statistics are accumulated every step, as in training.
#include "experiments/bench/bench_train.hpp"

#include <cstdio>
#include <map>
#include <memory>

#include <nlohmann/json.hpp>

#include "core/config.hpp"
#include "core/device.hpp"
#include "core/host_rng.hpp"
#include "core/noise.hpp"
#include "core/optim.hpp"
#include "experiments/bench/peak.hpp"
#include "experiments/data/corpus.hpp"
#include "experiments/data/vocabulary.hpp"
#include "experiments/train/objective.hpp"
#include "experiments/train/stage.hpp"
#include "experiments/train/training_config.hpp"

namespace momp {
namespace {

/// Random source ids (the last one </s>), frames whose counter runs t / T, glosses past the
/// CTC vocabulary's specials: one batch of the shape the options give.
DeviceBatch random_train_batch(Device& d, const TrainBenchOptions& o) {
  const size_t B = o.batch, S = o.src_tokens, T = o.frames, L = o.gloss_tokens, F = kFrameValues;
  const std::vector<int32_t> src = random_source_ids(11, B, S, o.src_vocab, "momp bench train");
  const Vocabulary gloss_specials = Vocabulary::build(Vocabulary::Kind::gloss, {});
  if (o.gloss_vocab <= gloss_specials.size())
    throw ConfigError("momp bench train: --gloss-vocab must be > " + std::to_string(gloss_specials.size()));
  HostRng rng(12);
  std::vector<int32_t> gloss(B * L);
  for (size_t i = 0; i < B * L; ++i)
    gloss[i] = (int32_t)(gloss_specials.size() + rng.next() % (o.gloss_vocab - gloss_specials.size()));
  std::vector<float> in = rng.uniform_vector(B * T * F, -0.5, 0.5),
                     target = rng.uniform_vector(B * T * F, -0.5, 0.5);
  for (size_t r = 0; r < B * T; ++r) {
    in[r * F + F - 1] = (float)(r % T) / (float)T;
    target[r * F + F - 1] = (float)(r % T + 1) / (float)T;
  }
  DeviceBatch b;
  b.model.src = Tensor::from_host_i32(d, {B, S}, src);
  b.model.src_lengths = Tensor::from_host_i32(d, {B}, std::vector<int32_t>(B, (int32_t)S));
  b.model.trg_input = Tensor::from_host(d, {B, T, F}, in);
  b.model.trg_lengths = Tensor::from_host_i32(d, {B}, std::vector<int32_t>(B, (int32_t)T));
  b.targets.frames = Tensor::from_host(d, {B, T, F}, target);
  b.targets.lengths = b.model.trg_lengths;
  b.targets.gloss = Tensor::from_host_i32(d, {B, L}, gloss);
  b.targets.gloss_lengths = Tensor::from_host_i32(d, {B}, std::vector<int32_t>(B, (int32_t)L));
  b.frames = B * T;
  return b;
}

/// The peer's JSON line for `config` (an Error with its output when it fails).
nlohmann::json train_torch_peer(const TrainBenchOptions& o, const std::string& config, int threads) {
  std::string args = "bench-train --config '" + config + "'";
  for (const auto& s : o.sets) args += " --set '" + s + "'";
  const RunTiming run = o.run.resolved();
  args += " --batch " + std::to_string(o.batch) + " --frames " + std::to_string(o.frames) + " --src-tokens " +
          std::to_string(o.src_tokens) + " --gloss-tokens " + std::to_string(o.gloss_tokens) +
          " --src-vocab " + std::to_string(o.src_vocab) + " --gloss-vocab " + std::to_string(o.gloss_vocab) +
          " --threads " + std::to_string(threads) + " --warmup " + std::to_string(run.warmup) +
          " --min-runs " + std::to_string(run.min_runs) + " --min-time " + std::to_string(run.min_time);
  return run_torch_peer("momp bench train", o.torch_python, args);
}

}  // namespace

int run_train_bench(const TrainBenchOptions& o, const DeviceOpener& open_device) {
  if (o.batch < 1 || o.frames < 2 || o.src_tokens < 1 || o.gloss_tokens < 1 ||
      2 * o.gloss_tokens + 1 > o.frames)
    throw ConfigError(
        "momp bench train: --batch, --src-tokens and --gloss-tokens must be >= 1 and --frames at least "
        "2 x --gloss-tokens + 1 (a CTC alignment must exist)");
  const BenchContext context = bench_context();
  std::shared_ptr<Device> device = open_device();
  const RunTiming run = o.run.resolved();
  const std::vector<std::string>& configs = o.configs.empty() ? kDefaultTrainConfigs : o.configs;
  std::ofstream json = open_json_lines(o.json_path);
  print_bench_header(*device, context);
  // The peak of this run, for the model FLOPs utilisation.
  const DevicePeaks peaks = measure_peaks(*device);
  std::printf("peak: %.1f GFLOPS, %.1f GB/s copy, %.1f GB/s read (measured now, kernels/peak.cl)\n",
              peaks.gflops, peaks.gbs, peaks.read_gbs);
  std::printf(
      "train: batch %zu x %zu frames, %zu source tokens, %zu glosses, vocab %zu/%zu; a run is one stage "
      "cycle; %d warm-up, then >= %d runs and >= %.2f s; untrained (Xavier) weights\n\n",
      o.batch, o.frames, o.src_tokens, o.gloss_tokens, o.src_vocab, o.gloss_vocab, run.warmup, run.min_runs,
      run.min_time);
  std::fflush(stdout);

  DeviceBatch batch = random_train_batch(*device, o);
  for (const std::string& config : configs) {
    ConfigNode root = ConfigNode::load_file(config);
    for (const auto& s : o.sets) root.apply_override(s);
    TrainingConfig cfg = TrainingConfig::from_config(root);
    const ConfigNode model_section = root.section("model");
    BuiltModel built =
        build_model(model_section, {o.src_vocab, o.gloss_vocab, kFrameValues, o.batch, o.frames},
                    device.get(), cfg.random_seed);
    Model& model = *built.model;
    ParamGroups& groups = *built.groups;
    std::vector<std::string> names;
    for (const auto& g : groups.all()) names.push_back(g->name());
    Adam adam(*device, groups.pointers(), cfg.adam);
    for (const auto& name : names) adam.set_lr(name, cfg.learning_rate_of(name));
    NonFiniteFlag flag(*device);
    std::unique_ptr<Stage> stage = build_stage(cfg.stage, {cfg.max_steps, model.default_run(), names});
    const bool noise = model_section.get<bool>("gaussian_noise", false);
    Tensor noise_acc = Tensor::zeros(*device, {(size_t)kFrameValues});
    if (noise)
      batch.model.noise_stds =
          Tensor::from_host(*device, {(size_t)kFrameValues}, std::vector<float>(kFrameValues, 0.01f));
    else
      batch.model.noise_stds = Tensor();

    uint64_t step = 0;
    std::map<std::string, std::vector<double>> phase_ms;
    DeviceCounters step_counters{};
    uint64_t counted_steps = 0, forward_flops = 0;
    auto cycle = [&] {
      double total = 0;
      for (uint64_t i = 0; i < stage->cycle(); ++i, ++step) {
        const StepPlan plan = stage->plan(step);
        const DeviceCounters before = device->counters();
        const auto t0 = bench_clock::now();
        Tape tape(*device);
        run_train_step(tape, model, groups, adam, flag, plan, batch, cfg, step, [&](Tape&, StepForward& f) {
          // Called between the forward and the backward: the forward's products so far.
          forward_flops += device->counters().flops - before.flops;
          if (noise) accumulate_feature_std(f.out.get("frames").value(), batch.targets.frames, noise_acc);
        });
        const DeviceCounters spent = counters_since(device->counters(), before);
        device->finish();
        const double ms = ms_since(t0);
        phase_ms[plan.phase].push_back(ms);
        step_counters.launches += spent.launches;
        step_counters.host_syncs += spent.host_syncs;
        step_counters.flops += spent.flops;
        ++counted_steps;
        total += ms;
      }
      return total;
    };
    const double first_ms = cycle();  // includes kernel compiles
    for (int i = 0; i < run.warmup; ++i) cycle();
    phase_ms.clear();
    step_counters = DeviceCounters{};
    counted_steps = 0;
    forward_flops = 0;
    const Stats s = stats_of(timed_runs(cycle, run.min_time, run.min_runs));
    if (flag.read().first_bad_step >= 0)
      throw Error("momp bench train: " + config + ": a step gave NaN or Inf");
    const double per_step = s.median / (double)stage->cycle();
    const double fps = 1000.0 * (double)batch.frames / per_step;
    std::string phases;
    for (const auto& [phase, v] : phase_ms) {
      char buf[64];
      std::snprintf(buf, sizeof buf, "  %s %.1f ms", phase.c_str(), stats_of(v).median);
      phases += buf;
    }
    std::printf(
        "%-28s %s  params=%zu  runs=%zu  first=%.0f ms  %.1f ms/step (%s)  %.0f frames/s  launches/step=%.0f "
        " "
        "host syncs/step=%.2f\n",
        config.c_str(), cfg.stage_type.c_str(), groups.count(), s.runs, first_ms, per_step,
        phases.c_str() + 2, fps, (double)step_counters.launches / (double)counted_steps,
        (double)step_counters.host_syncs / (double)counted_steps);
    // Model FLOPs as the issue counts them: the forward's GEMM and attention products, the
    // backward as twice the forward (whatever a stage freezes); beside it what the step ran.
    const double model_gflop = 3.0 * (double)forward_flops / (double)counted_steps * 1e-9;
    const double executed_gflop = (double)step_counters.flops / (double)counted_steps * 1e-9;
    const double mfu = model_gflop / (per_step * 1e-3) / peaks.gflops;
    const double peak_mib = (double)device->peak_held_bytes() / (1 << 20);
    std::printf(
        "%-28s model FLOPs %.2f GFLOP/step (3 x the forward's GEMM + attention products), executed %.2f; MFU "
        "%.1f%% = model FLOPs / step time / peak; device memory peak %.0f MiB\n",
        "", model_gflop, executed_gflop, 100.0 * mfu, peak_mib);
    std::fflush(stdout);
    if (o.profile) {
      device->set_profiling(true);
      const double profiled_ms = cycle();
      device->set_profiling(false);
      print_profile(device->take_profile(), (double)stage->cycle(), "step (one stage cycle)",
                    profiled_ms / (double)stage->cycle());
    }
    nlohmann::json peer;
    if (!o.torch_python.empty()) {
      peer = train_torch_peer(o, config, context.threads);
      const double ratio = fps / peer.at("frames_per_s").get<double>();
      std::printf("%-28s torch %s (%d threads, BLAS %s)  %.1f ms/step  %.0f frames/s  vs torch %.2f\n", "",
                  peer.at("torch").get<std::string>().c_str(), peer.at("threads").get<int>(),
                  peer.at("blas").get<std::string>().c_str(), peer.at("ms_per_step").get<double>(),
                  peer.at("frames_per_s").get<double>(), ratio);
      std::fflush(stdout);
      peer["vs_torch"] = ratio;
    }
    if (json.is_open()) {
      nlohmann::json j = bench_json(*device, context, run, s, first_ms);
      if (!peer.is_null()) j["torch_peer"] = peer;
      nlohmann::json per_phase;
      for (const auto& [phase, v] : phase_ms) per_phase[phase] = stats_of(v).median;
      j.update({{"bench", "train"},
                {"config", config},
                {"stage", cfg.stage_type},
                {"batch", o.batch},
                {"frames", o.frames},
                {"params", groups.count()},
                {"ms_per_step", per_step},
                {"ms_per_phase", per_phase},
                {"frames_per_s", fps},
                {"launches_per_step", (double)step_counters.launches / (double)counted_steps},
                {"model_gflop_per_step", model_gflop},
                {"executed_gflop_per_step", executed_gflop},
                {"peak_gflops", peaks.gflops},
                {"mfu", mfu},
                {"device_memory_peak_bytes", device->peak_held_bytes()},
                {"host_syncs_per_step", (double)step_counters.host_syncs / (double)counted_steps}});
      json << j.dump() << "\n";
    }
  }
  return 0;
}

}  // namespace momp
