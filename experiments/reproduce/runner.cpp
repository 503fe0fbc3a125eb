#include "experiments/reproduce/runner.hpp"

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/atomic_output.hpp"
#include "core/checkpoint.hpp"
#include "core/config.hpp"
#include "core/error.hpp"
#include "core/kernel_source.hpp"
#include "core/source_dir.hpp"
#include "experiments/data/pt_writer.hpp"
#include "experiments/data/synth/synth_corpus.hpp"
#include "experiments/eval/expert_analysis.hpp"
#include "experiments/eval/pose_test.hpp"
#include "experiments/train/trained_model.hpp"
#include "experiments/train/trainer.hpp"

namespace momp::reproduce {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

/// The rows' and the evaluator's data: prefixes name this directory; reproduce replaces it by
/// the corpus it renders for the scale. Any other prefix is a user's own data, used as it is.
constexpr const char* kSynthPrefixDir = "data/synth_phoenix";

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

bool on_synth_data(const ConfigNode& root) {
  const std::string train = root.section("data").get<std::string>("train", "");
  return fs::path(train).parent_path() == kSynthPrefixDir;
}

std::string short_hash(const std::string& hash) { return hash.substr(0, 12); }

/// Trains `root` into its training.model_dir: continues the run there when it has a
/// checkpoint (an interrupted sitting, or a finished run whose scoring was cut off), else
/// starts it afresh.
void train(Device& device, const ConfigNode& root, const std::string& run_dir, std::FILE* log) {
  TrainOptions o;
  o.resume = fs::exists(fs::path(run_dir) / "latest.ckpt");
  o.overwrite = !o.resume;
  o.log = log;
  Trainer trainer(device, root, o);
  const TrainResult r = trainer.run();
  if (r.exit_code() != 0)
    throw TrainingInterrupted(run_dir + ": training stopped by " + r.stop_reason +
                                  " (its checkpoint is kept; run momp reproduce again to continue)",
                              r.exit_code());
}

void divide_widths(ConfigNode& root, const ConfigNode& node, const std::string& where, size_t divisor) {
  for (const std::string& key : node.keys()) {
    const ConfigNode child = node.child(key);
    const std::string path = where + "." + key;
    if (child.is_map()) {
      divide_widths(root, child, path, divisor);
    } else if (key == "hidden_size" || key == "ff_size" || key == "embedding_dim") {
      const size_t width = node.require_size(key);
      if (width % divisor != 0)
        node.fail(key, "the scale divides every width by " + std::to_string(divisor) +
                           ", which does not divide " + std::to_string(width));
      root.apply_override(path + "=" + std::to_string(width / divisor));
    }
  }
}

/// The row or evaluator config `stem` with the scale's recipe applied: the corpus, the
/// overrides, the widths (rows only: width_divisor > 1), the seed and the run directory.
ConfigNode scaled_config(const std::string& path, const std::vector<std::string>& overrides,
                         const std::string& corpus_dir, const std::string& run_dir, int seed,
                         size_t width_divisor = 1) {
  ConfigNode root = ConfigNode::load_file(path);
  if (width_divisor > 1) divide_model_widths(root, width_divisor);
  if (!corpus_dir.empty())
    for (const char* split : synth::kSplits)
      root.apply_override(std::string("data.") + split + "=" + (fs::path(corpus_dir) / split).string());
  for (const std::string& o : overrides) root.apply_override(o);
  if (seed > 0) {
    const long long base = root.section("training").get_integer("random_seed", 27, 0, 1LL << 40);
    root.apply_override("training.random_seed=" + std::to_string(base + 1000LL * seed));
  }
  root.apply_override("training.model_dir=" + run_dir);
  return root;
}

/// Writes the evaluator trained in `run_dir` as `package`: what load_trained_translator reads
/// (config.yaml, the vocabularies) and best.ckpt with the model tensors only (the Adam moments
/// are two thirds of a checkpoint and no reader of the package needs them). One-shot: the
/// package appears whole or not at all.
void export_evaluator(const std::string& run_dir, const std::string& package) {
  OneShotOutputDir out(package, true, "evaluator");
  for (const char* name : {"config.yaml", "src_vocab.txt", "gloss_vocab.txt"})
    fs::copy_file(fs::path(run_dir) / name, out.path(name));
  const SafetensorsFile best((fs::path(run_dir) / "best.ckpt").string());
  std::vector<NamedTensor> tensors;
  for (const std::string& name : best.names())
    if (name.rfind("model.", 0) == 0) tensors.push_back({name, best.shape(name), best.read(name)});
  write_safetensors(out.path("best.ckpt"), tensors, best.metadata());
  out.commit();
}

}  // namespace

