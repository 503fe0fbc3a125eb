// Decoding through Model::step_model(): the cached decoder + the pose head's cached step equal
// the full model run on the growing prefix, in both timing modes, for the mixture (blend,
// argmax, MLP experts) and the MDN head; and `momp bench decode`.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>

#include "tests/support/opcase.hpp"
#include "experiments/eval/greedy.hpp"
#include "tests/test_device.hpp"
#include "tests/test_support.hpp"

using namespace momp;
using momp::test::test_device;

namespace {

std::string tiny_momp_yaml(const std::string& mode, const std::string& expert_type = "causal_transformer") {
  std::string stack = "    num_layers: 2\n    num_heads: 2\n    hidden_size: 8\n    ff_size: 12\n";
  std::string net = "      hidden_size: 6\n      num_layers: 2\n      num_heads: 2\n      ff_size: 10\n";
  std::string expert = expert_type == "mlp" ? "      type: mlp\n      hidden_size: 6\n" : net;
  return "model:\n  type: momp\n  aux_head:\n    type: ctc\n  encoder:\n" + stack + "  decoder:\n" + stack +
         "  pose_head:\n    num_experts: 3\n    mode: " + mode + "\n    expert:\n" + expert +
         "    gating:\n" + net;
}

std::string tiny_pt_mdn_yaml() {
  std::string stack = "    num_layers: 2\n    num_heads: 2\n    hidden_size: 8\n    ff_size: 12\n";
  return "model:\n  type: progressive_transformer\n  encoder:\n" + stack + "  decoder:\n" + stack +
         "  pose_head:\n    type: mdn\n    num_components: 3\n";
}

}  // namespace

TEST_CASE("cached decoding equals full-prefix recomputation for every pose head", "[decode][moe]") {
  Device& d = test_device();
  const std::vector<std::pair<std::string, std::string>> models = {
      {"momp blend", tiny_momp_yaml("blend")},
      {"momp argmax", tiny_momp_yaml("argmax")},
      {"momp, mlp experts", tiny_momp_yaml("blend", "mlp")},
      {"PT + MDN", tiny_pt_mdn_yaml()}};
  for (const auto& [name, yaml] : models) {
    INFO("model " << name);
    auto root = ConfigNode::load_string(yaml, "tiny.yaml");
    BuiltModel built = build_model(root.section("model"), {11, 7, 151}, &d, 9);
    Model& model = *built.model;

    const size_t B = 2, S = 4, T = 6;
    ModelBatch batch;
    batch.src = Tensor::from_host_i32(d, {B, S}, {4, 5, 6, 3, 7, 8, 3, 1});
    batch.src_lengths = Tensor::from_host_i32(d, {B}, {4, 3});
    HostRng rng(31);
    std::vector<float> trg = rng.uniform_vector(B * T * 151, -0.5, 0.5);
    for (size_t b = 0; b < B; ++b)
      for (size_t t = 0; t < T; ++t) trg[(b * T + t) * 151 + 150] = (float)t / (float)T;
    batch.trg_input = Tensor::from_host(d, {B, T, 151}, trg);
    batch.trg_lengths = Tensor::from_host_i32(d, {B}, {6, 4});

    MixtureRun run = model.default_run();
    for (Timing timing : {Timing::gt, Timing::free}) {
      INFO("timing " << timing_name(timing));
      GreedyOptions options;
      options.timing = timing;
      options.max_output_length = 5;
      options.stop_threshold = 2.0f;  // free: never stop early, compare every step
      std::unique_ptr<StepModel> cached = model.step_model(run);
      PrefixStepModel prefix(model, run);
      GreedyResult a = greedy_decode(*cached, batch, options);
      GreedyResult b = greedy_decode(prefix, batch, options);
      REQUIRE(a.frames.shape() == b.frames.shape());
      CHECK(a.lengths.to_host_i32() == b.lengths.to_host_i32());
      // Valid rows agree; rows past a sentence's length are zero in both.
      CloseReport r = require_close(a.frames.to_host(), b.frames.to_host(), 1e-5, 1e-5, "frames");
      INFO(r.message);
      CHECK(r.ok);
    }
  }
}

