// Training and scoring the runs behind the tables (docs/reproduce.md). A run is (row config,
// corpus, seed) under a scale. It is keyed by the hashes of the files that define it (the
// row's config, the evaluator's, the corpus's synth: section) and the scale's recipe version,
// never by resolved defaults. A finished run leaves one small JSON under
// <results>/<scale>/<corpus>/<row>-s<seed>.json; a run whose result exists with the same key
// is not trained again, so a table can be completed over several sittings and machines.
#pragma once
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/config.hpp"
#include "core/device.hpp"
#include "core/error.hpp"
#include "experiments/reproduce/tables.hpp"

namespace momp::reproduce {

/// The synthetic corpora a table is trained on: synth-phoenix, and the control corpus
/// synth-phoenix-unique (every gloss its own primitives) for Tables 2 and 4.
constexpr const char* kCorpus = "synth-phoenix";
constexpr const char* kControlCorpus = "synth-phoenix-unique";

/// A run's training was stopped by SIGINT or SIGTERM: its checkpoint is kept and the next
/// `momp reproduce` continues it. exit_code is the trainer's (128 + the signal).
class TrainingInterrupted : public Error {
 public:
  TrainingInterrupted(const std::string& what, int exit_code) : Error(what), exit_code(exit_code) {}
  int exit_code;
};

struct ReproduceOptions {
  std::string scale = "small";
  int seeds = 0;                               ///< > 0: this many seeds for every row
  std::string results_dir = "results";         ///< committed: one JSON per finished run
  std::string work_dir = "runs/reproduce";     ///< corpora and run directories (not committed)
  std::string configs_dir = "configs/tables";  ///< the row, evaluator and corpus configs
  std::FILE* log = stdout;
};

/// FNV-1a 64 of a file's bytes, 16 hex digits: the key of what the file defines. An Error
/// naming the file when it cannot be read.
std::string file_hash(const std::string& path);

/// FNV-1a 64 over a checkpoint's model tensors (names, shapes, values; not the Adam moments or
/// the metadata), 16 hex digits: the identity of an evaluator's weights.
std::string weights_hash(const std::string& checkpoint);

/// Divides every hidden_size, ff_size and embedding_dim under the model: section of `root` by
/// `divisor` (a scale's width_divisor); a width it does not divide is a ConfigError naming the
/// file, line and key.
void divide_model_widths(ConfigNode& root, size_t divisor);

/// One run of a table.
struct RunSpec {
  std::string config;         ///< row file stem under configs/tables/
  std::string corpus;         ///< kCorpus or kControlCorpus
  int seed = 0;               ///< 0 keeps the row's training.random_seed; s adds 1000 s
  bool deactivation = false;  ///< the deactivation study instead of the table scores
  std::string name() const;   ///< "momp_g2p seed 0 on synth-phoenix"
};

class Reproducer {
 public:
  Reproducer(Device& device, const ReproduceOptions& options);

  const ScaleRecipe& recipe() const { return recipe_; }
  const ReproduceOptions& options() const { return options_; }

  /// The runs of `table_ids` (table1..table5, deactivation) in training order: seed 0 of
  /// every row of every table first, then the further seeds, so an interrupted sitting leaves
  /// whole tables at one seed rather than one table at three. Control-corpus runs only for
  /// rows on the synthetic corpus.
  std::vector<RunSpec> plan_runs(const std::vector<std::string>& table_ids) const;

  /// The key a run's result must carry to count: hashes and recipe version.
  nlohmann::json run_key(const RunSpec& run) const;
  /// <results>/<scale>/<corpus>/<config>-s<seed>.json (deactivation-<config>-s<seed>.json).
  std::string result_path(const RunSpec& run) const;
  /// The run's result when it exists and its key matches run_key(); nullopt otherwise.
  std::optional<nlohmann::json> result(const RunSpec& run) const;

  /// The evaluator's result for `corpus` (its ground-truth scores, the tables' ceiling) when it
  /// exists with the current key; nullopt otherwise.
  std::optional<nlohmann::json> evaluator_result(const std::string& corpus) const;

  /// Trains and scores `run` unless its result exists; returns the result. Prints the run's
  /// wall time (kept in the result file, out of the tables).
  nlohmann::json ensure(const RunSpec& run);

  /// The evaluator's directory: the committed package evaluator_package_dir() when the result
  /// beside it records its weights (checked: an Error when they differ), else the evaluator is
  /// trained (or continued) under the work directory, scored on the ground truth, and written
  /// there with its result. Committed, it scores every later row on any machine with the same
  /// weights, and no later sitting retrains it.
  std::string ensure_evaluator(const std::string& corpus);
  nlohmann::json evaluator_key(const std::string& corpus) const;
  /// <results>/<scale>/<corpus>/bt_eval.json
  std::string evaluator_result_path(const std::string& corpus) const;
  /// <results>/<scale>/<corpus>/bt_eval/: config.yaml, the vocabularies and best.ckpt (the
  /// model tensors only), what load_trained_translator reads.
  std::string evaluator_package_dir(const std::string& corpus) const;

 private:
  std::string ensure_corpus(const std::string& corpus);  ///< the directory holding train/dev/test.*
  std::string config_path(const std::string& stem) const;
  std::string corpus_config(const std::string& corpus) const;
  std::string corpus_label(const std::string& corpus, const std::string& config) const;

  Device& device_;
  ReproduceOptions options_;
  const ScaleRecipe& recipe_;
};

}  // namespace momp::reproduce