void divide_model_widths(ConfigNode& root, size_t divisor) {
  MOMP_CHECK(divisor >= 1, "divide_model_widths: divisor 0");
  if (divisor > 1) divide_widths(root, root.section("model"), "model", divisor);
}

std::string file_hash(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot read it (a momp reproduce config)");
  std::stringstream bytes;
  bytes << in.rdbuf();
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", (unsigned long long)fnv1a(bytes.str()));
  return hex;
}

std::string weights_hash(const std::string& checkpoint) {
  const SafetensorsFile file(checkpoint);
  std::string bytes;
  for (const std::string& name : file.names()) {
    if (name.rfind("model.", 0) != 0) continue;
    bytes += name;
    for (size_t d : file.shape(name)) bytes += ":" + std::to_string(d);
    const std::vector<float> values = file.read(name);
    bytes.append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float));
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", (unsigned long long)fnv1a(bytes));
  return hex;
}

std::string RunSpec::name() const {
  return std::string(deactivation ? "deactivation study of " : "") + config + " seed " +
         std::to_string(seed) + " on " + corpus;
}

Reproducer::Reproducer(Device& device, const ReproduceOptions& options)
    : device_(device), options_(options), recipe_(scale_recipe(options.scale)) {}

std::string Reproducer::config_path(const std::string& stem) const {
  return (fs::path(options_.configs_dir) / (stem + ".yaml")).string();
}

std::string Reproducer::corpus_config(const std::string& corpus) const {
  return config_path(corpus == kControlCorpus ? "synth_phoenix_unique" : "synth_phoenix");
}

std::vector<RunSpec> Reproducer::plan_runs(const std::vector<std::string>& table_ids) const {
  struct Entry {
    RunSpec run;
    int seeds;
  };
  std::vector<Entry> entries;
  auto add = [&](RunSpec run, int seeds) {
    for (const Entry& e : entries)
      if (e.run.config == run.config && e.run.corpus == run.corpus && e.run.deactivation == run.deactivation)
        return;
    entries.push_back({run, seeds});
  };
  for (const std::string& id : table_ids) {
    if (id == "deactivation") {
      add({kDeactivationRow, kCorpus, 0, true}, 1);
      continue;
    }
    const TableSpec& t = table(id);
    for (const TableRow& row : t.rows)
      if (!row.config.empty())
        add({row.config, kCorpus, 0, false}, row_seeds(row.config, recipe_, false, options_.seeds));
    if (t.control)
      for (const TableRow& row : t.rows)
        if (!row.config.empty() && on_synth_data(ConfigNode::load_file(config_path(row.config))))
          add({row.config, kControlCorpus, 0, false}, row_seeds(row.config, recipe_, true, options_.seeds));
  }
  std::vector<RunSpec> runs;
  int most = 0;
  for (const Entry& e : entries) most = std::max(most, e.seeds);
  for (int s = 0; s < most; ++s)
    for (const Entry& e : entries)
      if (s < e.seeds) {
        RunSpec r = e.run;
        r.seed = s;
        runs.push_back(r);
      }
  return runs;
}

json Reproducer::run_key(const RunSpec& run) const {
  json key = {{"scale", recipe_.name},
              {"recipe_version", recipe_.version},
              {"config", run.config},
              {"config_hash", file_hash(config_path(run.config))},
              {"evaluator_hash", file_hash(config_path(kEvaluatorConfig))},
              {"corpus", run.corpus},
              {"seed", run.seed}};
  if (on_synth_data(ConfigNode::load_file(config_path(run.config))))
    key["corpus_hash"] = file_hash(corpus_config(run.corpus));
  return key;
}