// Above 16 rows a step's Linears run the tiled GEMM on transposed weights; the decode's frozen
// weights (core/gemm.hpp) transpose each weight once, so no step after the first transposes,
// and it launches as many kernels as a step at 2 rows, its pre-norms inside its GEMMs at both
// (core/ag_layer_norm.hpp, pre_norm). The frames still equal the full-prefix recomputation's.
TEST_CASE("cached decoding at 20 sentences transposes each weight once per decode", "[decode][moe]") {
  Device& d = test_device();
  auto root = ConfigNode::load_string(tiny_momp_yaml("blend"), "tiny.yaml");
  BuiltModel built = build_model(root.section("model"), {11, 7, 151}, &d, 9);
  Model& model = *built.model;
  const MixtureRun run = model.default_run();
  auto batch_of = [&](size_t B, size_t T) {
    ModelBatch batch;
    std::vector<int32_t> src(B * 4), src_len(B, 4), trg_len(B, (int32_t)T);
    for (size_t i = 0; i < src.size(); ++i) src[i] = 3 + (int32_t)(i % 8);
    batch.src = Tensor::from_host_i32(d, {B, 4}, src);
    batch.src_lengths = Tensor::from_host_i32(d, {B}, src_len);
    HostRng rng(41);
    std::vector<float> trg = rng.uniform_vector(B * T * 151, -0.5, 0.5);
    batch.trg_input = Tensor::from_host(d, {B, T, 151}, trg);
    batch.trg_lengths = Tensor::from_host_i32(d, {B}, trg_len);
    return batch;
  };
  auto loop_launches = [&](size_t B, size_t T) {
    std::unique_ptr<StepModel> cached = model.step_model(run);
    return greedy_decode(*cached, batch_of(B, T), GreedyOptions{}).loop.launches;
  };
  // Launches by profile name of decoding steps 4 to 6 (6 steps less 3).
  auto later_steps = [&](size_t B) {
    std::map<std::string, int64_t> launches;
    for (const size_t T : {size_t(6), size_t(3)}) {
      std::unique_ptr<StepModel> cached = model.step_model(run);
      d.set_profiling(true);
      greedy_decode(*cached, batch_of(B, T), GreedyOptions{});
      d.set_profiling(false);
      for (const ProfileEntry& e : d.take_profile())
        launches[e.what] += T == 6 ? (int64_t)e.launches : -(int64_t)e.launches;
    }
    return launches;
  };
  auto total = [](const std::map<std::string, int64_t>& launches) {
    int64_t n = 0;
    for (const auto& kv : launches) n += kv.second;
    return n;
  };
  auto norms = [](const std::map<std::string, int64_t>& launches) {
    auto it = launches.find("layer_norm_forward");
    return it == launches.end() ? int64_t(0) : it->second;
  };
  const uint64_t per_step_2 = loop_launches(2, 6) / 6;
  CHECK(loop_launches(2, 6) == 6 * per_step_2);
  const auto at_20 = later_steps(20), at_2 = later_steps(2);
  for (const auto& [what, count] : at_20) {
    INFO(what);
    CHECK((what.rfind("transpose", 0) != 0 || count == 0));
  }
  CHECK(total(at_20) == total(at_2));
  CHECK(norms(at_20) == norms(at_2));
  CHECK(total(at_2) > 0);

  const ModelBatch batch = batch_of(20, 5);
  std::unique_ptr<StepModel> cached = model.step_model(run);
  PrefixStepModel prefix(model, run);
  GreedyResult a = greedy_decode(*cached, batch, GreedyOptions{});
  GreedyResult b = greedy_decode(prefix, batch, GreedyOptions{});
  CloseReport r = require_close(a.frames.to_host(), b.frames.to_host(), 1e-5, 1e-5, "frames");
  INFO(r.message);
  CHECK(r.ok);
  CHECK(d.frozen_weights() == nullptr);  // end() let the weights go
}

