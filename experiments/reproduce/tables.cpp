#include "experiments/reproduce/tables.hpp"

#include <algorithm>

#include "core/error.hpp"

namespace momp::reproduce {
namespace {

/// BLEU-4 and ROUGE-L only (Tables 1-3).
PaperScores b4_rouge(double bleu4, double rouge_l) {
  PaperScores p;
  p.bleu[3] = bleu4;
  p.rouge_l = rouge_l;
  return p;
}

/// The paper's column order in Tables 4 and 5: BLEU-4, 3, 2, 1, ROUGE-L.
PaperScores all_bleu(double b4, double b3, double b2, double b1, double rouge_l) {
  PaperScores p;
  p.bleu = {b1, b2, b3, b4};
  p.rouge_l = rouge_l;
  return p;
}

std::vector<TableSpec> make_tables() {
  std::vector<TableSpec> t(5);
  t[0].id = "table1";
  t[0].title = "Table 1: number of motion primitives K (gloss to pose)";
  t[0].reference_row = "momp_g2p";
  t[0].rows = {{"K = 6", "momp_g2p_k6", b4_rouge(12.67, 35.17), b4_rouge(12.38, 35.29)},
               {"K = 7", "momp_g2p_k7", b4_rouge(12.57, 35.90), b4_rouge(12.15, 35.37)},
               {"K = 8", "momp_g2p", b4_rouge(13.32, 37.58), b4_rouge(12.67, 35.61)},
               {"K = 9", "momp_g2p_k9", b4_rouge(12.55, 36.14), b4_rouge(12.31, 34.93)},
               {"K = 10", "momp_g2p_k10", b4_rouge(12.53, 35.90), b4_rouge(11.99, 34.62)}};

  t[1].id = "table2";
  t[1].title = "Table 2: ablations (gloss to pose, K = 8)";
  t[1].main_rows = true;
  t[1].control = true;
  t[1].reference_row = "momp_g2p";
  t[1].rows = {{"MOMP", "momp_g2p", b4_rouge(13.32, 37.58), b4_rouge(12.67, 35.61)},
               {"- Rand", "momp_g2p_no_rand", b4_rouge(12.14, 35.67), b4_rouge(11.93, 35.45)},
               {"- BCD (joint)", "momp_g2p_joint", b4_rouge(10.85, 33.64), b4_rouge(10.40, 32.11)},
               {"+ EM", "momp_g2p_em", b4_rouge(11.84, 35.16), b4_rouge(11.63, 34.71)},
               {"- L_B", "momp_g2p_no_lb", b4_rouge(12.20, 35.43), b4_rouge(11.72, 34.60)},
               {"- L_V", "momp_g2p_no_lv", b4_rouge(11.88, 35.47), b4_rouge(11.45, 34.45)}};

  t[2].id = "table3";
  t[2].title = "Table 3: translation loss weight lambda_T (text to pose, K = 8, lambda_A = 1)";
  t[2].reference_row = "momp_t2p_lt2";
  t[2].rows = {{"lambda_T = 0", "momp_t2p_lt0", b4_rouge(12.74, 36.17), b4_rouge(12.16, 35.53)},
               {"lambda_T = 1", "momp_t2p_lt1", b4_rouge(13.72, 37.63), b4_rouge(13.18, 36.84)},
               {"lambda_T = 2", "momp_t2p_lt2", b4_rouge(14.03, 37.76), b4_rouge(13.30, 36.77)},
               {"lambda_T = 5", "momp_t2p_lt5", b4_rouge(13.69, 37.67), b4_rouge(13.12, 37.10)},
               {"lambda_T = 10", "momp_t2p_lt10", b4_rouge(13.51, 36.99), b4_rouge(12.83, 36.53)}};

  t[3].id = "table4";
  t[3].title = "Table 4: gloss to pose against the baselines";
  t[3].main_rows = true;
  t[3].control = true;
  t[3].all_bleu = true;
  t[3].reference_row = "momp_g2p";
  t[3].rows = {{"Progressive Transformers", "pt_g2p", all_bleu(11.93, 15.08, 20.50, 32.40, 34.01),
                all_bleu(10.43, 13.51, 19.19, 31.80, 32.02)},
               {"Adversarial Training", "", all_bleu(13.16, 16.52, 22.42, 34.09, 36.75),
                all_bleu(12.16, 15.31, 20.95, 32.41, 34.19)},
               {"Mixture Density Networks", "pt_mdn_g2p", all_bleu(13.14, 16.77, 22.59, 33.84, 39.06),
                all_bleu(11.94, 15.22, 21.19, 33.66, 35.19)},
               {"MOMP", "momp_g2p", all_bleu(13.32, 16.71, 22.67, 34.21, 37.58),
                all_bleu(12.67, 16.03, 22.02, 33.95, 35.61)}};

  t[4].id = "table5";
  t[4].title = "Table 5: text to pose against the baselines";
  t[4].main_rows = true;
  t[4].all_bleu = true;
  t[4].reference_row = "momp_t2p_lt2";
  t[4].rows = {{"Progressive Transformers", "pt_t2p", all_bleu(11.82, 14.80, 19.97, 31.41, 33.18),
                all_bleu(10.51, 13.54, 19.04, 31.36, 32.46)},
               {"Adversarial Training", "", all_bleu(12.65, 15.61, 20.58, 31.84, 33.68),
                all_bleu(10.81, 13.72, 18.99, 30.93, 32.74)},
               {"Mixture Density Networks", "pt_mdn_t2p", all_bleu(11.54, 14.48, 19.63, 30.94, 33.40),
                all_bleu(11.68, 14.55, 19.70, 31.56, 33.19)},
               {"MOMP", "momp_t2p_lt2", all_bleu(14.03, 17.50, 23.49, 35.23, 37.76),
                all_bleu(13.30, 16.86, 23.27, 35.89, 36.77)}};
  return t;
}

std::vector<ScaleRecipe> make_recipes() {
  std::vector<ScaleRecipe> r(3);
  r[0].name = "tiny";
  r[0].version = 1;
  r[0].sentences = {160, 16, 16};
  r[0].row_overrides = {
      "data.skip_frames=2",          "training.max_steps=24",           "training.batch_size=8",
      "training.validation_freq=24", "training.validation_sentences=8", "training.logging_freq=8"};
  r[0].evaluator_overrides = {"data.skip_frames=2", "training.max_steps=40", "training.batch_size=8",
                              "training.validation_freq=40", "training.logging_freq=20"};
  r[0].main_seeds = 1;
  r[0].sweep_seeds = 1;
  r[0].bleu4_floor = 0;  // a smoke test: its evaluator reads nothing yet
  r[0].summary = "CI smoke test: 160/16/16 sentences, 24 steps at batch 8, an evaluator of 40 steps";

  r[1].name = "small";
  // Version 2: version 1 (the rows' own widths, 500 steps, 3 seeds for Tables 2, 4, 5) read
  // back at BLEU-4 0.00; a pilot with halved widths read 1.55 at 2000 steps and 2.72 at 3000
  // (docs/reproduce.md, Scales). 3000 steps fit the 8 hours with one seed per row.
  r[1].version = 2;
  r[1].data_version = 1;
  r[1].width_divisor = 2;
  r[1].sentences = {0, 200, 200};
  r[1].row_overrides = {"data.skip_frames=2",
                        "training.max_steps=3000",
                        "training.batch_size=32",
                        "training.validation_freq=1000",
                        "training.validation_sentences=32",
                        "training.logging_freq=250"};
  r[1].evaluator_overrides = {"data.skip_frames=2", "training.max_steps=4000", "training.batch_size=32",
                              "training.validation_freq=1000", "training.logging_freq=500"};
  r[1].main_seeds = 1;
  r[1].sweep_seeds = 1;
  r[1].bleu4_floor = 10;
  r[1].summary =
      "all 7096 training sentences, the first 200 of dev and of test, skip_frames 2, every model width "
      "halved, 3000 steps at batch 32, one seed, an evaluator of 4000 steps";

  r[2].name = "full";
  r[2].version = 1;
  r[2].sentences = {0, 0, 0};
  r[2].main_seeds = 3;
  r[2].sweep_seeds = 1;
  r[2].bleu4_floor = 10;
  r[2].summary = "the rows' own settings (the paper's) on whole splits";
  return r;
}

}  // namespace

const std::vector<TableSpec>& tables() {
  static const std::vector<TableSpec> t = make_tables();
  return t;
}

const TableSpec& table(const std::string& id) {
  std::string ids;
  for (const auto& t : tables()) {
    if (t.id == id) return t;
    ids += " " + t.id;
  }
  throw Error("unknown table '" + id + "' (tables:" + ids + ")");
}

const ScaleRecipe& scale_recipe(const std::string& name) {
  static const std::vector<ScaleRecipe> recipes = make_recipes();
  for (const auto& r : recipes)
    if (r.name == name) return r;
  throw Error("unknown scale '" + name + "' (scales: tiny, small, full)");
}

int row_seeds(const std::string& config, const ScaleRecipe& recipe, bool control, int override_seeds) {
  if (override_seeds > 0) return override_seeds;
  if (control) return recipe.sweep_seeds;
  int seeds = 0;
  for (const auto& t : tables())
    for (const auto& row : t.rows)
      if (row.config == config) seeds = std::max(seeds, t.main_rows ? recipe.main_seeds : recipe.sweep_seeds);
  if (config == kDeactivationRow) seeds = std::max(seeds, 1);
  return std::max(seeds, 1);
}

}  // namespace momp::reproduce