std::string Reproducer::result_path(const RunSpec& run) const {
  const std::string stem =
      std::string(run.deactivation ? "deactivation-" : "") + run.config + "-s" + std::to_string(run.seed);
  return (fs::path(options_.results_dir) / recipe_.name / run.corpus / (stem + ".json")).string();
}

std::optional<json> Reproducer::result(const RunSpec& run) const {
  const std::string path = result_path(run);
  std::ifstream in(path);
  if (!in) return std::nullopt;
  json j;
  try {
    in >> j;
  } catch (const json::exception& e) {
    throw Error(path + ": not a momp reproduce result (" + e.what() + "); remove it to run the row again");
  }
  if (!j.contains("key") || j["key"] != run_key(run)) return std::nullopt;
  return j;
}

std::string Reproducer::ensure_corpus(const std::string& corpus) {
  const std::string cfg_path = corpus_config(corpus);
  const std::string dir =
      (fs::path(options_.work_dir) / recipe_.name / "corpora" /
       (corpus + "-" + short_hash(file_hash(cfg_path)) + "-v" + std::to_string(recipe_.data_version)))
          .string();
  // A OneShotOutputDir appears whole or not at all, so its last file means it is complete.
  if (fs::exists(fs::path(dir) / "test.skels")) return dir;
  const auto t0 = std::chrono::steady_clock::now();
  const synth::SynthConfig cfg =
      synth::SynthConfig::from_node(ConfigNode::load_file(cfg_path).section("synth"));
  OneShotOutputDir out(dir, false, "synth");
  auto sentences = synth::source_sentences(cfg);
  // The lexicon comes from every sentence, so a subset renders each gloss as the whole corpus does.
  const synth::Lexicon lexicon = synth::make_lexicon(cfg, sentences);
  const auto signers = synth::make_signers(cfg.signers, cfg.seed);
  for (size_t s = 0; s < synth::kSplits.size(); ++s) {
    if (recipe_.sentences[s] > 0 && sentences[s].size() > recipe_.sentences[s])
      sentences[s].resize(recipe_.sentences[s]);
    write_pt_split(synth::render_split(cfg, synth::kSplits[s], sentences[s], lexicon, signers),
                   out.path(synth::kSplits[s]));
  }
  out.commit();
  std::fprintf(options_.log, "reproduce: rendered %s (%zu/%zu/%zu sentences) into %s in %.1f s\n",
               corpus.c_str(), sentences[0].size(), sentences[1].size(), sentences[2].size(), dir.c_str(),
               seconds_since(t0));
  return dir;
}

/// Results and runs of a user's own data (a row whose data: is not data/synth_phoenix/) go
/// under "own-data" instead of a corpus name.
std::string Reproducer::corpus_label(const std::string& corpus, const std::string& config) const {
  return on_synth_data(ConfigNode::load_file(config_path(config))) ? corpus : "own-data";
}

json Reproducer::evaluator_key(const std::string& corpus) const {
  const std::string path = config_path(kEvaluatorConfig);
  json key = {{"scale", recipe_.name},
              {"recipe_version", recipe_.data_version},  // the evaluator's own recipe
              {"evaluator_hash", file_hash(path)},
              {"corpus", corpus_label(corpus, kEvaluatorConfig)}};
  if (on_synth_data(ConfigNode::load_file(path))) key["corpus_hash"] = file_hash(corpus_config(corpus));
  return key;
}

std::string Reproducer::evaluator_result_path(const std::string& corpus) const {
  return (fs::path(options_.results_dir) / recipe_.name / corpus_label(corpus, kEvaluatorConfig) /
          "bt_eval.json")
      .string();
}

std::optional<json> Reproducer::evaluator_result(const std::string& corpus) const {
  std::ifstream in(evaluator_result_path(corpus));
  if (!in) return std::nullopt;
  const json j = json::parse(in, nullptr, false);
  if (j.is_discarded() || !j.contains("key") || j["key"] != evaluator_key(corpus)) return std::nullopt;
  return j;
}

std::string Reproducer::evaluator_package_dir(const std::string& corpus) const {
  return (fs::path(evaluator_result_path(corpus)).parent_path() / kEvaluatorConfig).string();
}

