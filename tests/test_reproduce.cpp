// momp reproduce (docs/reproduce.md): which runs a table plans, when a result counts, the
// Markdown drawn from results, the README's markers and the signatures' config hashes. The
// end-to-end run (`reproduce table2 --scale tiny`, twice, byte-identical tables) is in .ci/run.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/atomic_output.hpp"
#include "core/checkpoint.hpp"
#include "core/error.hpp"
#include "core/source_dir.hpp"
#include "experiments/reproduce/report.hpp"
#include "experiments/reproduce/runner.hpp"
#include "tests/test_device.hpp"
#include "tests/train_fixtures.hpp"

using namespace momp;
using namespace momp::reproduce;
using momp::test::TempDir;
using momp::test::test_device;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

const std::string kTableConfigs = std::string(source_dir()) + "/configs/tables";

/// A copy of configs/tables/ to change bytes in.
std::string copy_table_configs(const TempDir& dir) {
  const std::string to = dir / "tables";
  fs::copy(kTableConfigs, to);
  return to;
}

/// A result of `run` as `ensure` writes it, with made-up scores (the report's input).
json made_up_result(const Reproducer& rep, const RunSpec& run, double dev_bleu4) {
  json r = {{"key", rep.run_key(run)}, {"commit", "c0ffee"}, {"device", "dev-x | PoCL"}};
  for (const char* split : {"dev", "test"})
    for (const char* timing : {"gt", "free"})
      r["scores"][split][timing] = {
          {"dtw", 1.5},
          {"bt",
           {{"bleu1", 30.0}, {"bleu2", 20.0}, {"bleu3", 15.0}, {"bleu4", dev_bleu4}, {"rouge_l", 33.0}}}};
  r["experts"] = {
      {"argmax_entropy_normalised", 0.9}, {"max_alpha_mean", 0.7}, {"nmi", 0.4}, {"nmi_shuffled", 0.01}};
  return r;
}

ReproduceOptions options(const TempDir& dir, const std::string& scale, const std::string& configs_dir) {
  ReproduceOptions o;
  o.scale = scale;
  o.results_dir = dir / "results";
  o.configs_dir = configs_dir;
  return o;
}

void put(const Reproducer& rep, const RunSpec& run, const json& result) {
  fs::create_directories(fs::path(rep.result_path(run)).parent_path());
  write_file_atomic(rep.result_path(run), result.dump());
}

}  // namespace

TEST_CASE("reproduce: table2 at full scale plans 3 seeds per row and the control corpus once, seed 0 first",
          "[reproduce]") {
  TempDir dir("reproduce-plan");
  ReproduceOptions o = options(dir, "full", kTableConfigs);
  Reproducer rep(test_device(), o);
  const std::vector<RunSpec> runs = rep.plan_runs({"table2"});
  REQUIRE(runs.size() == 6 * 3 + 6);
  size_t control = 0;
  for (size_t i = 0; i < runs.size(); ++i) {
    control += runs[i].corpus == kControlCorpus;
    if (i > 0) CHECK(runs[i].seed >= runs[i - 1].seed);  // seed-major
  }
  CHECK(control == 6);
  CHECK(runs.front().config == "momp_g2p");
  // A row shared between tables is planned once, with the larger seed count: Table 1's K = 8
  // is Table 2's MOMP.
  const std::vector<RunSpec> t12 = rep.plan_runs({"table1", "table2"});
  CHECK(t12.size() == 4 + 6 * 3 + 6);
  // --seeds replaces both counts.
  o.seeds = 2;
  CHECK(Reproducer(test_device(), o).plan_runs({"table1"}).size() == 5 * 2);
  CHECK_THROWS_WITH(rep.plan_runs({"table9"}), Catch::Contains("unknown table 'table9'"));
}

