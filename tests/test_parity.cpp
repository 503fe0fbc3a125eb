// PyTorch parity (docs/parity.md): the C++ models on the 15 real sample sequences
// against tests/peers/momp_torch.py, an independent PyTorch implementation. This side
// builds the model from the shipped config (dropouts and noise off through overrides), writes
// a dump (the resolved config, the checkpoint, the batch, the loss components, the gradient of
// every parameter after backward of the total loss and a 120-frame greedy decode) into a temp
// dir, then runs the peer on it; the peer recomputes everything in float64 and fails on a
// relative error above 1e-4. Skipped (visibly) without ../shared/data or without torch.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "core/ag_ctc.hpp"
#include "core/ag_ops.hpp"
#include "core/checkpoint.hpp"
#include "core/losses.hpp"
#include "experiments/data/batching.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "experiments/eval/greedy.hpp"
#include "layers/model.hpp"
#include "tests/test_device.hpp"
#include "tests/test_support.hpp"

using namespace momp;
using momp::test::test_device;
using momp::test::torch_python;
namespace fs = std::filesystem;

namespace {

constexpr size_t kDecodeSteps = 120;
// The paper's best T2P weights (lambda_T 2, lambda_A 1; docs/model.md, Animation and total
// loss) and 1 for the mixture's L_B, L_V; the dump's meta.json carries them to the peer.
const std::map<std::string, float> kLossWeights = {
    {"ctc", 2.0f}, {"regression", 1.0f}, {"balance", 1.0f}, {"variance", 1.0f}, {"mdn_nll", 1.0f}};

struct ParityDir {
  fs::path path;
  explicit ParityDir(const std::string& tag) {
    path = fs::temp_directory_path() / ("momp_parity_" + tag + "_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~ParityDir() {
    if (std::getenv("MOMP_PARITY_KEEP")) return;  // keep the dump for a look by hand
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

/// MOMP_PARITY_SEED shifts every seed (by hand: see that the errors do not depend on one draw).
uint64_t seed_offset() {
  const char* s = std::getenv("MOMP_PARITY_SEED");
  return s ? std::strtoull(s, nullptr, 10) * 1000 : 0;
}

std::vector<float> as_float(const std::vector<int32_t>& v) { return std::vector<float>(v.begin(), v.end()); }

/// The 15 sample sequences (train, dev, test in file order) as one padded batch.
struct SampleBatch {
  size_t B = 0, N = 0, S = 0, L = 0;  ///< sentences, frames (longest), source tokens, glosses
  PaddedFrames frames;                ///< [B, N, 151], lengths = frames per sequence
  PaddedTokens src, gloss;
  ModelBatch batch;  ///< trg_input = frames[:, :N-1], trg_lengths = frames - 1
  Tensor target;     ///< frames[:, 1:] [B, N-1, 151] (zero padded)
  Tensor gloss_ids, gloss_lengths;
  size_t src_vocab = 0, gloss_vocab = 0;
  int src_pad = 1, gloss_blank = 0;
};

SampleBatch sample_batch(Device& d, const ConfigNode& root, const std::string& vocab_train) {
  DataConfig data = DataConfig::from_config(root);
  // vocab_train holds .text and raw-annotation .gloss files but no skeletons, so a run's
  // length-filtered build (load_run_vocabularies) cannot read it: every line, glosses cleaned.
  const bool src_is_gloss = data.src == "gloss";
  const std::string gloss_file = split_file(vocab_train, data.gloss);
  RunVocabularies vocab{
      Vocabulary::build(
          Vocabulary::Kind::source,
          read_lines(src_is_gloss ? gloss_file : split_file(vocab_train, "text"), src_is_gloss)),
      Vocabulary::build(Vocabulary::Kind::gloss, read_lines(gloss_file, true)), vocab_train};
  std::vector<Split> splits;
  for (const char* s : {"train", "dev", "test"}) splits.push_back(data.load(s));
  std::vector<const Sequence*> seqs;
  std::vector<std::vector<int32_t>> src, gloss;
  for (const Split& sp : splits)
    for (const Sequence& q : sp.sequences) {
      seqs.push_back(&q);
      src.push_back(vocab.source.encode(source_line(q, data.src)));
      gloss.push_back(vocab.gloss.encode(q.gloss));
    }
  SampleBatch s;
  s.src_vocab = vocab.source.size();
  s.gloss_vocab = vocab.gloss.size();
  s.src_pad = vocab.source.pad();
  s.gloss_blank = vocab.gloss.blank();
  s.frames = pad_frames(seqs);
  s.src = pad_tokens(src, s.src_pad);
  s.gloss = pad_tokens(gloss, vocab.gloss.pad());
  s.B = seqs.size();
  s.N = s.frames.max_frames;
  s.S = s.src.max_tokens;
  s.L = s.gloss.max_tokens;
  const size_t T = s.N - 1, F = kFrameValues;
  std::vector<float> in(s.B * T * F), out(s.B * T * F);
  std::vector<int32_t> trg_lengths(s.B);
  for (size_t b = 0; b < s.B; ++b) {
    for (size_t t = 0; t < T; ++t)
      for (size_t f = 0; f < F; ++f) {
        in[(b * T + t) * F + f] = s.frames.frame(b, t)[f];
        out[(b * T + t) * F + f] = s.frames.frame(b, t + 1)[f];
      }
    trg_lengths[b] = s.frames.lengths[b] - 1;
  }
  s.batch.src = Tensor::from_host_i32(d, {s.B, s.S}, s.src.ids);
  s.batch.src_lengths = Tensor::from_host_i32(d, {s.B}, s.src.lengths);
  s.batch.trg_input = Tensor::from_host(d, {s.B, T, F}, in);
  s.batch.trg_lengths = Tensor::from_host_i32(d, {s.B}, trg_lengths);
  s.target = Tensor::from_host(d, {s.B, T, F}, out);
  s.gloss_ids = Tensor::from_host_i32(d, {s.B, s.L}, s.gloss.ids);
  s.gloss_lengths = Tensor::from_host_i32(d, {s.B}, s.gloss.lengths);
  return s;
}

/// Biases and layer-norm parameters start at 0 and 1: give them random values so that a wrong
/// mapping of any of them on the peer's side changes the results (the padding row stays 0).
void perturb_trivial_params(const std::vector<ParamGroup*>& groups, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-0.1f, 0.1f);
  for (ParamGroup* g : groups) {
    std::vector<float> v = g->values().to_host();
    for (const auto& p : g->params()) {
      const std::string& n = p->name;
      const bool bias = n.size() >= 4 && n.compare(n.size() - 4, 4, "bias") == 0;
      const bool gain = n.find("norm.weight") != std::string::npos;
      if (!bias && !gain) continue;
      for (size_t i = 0; i < shape_numel(p->shape); ++i) v[p->offset + i] = (gain ? 1.0f : 0.0f) + u(rng);
    }
    g->values().copy_from_host(v);
  }
}

void add_grads(std::vector<NamedTensor>& out, const std::vector<ParamGroup*>& groups) {
  for (ParamGroup* g : groups) {
    std::vector<float> grads = g->grads().to_host();
    for (const auto& p : g->params()) {
      const size_t n = shape_numel(p->shape);
      out.push_back({"grad." + p->name, p->shape,
                     std::vector<float>(grads.begin() + p->offset, grads.begin() + p->offset + n)});
    }
  }
}

NamedTensor host(const std::string& name, const Tensor& t) { return {name, t.shape(), t.to_host()}; }
NamedTensor host_i32(const std::string& name, const Tensor& t) {
  return {name, t.shape(), as_float(t.to_host_i32())};
}

void add_batch(std::vector<NamedTensor>& out, const SampleBatch& s) {
  out.push_back({"batch.frames", {s.B, s.N, (size_t)kFrameValues}, s.frames.values});
  out.push_back({"batch.frame_lengths", {s.B}, as_float(s.frames.lengths)});
  out.push_back({"batch.src", {s.B, s.S}, as_float(s.src.ids)});
  out.push_back({"batch.src_lengths", {s.B}, as_float(s.src.lengths)});
  out.push_back({"batch.gloss", {s.B, s.L}, as_float(s.gloss.ids)});
  out.push_back({"batch.gloss_lengths", {s.B}, as_float(s.gloss.lengths)});
}

/// The test's config: the shipped file with data at the sample and every source of randomness
/// off (dropouts 0, PT's fixed FF dropout off, no Gaussian noise, blend mixture). The same
/// resolved YAML goes into the dump for the peer.
ConfigNode parity_config(const std::string& file, const std::string& shared, bool momp,
                         const std::vector<std::string>& extra) {
  ConfigNode root = ConfigNode::load_file(std::string(MOMP_SOURCE_DIR) + "/configs/" + file);
  const std::string sample = shared + "/phoenix14t_sample/";
  std::vector<std::string> o = {"data.train=" + sample + "train", "data.dev=" + sample + "dev",
                                "data.test=" + sample + "test", "model.gaussian_noise=false"};
  for (const char* stack : {"encoder", "decoder"})
    for (const char* key : {"dropout=0.0", "pt_fixed_ff_dropout=false", "embeddings.dropout=0.0"})
      o.push_back(std::string("model.") + stack + "." + key);
  if (momp) {
    o.push_back("model.pose_head.mode=blend");
    for (const char* net : {"expert", "gating"})
      o.push_back(std::string("model.pose_head.") + net + ".dropout=0.0");
  }
  o.insert(o.end(), extra.begin(), extra.end());
  for (const std::string& a : o) root.apply_override(a);
  return root;
}

void write_config(const ConfigNode& root, const fs::path& path) {
  YAML::Emitter e;
  e << root.yaml();
  std::ofstream(path) << e.c_str() << "\n";
}

void write_meta(const fs::path& path, const nlohmann::json& meta) {
  std::ofstream(path) << meta.dump(2) << "\n";
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void run_peer(const std::string& python, const fs::path& dir, std::chrono::steady_clock::time_point t0) {
  std::printf("C++ side (build, forward, backward, decode, dump): %.1f s\n", seconds_since(t0));
  const auto t1 = std::chrono::steady_clock::now();
  const std::string cmd = python + " " + MOMP_SOURCE_DIR + "/tests/peers/momp_torch.py check --config " +
                          (dir / "config.yaml").string() + " --dump " + dir.string();
  std::printf("running: %s\n", cmd.c_str());
  const momp::test::RunResult peer = momp::test::run_command(cmd + " 2>&1");
  std::fwrite(peer.output.data(), 1, peer.output.size(), stdout);  // the peer's report, for ctest's log
  std::fflush(stdout);
  INFO("peer command: " << cmd);
  REQUIRE(peer.status == 0);
  CHECK(peer.output.find("PARITY OK") != std::string::npos);
  std::printf("peer: %.1f s\n", seconds_since(t1));
}

/// Builds the config's model on the sample batch, runs forward, the weighted loss terms and
/// backward, a 120-frame free-running decode, dumps everything and runs the peer on it.
void run_parity(const std::string& tag, const std::string& file, bool momp, uint64_t seed) {
  MOMP_REQUIRE_SHARED_DATA(shared);
  const std::string python = torch_python();
  if (python.empty()) MOMP_SKIP("PyTorch parity needs python3 with torch, numpy and yaml (python3-torch)");
  Device& d = test_device();
  const auto t0 = std::chrono::steady_clock::now();
  ParityDir dir(tag);
  ConfigNode root = parity_config(file, shared, momp, {});
  write_config(root, dir.path / "config.yaml");
  // Vocabularies of the full PHOENIX14T train split (every sample word and gloss is in it).
  SampleBatch s = sample_batch(d, root, shared + "/phoenix14t/train");
  REQUIRE(s.B == 15);

  BuiltModel built = build_model(root.section("model"), {s.src_vocab, s.gloss_vocab, (size_t)kFrameValues},
                                 &d, seed + seed_offset());
  Model& model = *built.model;
  const std::vector<ParamGroup*> groups = built.groups->pointers();
  perturb_trivial_params(groups, (uint32_t)(seed + 2 + seed_offset()));

  Tape tape(d);
  tape.set_training(true);  // the training path; the config has every dropout and the noise off
  for (ParamGroup* g : groups) g->zero_grad();
  const MixtureRun run = model.default_run();
  Outputs out = model.forward(tape, s.batch, run);
  LossTargets targets;
  targets.frames = s.target;
  targets.lengths = s.batch.trg_lengths;
  targets.gloss = s.gloss_ids;
  targets.gloss_lengths = s.gloss_lengths;
  const LossTerms terms = model.losses(tape, out, targets);
  Var total;
  nlohmann::json weights = nlohmann::json::object();
  for (const auto& [name, term] : terms) {
    REQUIRE(kLossWeights.count(name));
    const float w = kLossWeights.at(name);
    weights[name] = w;
    Var weighted = scale(tape, term, w);
    total = total.defined() ? add(tape, total, weighted) : weighted;
  }
  tape.backward(total);

  std::vector<NamedTensor> dump;
  add_batch(dump, s);
  for (const auto& [name, term] : terms) dump.push_back(host("loss." + name, term.value()));
  dump.push_back(host("loss.total", total.value()));
  dump.push_back(host("forward.frames", out.get("frames").value()));
  if (momp) dump.push_back(host("forward.r", out.get("r").value()));
  if (out.has("alpha")) dump.push_back(host("forward.alpha", out.get("alpha").value()));
  add_grads(dump, groups);

  GreedyOptions go;
  go.timing = Timing::free;
  go.max_output_length = kDecodeSteps;
  go.stop_threshold = 2.0f;  // the counter never reaches it: all 120 steps for every sentence
  std::unique_ptr<StepModel> step = model.step_model(run);
  GreedyResult dec = greedy_decode(*step, s.batch, go);
  REQUIRE(dec.frames.shape() == Shape{s.B, kDecodeSteps + 1, 151});
  dump.push_back(host("decode.frames", dec.frames));
  dump.push_back(host_i32("decode.lengths", dec.lengths));

  save_checkpoint((dir.path / "model.safetensors").string(), {groups.begin(), groups.end()},
                  nlohmann::json::object());
  write_safetensors((dir.path / "dump.safetensors").string(), dump, {});
  std::string pose_head;  // the type the model built, preset defaults included
  for (const Layer* part : model.children())
    if (part->path() == "pose_head") pose_head = part->type();
  REQUIRE(!pose_head.empty());
  write_meta(dir.path / "meta.json",
             {{"model", model.type()},
              {"pose_head", pose_head},
              {"loss_weights", weights},
              {"src_vocab", s.src_vocab},
              {"gloss_vocab", s.gloss_vocab},
              {"gloss_blank", s.gloss_blank},
              {"src_pad", s.src_pad},
              {"reg_loss", "mse, mask nonzero, normalisation pt"},
              {"ctc_reduction", "mean"},
              {"decode", {{"timing", "free"}, {"steps", kDecodeSteps}, {"seed", "trg_input[:, 0]"}}},
              {"vocabularies", shared + "/phoenix14t/train"}});
  run_peer(python, dir.path, t0);
}

}  // namespace

TEST_CASE("PyTorch parity: MOMP T2P losses, gradients and greedy decode on the 15 sample sequences",
          "[parity][models]") {
  run_parity("momp", "momp_t2p.yaml", true, 61);
}

TEST_CASE("PyTorch parity: PT T2P loss, gradients and greedy decode on the 15 sample sequences",
          "[parity][models]") {
  run_parity("pt", "pt_t2p.yaml", false, 71);
}

TEST_CASE("PyTorch parity: PT + MDN T2P losses, gradients and greedy decode on the 15 sample sequences",
          "[parity][models]") {
  run_parity("pt_mdn", "pt_mdn_t2p.yaml", false, 81);
}

TEST_CASE(
    "PyTorch parity: MOMP with MLP experts T2P, losses, gradients and greedy decode on the 15 sample "
    "sequences",
    "[parity][models]") {
  run_parity("momp_mlp", "momp_mlp_experts_t2p.yaml", true, 91);
}