std::string Reproducer::ensure_evaluator(const std::string& corpus) {
  const std::string path = config_path(kEvaluatorConfig);
  const bool synth_data = on_synth_data(ConfigNode::load_file(path));
  const std::string label = corpus_label(corpus, kEvaluatorConfig);
  const std::string package = evaluator_package_dir(corpus);
  const std::string package_ckpt = (fs::path(package) / "best.ckpt").string();
  const std::optional<json> previous = evaluator_result(corpus);
  // The committed evaluator: every sitting, on every machine, scores with these weights.
  if (previous && previous->contains("weights") && fs::exists(package_ckpt)) {
    if (weights_hash(package_ckpt) != (*previous)["weights"].get<std::string>())
      throw Error(package_ckpt + ": its weights are not the ones " + evaluator_result_path(corpus) +
                  " records; remove both to train the evaluator again (and the rows it scored)");
    return package;
  }

  const std::string run_dir = (fs::path(options_.work_dir) / recipe_.name / label /
                               (std::string(kEvaluatorConfig) + "-" + short_hash(file_hash(path)) + "-v" +
                                std::to_string(recipe_.data_version)))
                                  .string();
  const std::string result_file = evaluator_result_path(corpus);
  const auto t0 = std::chrono::steady_clock::now();
  const ConfigNode root =
      scaled_config(path, recipe_.evaluator_overrides, synth_data ? ensure_corpus(corpus) : "", run_dir, 0);
  std::fprintf(options_.log, "reproduce: training the back-translation evaluator for %s (%s scale)\n",
               label.c_str(), recipe_.name.c_str());
  train(device_, root, run_dir, options_.log);
  const double train_seconds = seconds_since(t0);
  // Its reading of the ground truth: the ceiling each table prints, and the floor's test.
  TrainedTranslator bt = load_trained_translator(device_, run_dir);
  const DataConfig data = DataConfig::from_config(root);
  json out = {
      {"key", evaluator_key(corpus)},           {"checkpoint", fs::path(bt.checkpoint).filename().string()},
      {"weights", weights_hash(bt.checkpoint)}, {"commit", source_commit()},
      {"device", device_.info().summary()},     {"train_seconds", train_seconds}};
  for (const char* split_name : {"dev", "test"}) {
    const Split split = data.load(split_name);
    out[split_name] =
        score_against(bt.read(device_, sequence_pointers(split.sequences), data.skip_frames), split)
            .to_json();
  }
  out["seconds"] = seconds_since(t0);
  const double ceiling = out["dev"]["bleu4"].get<double>();
  std::fprintf(options_.log,
               "reproduce: evaluator %s reads the ground-truth dev poses at BLEU-4 %.2f (%.0f s)\n",
               run_dir.c_str(), ceiling, out["seconds"].get<double>());
  if (ceiling < recipe_.bleu4_floor)
    throw Error(run_dir + ": the back-translation evaluator reads the ground-truth dev poses at BLEU-4 " +
                std::to_string(ceiling) + ", below the " + recipe_.name + " scale's floor " +
                std::to_string(recipe_.bleu4_floor) + ": its scores would not support a table");
  // The package first: a result names weights only once they are in place beside it.
  fs::create_directories(fs::path(result_file).parent_path());
  export_evaluator(run_dir, package);
  write_file_atomic(result_file, out.dump(2) + "\n");
  std::fprintf(options_.log, "reproduce: evaluator %s written beside %s\n", package.c_str(),
               result_file.c_str());
  return package;
}