TEST_CASE("reproduce: the small scale plans one seed a row and halves every model width", "[reproduce]") {
  TempDir dir("reproduce-small");
  ReproduceOptions o = options(dir, "small", kTableConfigs);
  CHECK(Reproducer(test_device(), o).plan_runs({"table2"}).size() == 6 + 6);
  ConfigNode pt = ConfigNode::load_file(kTableConfigs + "/pt_g2p.yaml");
  divide_model_widths(pt, scale_recipe("small").width_divisor);
  CHECK(pt.section("model").section("encoder").require_size("hidden_size") == 256);
  CHECK(pt.section("model").section("decoder").require_size("ff_size") == 1024);
  CHECK(pt.section("model").section("decoder").section("embeddings").require_size("embedding_dim") == 256);
  ConfigNode momp = ConfigNode::load_file(kTableConfigs + "/momp_g2p.yaml");
  divide_model_widths(momp, 2);
  CHECK(momp.section("model").section("pose_head").section("expert").require_size("hidden_size") == 64);
  CHECK(momp.section("model").section("pose_head").section("gating").require_size("ff_size") == 256);
  CHECK(momp.section("model").section("pose_head").require_size("num_experts") == 8);  // not a width
  CHECK(momp.section("training").require_size("batch_size") == 32);
  // A divisor that does not divide a width names the file and the key.
  ConfigNode odd = ConfigNode::load_file(kTableConfigs + "/pt_g2p.yaml");
  CHECK_THROWS_WITH(divide_model_widths(odd, 3), Catch::Contains("pt_g2p.yaml") &&
                                                     Catch::Contains("model.encoder.hidden_size") &&
                                                     Catch::Contains("does not divide 512"));
}

TEST_CASE(
    "reproduce: a result counts only while the row, evaluator and corpus files and the recipe are as it "
    "was made",
    "[reproduce]") {
  TempDir dir("reproduce-key");
  ReproduceOptions o = options(dir, "tiny", copy_table_configs(dir));
  Reproducer rep(test_device(), o);
  const RunSpec run{"momp_g2p_k6", kCorpus, 0, false};
  CHECK_FALSE(rep.result(run));
  put(rep, run, made_up_result(rep, run, 1.0));
  REQUIRE(rep.result(run));
  // Adding a comment changes the bytes, so the result no longer counts (on purpose).
  for (const char* file : {"momp_g2p_k6", "bt_eval", "synth_phoenix"}) {
    const std::string path = o.configs_dir + "/" + file + ".yaml";
    const std::string before = read_text(path);
    write_file_atomic(path, before + "# changed\n");
    CHECK_FALSE(rep.result(run));
    write_file_atomic(path, before);
    CHECK(rep.result(run));
  }
  // Another row's bytes do not matter; the control corpus's do not matter to synth-phoenix.
  write_file_atomic(o.configs_dir + "/momp_g2p_k7.yaml", "# changed\n");
  write_file_atomic(o.configs_dir + "/synth_phoenix_unique.yaml", "# changed\n");
  CHECK(rep.result(run));
  // Another scale (another recipe version) has its own results.
  o.scale = "small";
  CHECK_FALSE(Reproducer(test_device(), o).result(run));
  // A damaged result is an error naming the file, not a silent retrain.
  write_file_atomic(rep.result_path(run), "{not json");
  CHECK_THROWS_WITH(rep.result(run), Catch::Contains(rep.result_path(run)));
}

