// `momp bench kernels|decode|train`: the command line of the benchmarks in experiments/bench/
// (which take the device from here: app/ is the only code that opens it).
#include <memory>
#include <string>
#include <vector>

#include "experiments/app/command.hpp"
#include "experiments/bench/bench_decode.hpp"
#include "experiments/bench/bench_kernels.hpp"
#include "experiments/bench/bench_train.hpp"

namespace momp {
namespace {

struct BenchOptions {
  std::string mode;
  std::vector<std::string> filters;
  RunTiming run;
  std::string json_path;
};

std::function<int()> setup_bench(CLI::App& sub) {
  auto o = std::make_shared<BenchOptions>();
  auto dec = std::make_shared<DecodeBenchOptions>();
  sub.add_option("what", o->mode, "kernels | train | decode")
      ->required()
      ->check(CLI::IsMember({"kernels", "train", "decode"}));
  // Timing options of every mode.
  sub.add_option("--min-time", o->run.min_time, "minimum seconds of timed runs per case")
      ->capture_default_str();
  sub.add_option("--min-runs", o->run.min_runs, "minimum timed runs per case")->capture_default_str();
  sub.add_option("--warmup", o->run.warmup, "untimed runs after the first call")->capture_default_str();
  sub.add_flag("--quick", o->run.quick, "short runs: 1 warm-up, >= 3 runs, >= 0.1 s");
  sub.add_option("--json", o->json_path, "also write one JSON object per case to this file");
  // kernels only.
  CLI::Option* filter =
      sub.add_option("--filter", o->filters,
                     "kernels: run only cases whose 'family(params)' contains this text (repeatable)");
  // decode and train: the models, the batch shape and the PyTorch peer.
  auto tr = std::make_shared<TrainBenchOptions>();
  std::string decode_configs, train_configs;
  for (const std::string& c : kDefaultDecodeConfigs)
    decode_configs += (decode_configs.empty() ? "" : ", ") + c;
  for (const std::string& c : kDefaultTrainConfigs) train_configs += (train_configs.empty() ? "" : ", ") + c;
  auto shape = std::make_shared<DecodeBenchOptions>();  // what the user gave; copied into dec / tr
  std::vector<CLI::Option*> model_options = {
      sub.add_option("--config", shape->configs,
                     "decode, train: experiment YAML (repeatable; decode default " + decode_configs +
                         "; train default " + train_configs + ")"),
      sub.add_option("--set", shape->sets,
                     "decode, train: override a key in each config (value parsed as YAML)"),
      sub.add_option("--batch", shape->batch,
                     "decode, train: sentences per batch (default decode 8, train 32)"),
      sub.add_option("--frames", shape->frames,
                     "decode: steps per sentence; train: frames per sentence (default 120 / 100)"),
      sub.add_option("--src-tokens", shape->src_tokens, "decode, train: source tokens per sentence")
          ->capture_default_str(),
      sub.add_option("--src-vocab", shape->src_vocab, "decode, train: source vocabulary size")
          ->capture_default_str(),
      sub.add_option("--gloss-vocab", shape->gloss_vocab, "decode, train: CTC vocabulary size")
          ->capture_default_str(),
      sub.add_option("--torch-python", shape->torch_python,
                     "decode, train: a python with torch (e.g. a venv with the PyPI wheel): time the PyTorch "
                     "peer (tests/peers/momp_torch.py) beside momp and print `vs torch R`"),
      sub.add_flag(
          "--profile", shape->profile,
          "decode, train: after the timed runs, one more with each launch timed on the device; print "
          "the kernels by device time")};
  std::vector<CLI::Option*> decode_only = {
      sub.add_option("--timing", dec->timing, "decode: gt | free")
          ->check(CLI::IsMember({"gt", "free"}))
          ->capture_default_str(),
      sub.add_flag("--prefix", dec->prefix,
                   "decode: also time the full-prefix recomputation (PT's search.py)")};
  std::vector<CLI::Option*> train_only = {
      sub.add_option("--gloss-tokens", tr->gloss_tokens, "train: CTC targets per sentence")
          ->capture_default_str()};
  return [o, dec, tr, shape, filter, model_options, decode_only, train_only] {
    const auto misuse = [&](const CLI::Option* opt) {
      std::fprintf(stderr, "momp bench %s: %s applies to another mode (see momp bench --help)\n",
                   o->mode.c_str(), opt->get_name().c_str());
      return 2;
    };
    if (o->mode != "kernels" && filter->count()) return misuse(filter);
    for (const CLI::Option* opt : model_options)
      if (o->mode == "kernels" && opt->count()) return misuse(opt);
    for (const CLI::Option* opt : decode_only)
      if (o->mode != "decode" && opt->count()) return misuse(opt);
    for (const CLI::Option* opt : train_only)
      if (o->mode != "train" && opt->count()) return misuse(opt);
    if (o->mode == "kernels")
      return run_kernel_bench(KernelBenchOptions{o->filters, o->run, o->json_path}, cli_device_unannounced);
    // The shared shape options (both option structs name them alike): given ones override each
    // mode's own defaults.
    auto given = [&](size_t i) { return model_options[i]->count() > 0; };
    auto fill = [&](auto& m) {
      m.configs = shape->configs;
      m.sets = shape->sets;
      if (given(2)) m.batch = shape->batch;
      if (given(3)) m.frames = shape->frames;
      m.src_tokens = shape->src_tokens;
      m.src_vocab = shape->src_vocab;
      m.gloss_vocab = shape->gloss_vocab;
      m.run = o->run;
      m.json_path = o->json_path;
      m.torch_python = shape->torch_python;
      m.profile = shape->profile;
    };
    if (o->mode == "decode") {
      fill(*dec);
      return run_decode_bench(*dec, cli_device_unannounced);
    }
    fill(*tr);
    return run_train_bench(*tr, cli_device_unannounced);
  };
}

MOMP_REGISTER(Command, "bench",
              Command{70,
                      "Benchmarks: kernels (op cases vs peaks and peers), decode (greedy decoding), train (a "
                      "training step)",
                      setup_bench});

}  // namespace
}  // namespace momp
