// What `momp reproduce` reproduces (docs/reproduce.md): the MOMP paper's Tables 1-5 and the
// expert-deactivation study, each row a config file under configs/tables/, the paper's numbers
// beside them, and the scale recipes (tiny, small, full) that every row is trained under.
#pragma once
#include <array>
#include <string>
#include <vector>

namespace momp::reproduce {

/// The paper's back-translation scores of one row on one split: BLEU-1..4 and ROUGE-L (x 100);
/// a negative value where the paper gives none (Tables 1-3 print only BLEU-4 and ROUGE-L).
struct PaperScores {
  std::array<double, 4> bleu{-1, -1, -1, -1};
  double rouge_l = -1;
};

struct TableRow {
  std::string label;   ///< as the paper names it: "K = 6", "- Rand", "Progressive Transformers"
  std::string config;  ///< row file stem under configs/tables/; "" for a row quoted from the paper
  PaperScores paper_dev, paper_test;
};

struct TableSpec {
  std::string id;     ///< table1 .. table5
  std::string title;  ///< "Table 1: number of motion primitives K (gloss to pose)"
  std::vector<TableRow> rows;
  bool main_rows = false;  ///< the rows get the recipe's main seed count (Tables 2, 4, 5), else the sweep's
  bool control = false;    ///< also trained on the control corpus synth-phoenix-unique (Tables 2, 4)
  bool all_bleu = false;   ///< BLEU-1..4 columns (Tables 4, 5), else BLEU-4 and ROUGE-L only
  std::string reference_row;  ///< the config the claim compares against (the full MOMP row)
};

/// Tables 1-5 in order.
const std::vector<TableSpec>& tables();
/// One of tables() by id; an Error listing the ids otherwise.
const TableSpec& table(const std::string& id);

/// The deactivation study: each expert of this row's model masked in turn (T2P dev, as the
/// paper's text is read in docs/reproduce.md); the paper's mean drop is 0.83 BLEU-4.
constexpr const char* kDeactivationRow = "momp_t2p_lt2";
constexpr double kPaperDeactivationDrop = 0.83;

/// The back-translation evaluator's config under configs/tables/.
constexpr const char* kEvaluatorConfig = "bt_eval";

/// A scale: a fixed recipe applied on top of every row's own config. Bump `version` whenever
/// anything here changes, which invalidates that scale's results on purpose.
struct ScaleRecipe {
  std::string name;  ///< tiny | small | full
  /// The rows' recipe version: row results are keyed by it, so bumping it retrains every row.
  int version = 1;
  /// The version of the corpus subset and the evaluator's recipe (sentences,
  /// evaluator_overrides): the corpus and the evaluator are keyed by it, so a change to the
  /// rows' recipe alone keeps the committed evaluator.
  int data_version = 1;
  /// Every hidden_size, ff_size and embedding_dim in a row's model: is divided by this (rows
  /// only, not the evaluator).
  size_t width_divisor = 1;
  /// Sentences of each synthetic split (train, dev, test); 0 = the whole split.
  std::array<size_t, 3> sentences{0, 0, 0};
  std::vector<std::string> row_overrides;        ///< `--set` assignments for every pose row
  std::vector<std::string> evaluator_overrides;  ///< and for the evaluator
  int main_seeds = 1;                            ///< seeds of the rows of Tables 2, 4, 5
  int sweep_seeds = 1;                           ///< seeds of Tables 1 and 3 and the control columns
  double bleu4_floor = 10;  ///< the evaluator's dev ceiling below which a scale's results are refused
  std::string summary;      ///< one line for the tables' headers
};

/// The recipe of `name`; an Error listing the scales otherwise.
const ScaleRecipe& scale_recipe(const std::string& name);

/// The seeds a row gets under `recipe`: the largest count of any table holding it (the
/// control corpus: the sweep count). `override_seeds` > 0 replaces both counts.
int row_seeds(const std::string& config, const ScaleRecipe& recipe, bool control, int override_seeds = 0);

}  // namespace momp::reproduce