TEST_CASE(
    "reproduce: a table shows mean and sd over seeds, the paper beneath, missing runs, the claim only when "
    "complete",
    "[reproduce]") {
  TempDir dir("reproduce-table");
  ReproduceOptions o = options(dir, "full", kTableConfigs);
  Reproducer rep(test_device(), o);
  // Table 1 at full scale: K = 8 has 3 seeds (it is Table 2's MOMP), the other K one.
  put(rep, {"momp_g2p", kCorpus, 0, false}, made_up_result(rep, {"momp_g2p", kCorpus, 0, false}, 10.0));
  put(rep, {"momp_g2p", kCorpus, 1, false}, made_up_result(rep, {"momp_g2p", kCorpus, 1, false}, 12.0));
  std::string md = table_markdown(rep, "table1");
  CHECK_THAT(md, Catch::Contains("| K = 8 | ours | 2/3 | 11.00 ± 1.41 |"));
  CHECK_THAT(md, Catch::Contains("| K = 6 | ours | 0/1 | not run |"));
  CHECK_THAT(md, Catch::Contains("|  | paper |  | 12.67 | 35.17 | 12.38 | 35.29 |"));
  CHECK_THAT(md, Catch::Contains("Claim not judged yet"));
  CHECK_THAT(md, Catch::Contains("2 of 7 runs"));
  CHECK_THAT(md, Catch::Contains("commits: c0ffee; devices: dev-x;"));
  put(rep, {"momp_g2p", kCorpus, 2, false}, made_up_result(rep, {"momp_g2p", kCorpus, 2, false}, 11.0));
  const double others[] = {9.0, 12.5, 10.0, 8.0};
  const char* rows[] = {"momp_g2p_k6", "momp_g2p_k7", "momp_g2p_k9", "momp_g2p_k10"};
  for (int i = 0; i < 4; ++i)
    put(rep, {rows[i], kCorpus, 0, false}, made_up_result(rep, {rows[i], kCorpus, 0, false}, others[i]));
  md = table_markdown(rep, "table1");
  CHECK_THAT(md, Catch::Contains("| K = 8 | ours | 3/3 | 11.00 ± 1.00 |"));
  CHECK_THAT(md, Catch::Contains("best dev BLEU-4 is at K = 7 (12.50; K = 8: 11.00), which contradicts"));
  // The same results give the same bytes.
  CHECK(table_markdown(rep, "table1") == md);
  // Every config hash of the signature is the file's.
  const auto hashes = signature_hashes(md);
  REQUIRE(hashes.size() == 5 + 2);  // the rows, the evaluator, the corpus
  for (const auto& [stem, hash] : hashes)
    CHECK(file_hash(o.configs_dir + "/" + stem + ".yaml").substr(0, 12) == hash);
}

// The deactivation sentence judges the paper's two readings apart: a mean drop, and a drop
// from every primitive (each beyond 0.10 BLEU-4, as one seed has no spread to test against).
TEST_CASE("reproduce: the deactivation study says whether the mean drops and whether every primitive counts",
          "[reproduce]") {
  TempDir dir("reproduce-deactivation");
  Reproducer rep(test_device(), options(dir, "small", kTableConfigs));
  const RunSpec run{kDeactivationRow, kCorpus, 0, true};
  CHECK_THAT(table_markdown(rep, "deactivation"), Catch::Contains("Not run yet."));
  auto with_changes = [&](const std::vector<double>& changes) {
    json r = made_up_result(rep, run, 5.0);
    json& d = r["deactivation"];
    d["scores"] = {{"bleu4", 5.0}, {"rouge_l", 20.0}};
    d["dtw"] = 9.0;
    double sum = 0;
    for (size_t e = 0; e < changes.size(); ++e) {
      d["experts"].push_back({{"expert", (int)e},
                              {"scores", {{"bleu4", 5.0 + changes[e]}, {"rouge_l", 20.0}}},
                              {"score_changes", {{"bleu4", changes[e]}}},
                              {"dtw", 9.1},
                              {"dtw_change", 0.1}});
      sum += changes[e];
    }
    d["mean_score_changes"] = {{"bleu4", sum / (double)changes.size()}};
    put(rep, run, r);
    return table_markdown(rep, "deactivation");
  };
  std::string md = with_changes({-0.5, -0.3, -1.2});
  CHECK_THAT(md, Catch::Contains("| 2 | 3.80 | -1.20 |"));
  CHECK_THAT(md, Catch::Contains("the mean change is -0.67, which supports a mean drop"));
  CHECK_THAT(md, Catch::Contains("Of the 3 removals, 3 lower BLEU-4 by more than 0.10, 0 raise it"));
  CHECK_THAT(md, Catch::Contains("expert 2's -1.20 is 60% of all the drops"));
  CHECK_THAT(md, Catch::Contains("That supports the claim that every primitive contributes."));
  // One primitive carrying the drop, the others flat or better: a mean drop, but not every one.
  md = with_changes({-4.0, 0.05, 0.3, -0.02});
  CHECK_THAT(md, Catch::Contains("which supports a mean drop"));
  CHECK_THAT(md,
             Catch::Contains("1 lowers BLEU-4 by more than 0.10, 1 raises it by more than 0.10 and 2 move"));
  CHECK_THAT(md, Catch::Contains("That contradicts the claim that every primitive contributes: 3 of them"));
  md = with_changes({0.4, 0.2});
  CHECK_THAT(md, Catch::Contains("the mean change is +0.30, which contradicts a mean drop"));
}