TEST_CASE("momp bench decode times the cached and full-prefix step models of a config", "[decode][cli]") {
  namespace fs = std::filesystem;
  using momp::test::quoted;
  using momp::test::run_command;
  const fs::path dir = fs::temp_directory_path() / ("momp_bench_decode_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string config = (dir / "tiny_momp.yaml").string(), json = (dir / "bench.json").string();
  std::ofstream(config) << tiny_momp_yaml("blend");
  const std::string bench = quoted(MOMP_BINARY) + " bench decode --config " + quoted(config) +
                            " --batch 2 --frames 5 --src-tokens 4 --src-vocab 11 --gloss-vocab 7 --quick";
  for (const std::string timing : {"gt", "free"}) {
    INFO("timing " << timing);
    const momp::test::RunResult r =
        run_command(bench + " --prefix --timing " + timing + " --json " + quoted(json) + " 2>&1");
    INFO(r.output);
    REQUIRE(r.status == 0);
    std::ifstream in(json);
    std::vector<nlohmann::json> lines;
    for (std::string line; std::getline(in, line);) lines.push_back(nlohmann::json::parse(line));
    REQUIRE(lines.size() == 2);
    CHECK(lines[0]["step_model"] == "cached");
    CHECK(lines[1]["step_model"] == "prefix");
    for (const auto& j : lines) {
      CHECK(j["steps"] == 5);
      CHECK(j["timing"] == timing);
      CHECK(j["host_syncs"] == 0);  // 5 steps < sync_every: the loop reads nothing back
      CHECK(j["median_ms"].get<double>() > 0.0);
    }
    // The cache runs the encoder once in begin(); the prefix model re-runs the whole model.
    CHECK(lines[0]["launches"].get<uint64_t>() < lines[1]["launches"].get<uint64_t>());
  }
  // --profile: one more decode with each launch timed, its kernels by device time, and the
  // weights-read roofline on every row.
  const momp::test::RunResult profiled = run_command(bench + " --profile 2>&1");
  INFO(profiled.output);
  REQUIRE(profiled.status == 0);
  CHECK(profiled.output.find("profile per step: device busy") != std::string::npos);
  CHECK(profiled.output.find("roofline: the step's GEMMs read") != std::string::npos);
  CHECK(profiled.output.find("attention_forward") != std::string::npos);
  // Options of another mode are errors, not silent no-ops.
  CHECK(run_command(bench + " --filter gemm 2>&1").status == 2);
  CHECK(run_command(quoted(MOMP_BINARY) + " bench kernels --batch 2 2>&1").status == 2);
  CHECK(run_command(quoted(MOMP_BINARY) + " bench train --timing gt 2>&1").status == 2);
  const momp::test::RunResult bad = run_command(bench + " --set model.type=linear 2>&1");
  CHECK(bad.status > 0);  // a ConfigError, not a crash
  std::error_code ec;
  fs::remove_all(dir, ec);
}

TEST_CASE("momp bench decode --torch-python prints the PyTorch peer after each row", "[decode][cli]") {
  namespace fs = std::filesystem;
  using momp::test::quoted;
  using momp::test::run_command;
  const fs::path dir = fs::temp_directory_path() / ("momp_bench_decode_peer_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string config = (dir / "tiny_momp.yaml").string(), json = (dir / "bench.json").string();
  std::ofstream(config) << tiny_momp_yaml("blend");
  // One PoCL thread, so one torch thread: small ops on two spinning OpenMP threads of a loaded
  // machine take seconds.
  const std::string bench = "POCL_MAX_PTHREAD_COUNT=1 " + quoted(MOMP_BINARY) + " bench decode --config " +
                            quoted(config) +
                            " --batch 2 --frames 5 --src-tokens 4 --src-vocab 11 --gloss-vocab 7 --quick";
  // A peer that fails is an error naming its command; the option belongs to decode and train.
  const momp::test::RunResult failed = run_command(bench + " --torch-python false 2>&1");
  CHECK(failed.status == 1);
  CHECK(failed.output.find("the torch peer failed (false ") != std::string::npos);
  CHECK(run_command(quoted(MOMP_BINARY) + " bench kernels --torch-python python3 2>&1").status == 2);

  const std::string python = momp::test::torch_python();
  if (python.empty()) MOMP_SKIP("the torch peer needs python3 with torch, numpy and yaml (python3-torch)");
  const momp::test::RunResult r =
      run_command(bench + " --prefix --torch-python " + quoted(python) + " --json " + quoted(json) + " 2>&1");
  INFO(r.output);
  REQUIRE(r.status == 0);
  // Each momp row, then its peer line.
  std::istringstream out(r.output);
  std::vector<std::string> rows;
  for (std::string line; std::getline(out, line);)
    if (line.find(config) == 0 || line.find(" torch ") != std::string::npos) rows.push_back(line);
  REQUIRE(rows.size() == 4);
  for (size_t i = 0; i < 4; i += 2) {
    CHECK(rows[i].find(i == 0 ? " cached " : " prefix ") != std::string::npos);
    CHECK(rows[i].find("x real time  launches/step=") != std::string::npos);
    CHECK(rows[i].find("launches/frame=") != std::string::npos);
    CHECK(rows[i + 1].find("(1 threads, BLAS ") != std::string::npos);
    CHECK(rows[i + 1].find(" ms/step  ") != std::string::npos);
    CHECK(rows[i + 1].find("x real time  vs torch ") != std::string::npos);
  }
  std::ifstream in(json);
  std::vector<nlohmann::json> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(nlohmann::json::parse(line));
  REQUIRE(lines.size() == 2);
  for (const auto& j : lines) {
    INFO(j.dump());
    REQUIRE(j.contains("torch_peer"));
    const nlohmann::json& p = j["torch_peer"];
    CHECK(p["threads"] == 1);
    CHECK(p["steps"] == 5);
    CHECK(p["params"] == j["params"]);  // the same model
    CHECK(p["frames_per_s"].get<double>() > 0.0);
    CHECK(p["vs_torch"].get<double>() ==
          Approx(j["frames_per_s"].get<double>() / p["frames_per_s"].get<double>()));
    CHECK(j["real_time_factor"].get<double>() == Approx(j["frames_per_s"].get<double>() / 25.0));
    CHECK(j["launches_per_frame"].get<double>() ==
          Approx(j["launches"].get<double>() / j["steps"].get<double>() / 2.0));
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
}

TEST_CASE(
    "momp bench train times whole bcd cycles of a config's training step: model FLOPs, MFU, memory, "
    "--profile",
    "[train][cli]") {
  namespace fs = std::filesystem;
  using momp::test::quoted;
  using momp::test::run_command;
  const fs::path dir = fs::temp_directory_path() / ("momp_bench_train_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string config = (dir / "tiny_momp.yaml").string(), json = (dir / "bench.json").string();
  std::ofstream(config) << tiny_momp_yaml("blend")
                        << "training: {stage: {type: bcd, f_per_g: 3}, max_steps: 8, model_dir: unused}\n";
  const momp::test::RunResult r =
      run_command(quoted(MOMP_BINARY) + " bench train --config " + quoted(config) +
                  " --batch 2 --frames 7 --src-tokens 4 --gloss-tokens 2 --src-vocab 11 --gloss-vocab 7 "
                  "--quick --profile "
                  "--json " +
                  quoted(json) + " 2>&1");
  INFO(r.output);
  REQUIRE(r.status == 0);
  CHECK(r.output.find("3 x the forward's GEMM + attention products") != std::string::npos);
  CHECK(r.output.find("profile per step (one stage cycle): device busy") != std::string::npos);
  std::ifstream in(json);
  std::string line;
  REQUIRE(std::getline(in, line));
  const nlohmann::json j = nlohmann::json::parse(line);
  CHECK(j["bench"] == "train");
  CHECK(j["stage"] == "bcd");
  CHECK(j["ms_per_phase"].contains("F"));
  CHECK(j["ms_per_phase"].contains("G"));
  CHECK(j["host_syncs_per_step"] == 0.0);  // a step reads nothing back
  CHECK(j["launches_per_step"].get<double>() > 0.0);
  // A bcd cycle freezes the gating network in F steps and the rest in G steps, so a step runs
  // fewer products than 3x its forward; it runs more than the forward alone.
  const double model_gflop = j["model_gflop_per_step"].get<double>(),
               executed = j["executed_gflop_per_step"].get<double>();
  CHECK(model_gflop > 0.0);
  CHECK(executed > model_gflop / 3.0);
  CHECK(executed <= model_gflop * 1.0001);
  CHECK(j["mfu"].get<double>() > 0.0);
  CHECK(j["device_memory_peak_bytes"].get<uint64_t>() > 0);
  // CTC needs frames >= 2 glosses + 1: refused with a message, not a NaN.
  CHECK(run_command(quoted(MOMP_BINARY) + " bench train --config " + quoted(config) +
                    " --frames 4 --gloss-tokens 2 2>&1")
            .status > 0);
  fs::remove_all(dir);
}
