// MOMP decoding: the cached decoder + cached experts and gating equal the full model run on
// the growing prefix, in both timing modes (blend and argmax mixtures).
#include <catch2/catch.hpp>

#include "core/opcase.hpp"
#include "experiments/decode/momp_step.hpp"
#include "tests/test_device.hpp"

using namespace momp;
using momp::test::test_device;

namespace {

std::string tiny_momp_yaml(const std::string& mode) {
  std::string stack = "    num_layers: 2\n    num_heads: 2\n    hidden_size: 8\n    ff_size: 12\n";
  std::string net = "      hidden_size: 6\n      num_layers: 2\n      num_heads: 2\n      ff_size: 10\n";
  return "model:\n  type: momp\n  ctc_head: true\n  encoder:\n" + stack + "  decoder:\n" + stack +
         "  mixture:\n    num_experts: 3\n    input_size: 8\n    mode: " + mode + "\n    expert:\n" + net +
         "    gating:\n" + net;
}

}  // namespace

TEST_CASE("cached MOMP decoding equals full-prefix recomputation", "[decode][moe]") {
  Device& d = test_device();
  for (std::string mode : {"blend", "argmax"}) {
    INFO("mixture mode " << mode);
    ParamGroup main("main"), gating("gating");
    LayerBuild build{&main, 11, 7, 151, &gating};
    auto root = ConfigNode::load_string(tiny_momp_yaml(mode), "tiny_momp.yaml");
    auto model = build_layer_as<MompModel>(root.section("model"), build, "");
    main.finalize(d, 9);
    gating.finalize(d, 10);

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

    MixtureRun run = model->mixture().default_run();
    for (Timing timing : {Timing::gt, Timing::free}) {
      INFO("timing " << timing_name(timing));
      GreedyOptions options;
      options.timing = timing;
      options.max_output_length = 5;
      options.stop_threshold = 2.0f;  // free: never stop early, compare every step
      CachedMompStepModel cached(*model, run);
      PrefixMompStepModel prefix(*model, run);
      GreedyResult a = greedy_decode(cached, batch, options);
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