TEST_CASE("reproduce: the README's tables go between the scale's markers", "[reproduce]") {
  const std::string readme =
      "# x\n<!-- momp reproduce small: begin -->\nold\n<!-- momp reproduce small: end -->\ny\n";
  CHECK(splice_readme(readme, "small", "new\n") ==
        "# x\n<!-- momp reproduce small: begin -->\nnew\n<!-- momp reproduce small: end -->\ny\n");
  CHECK_THROWS_WITH(splice_readme(readme, "full", "new\n"),
                    Catch::Contains("<!-- momp reproduce full: begin -->"));
}

TEST_CASE("reproduce: the config hashes in the README's signatures are those of configs/tables/",
          "[reproduce]") {
  // When this fails, a row config changed after its results were made: rerun
  //   momp reproduce all --scale small --readme README.md
  // (rows whose file changed are trained again) and commit results/ and README.md.
  const std::string root = source_dir();
  const std::string readme = read_text(root + "/README.md");
  REQUIRE_THAT(readme, Catch::Contains("<!-- momp reproduce small: begin -->"));
  const auto hashes = signature_hashes(readme);
  REQUIRE(!hashes.empty());
  for (const auto& [stem, hash] : hashes) {
    INFO("configs/tables/" << stem << ".yaml");
    CHECK(file_hash(root + "/configs/tables/" + stem + ".yaml").substr(0, 12) == hash);
  }
}

// The committed evaluator package (docs/reproduce.md, The evaluator): used as it is while its
// weights are the ones its result records, an error naming it when they are not.
TEST_CASE("reproduce: a committed evaluator is scored with as it is, and a changed one is refused",
          "[reproduce]") {
  TempDir dir("reproduce-evaluator");
  ReproduceOptions o = options(dir, "small", kTableConfigs);
  o.work_dir = dir / "work";
  Reproducer rep(test_device(), o);
  const std::string package = rep.evaluator_package_dir(kCorpus);
  CHECK(package == (fs::path(dir / "results") / "small" / "synth-phoenix" / "bt_eval").string());
  fs::create_directories(package);
  const std::string ckpt = package + "/best.ckpt";
  auto write_ckpt = [&](float w, bool with_moments, const std::string& note) {
    std::vector<NamedTensor> t = {{"model.a.weight", {2, 2}, {1, 2, 3, w}}, {"model.b.bias", {3}, {0, 1, 0}}};
    if (with_moments) t.push_back({"optim.main.m.a.weight", {2, 2}, {0, 0, 0, 0}});
    write_safetensors(ckpt, t, {{"note", note}});
  };
  // The hash covers the model tensors: not the moments, not the metadata.
  write_ckpt(4, true, "a full checkpoint");
  const std::string full = weights_hash(ckpt);
  write_ckpt(4, false, "the package's copy");
  CHECK(weights_hash(ckpt) == full);
  write_file_atomic(rep.evaluator_result_path(kCorpus),
                    json{{"key", rep.evaluator_key(kCorpus)}, {"weights", full}}.dump());
  CHECK(rep.ensure_evaluator(kCorpus) == package);
  CHECK_FALSE(fs::exists(o.work_dir));  // nothing trained, no corpus rendered
  write_ckpt(5, false, "the package's copy");
  CHECK(weights_hash(ckpt) != full);
  CHECK_THROWS_WITH(rep.ensure_evaluator(kCorpus), Catch::Contains(ckpt) && Catch::Contains("remove both"));
}