json Reproducer::ensure(const RunSpec& run) {
  if (auto existing = result(run)) return *existing;
  std::fprintf(options_.log, "reproduce: %s (%s scale)\n", run.name().c_str(), recipe_.name.c_str());
  const std::string path = config_path(run.config);
  const bool synth_data = on_synth_data(ConfigNode::load_file(path));
  if (!synth_data && run.corpus == kControlCorpus)
    throw Error(path + ": the control corpus replaces synth-phoenix, and this row trains on its own data");
  const std::string evaluator = ensure_evaluator(run.corpus);
  const std::string label = corpus_label(run.corpus, run.config);
  const std::string run_dir = (fs::path(options_.work_dir) / recipe_.name / label /
                               (run.config + "-" + short_hash(file_hash(path)) + "-v" +
                                std::to_string(recipe_.version) + "-s" + std::to_string(run.seed)))
                                  .string();
  const ConfigNode root =
      scaled_config(path, recipe_.row_overrides, synth_data ? ensure_corpus(run.corpus) : "", run_dir,
                    run.seed, recipe_.width_divisor);
  // The row's own time: the corpus and the evaluator it may have built first keep theirs.
  const auto t0 = std::chrono::steady_clock::now();
  train(device_, root, run_dir, options_.log);
  const double train_seconds = seconds_since(t0);

  const auto t1 = std::chrono::steady_clock::now();
  TrainedModel m = load_trained_model(device_, root);
  TrainedTranslator bt = load_trained_translator(device_, evaluator);
  const DataConfig data = DataConfig::from_config(root);
  const MixtureRun mixture_run = m.built.model->default_run();
  const bool mixture =
      root.section("model").child("pose_head").get<std::string>("type", "") == "motion_primitives";
  json out = {{"key", run_key(run)},
              {"step", m.state.value("step", 0)},
              {"checkpoint", fs::path(m.checkpoint).filename().string()},
              {"evaluator", fs::path(bt.run_dir).filename().string()},
              {"evaluator_weights", weights_hash(bt.checkpoint)},
              {"commit", source_commit()},
              {"device", device_.info().summary()}};
  const Split dev = data.load("dev");
  const EncodedSplit dev_enc = encode_split(dev, m.vocabs, data.src);
  PoseEvalOptions gt;
  gt.timing = Timing::gt;
  if (run.deactivation) {
    if (!mixture) throw Error(path + ": the deactivation study needs a mixture of motion primitives");
    ExpertAnalysisOptions eo;
    eo.eval = gt;
    eo.scorer = [&](const std::vector<Sequence>& produced) {
      const BackTranslationScores s =
          score_against(bt.read(device_, sequence_pointers(produced), data.skip_frames), dev);
      return std::map<std::string, double>{{"bleu4", s.bleu[3]}, {"rouge_l", s.rouge_l}};
    };
    const ExpertAnalysis analysis = analyse_experts(device_, *m.built.model, mixture_run, dev_enc, eo);
    out["deactivation"] = to_json(analysis)["deactivation"];
    out["split"] = "dev";
  } else {
    PoseTestOptions po;
    po.max_train_frames = m.max_train_frames;
    po.bt = &bt;
    po.ceiling = false;  // the evaluator's own result holds it
    po.log = options_.log;
    out["scores"] = test_pose_model(device_, *m.built.model, mixture_run, m.vocabs, data, po);
    if (mixture) {
      const AlphaFrames frames = record_alpha(device_, *m.built.model, mixture_run, dev_enc, gt);
      const ExpertUsage usage = expert_usage(frames);
      json experts = {{"split", "dev"},
                      {"experts", frames.experts},
                      {"argmax_entropy_normalised", usage.argmax_entropy_normalised},
                      {"max_alpha_mean", usage.max_alpha_mean},
                      {"argmax_share", usage.argmax_share}};
      if (!frames.primitive.empty()) {
        const PrimitiveAgreement a = primitive_agreement(frames, 1);
        experts["nmi"] = a.actual.nmi;
        experts["nmi_shuffled"] = a.shuffled.nmi;
        experts["purity"] = a.actual.purity;
      }
      out["experts"] = experts;
    }
  }
  out["train_seconds"] = train_seconds;
  out["score_seconds"] = seconds_since(t1);
  const std::string file = result_path(run);
  fs::create_directories(fs::path(file).parent_path());
  write_file_atomic(file, out.dump(2) + "\n");
  std::fprintf(options_.log, "reproduce: %s done in %.0f s (training %.0f s, scoring %.0f s) -> %s\n",
               run.name().c_str(), seconds_since(t0), train_seconds, out["score_seconds"].get<double>(),
               file.c_str());
  return out;
}

}  // namespace momp::reproduce
