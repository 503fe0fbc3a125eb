// `momp reproduce TABLE [--scale tiny|small|full] [--seeds N] [--results DIR] [--work DIR]
// [--tables-only] [--readme FILE]`: trains and scores the runs of the MOMP paper's tables that
// have no result in --results yet, then writes each table's Markdown to
// <results>/<scale>/<table>.md (docs/reproduce.md). TABLE is table1 .. table5, deactivation
// or all. --readme writes the tables between the README's markers of the scale.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "core/atomic_output.hpp"
#include "core/error.hpp"
#include "experiments/app/command.hpp"
#include "experiments/reproduce/report.hpp"
#include "experiments/reproduce/runner.hpp"

namespace momp {
namespace {

namespace fs = std::filesystem;

struct ReproduceArgs {
  std::string table;
  reproduce::ReproduceOptions options;
  bool tables_only = false;
  std::string readme;
};

int run_reproduce(const ReproduceArgs& a) {
  std::vector<std::string> ids;
  if (a.table == "all") {
    for (const auto& t : reproduce::tables()) ids.push_back(t.id);
    ids.push_back("deactivation");
  } else {
    if (a.table != "deactivation") reproduce::table(a.table);  // an unknown id fails here
    ids.push_back(a.table);
  }
  Device& device = *cli_device(false);
  reproduce::Reproducer rep(device, a.options);
  if (!a.tables_only) {
    const std::vector<reproduce::RunSpec> runs = rep.plan_runs(ids);
    size_t missing = 0;
    for (const auto& r : runs) missing += !rep.result(r);
    std::printf("momp reproduce %s --scale %s: %zu runs, %zu without a result in %s (device: %s)\n",
                a.table.c_str(), rep.recipe().name.c_str(), runs.size(), missing,
                a.options.results_dir.c_str(), device.info().summary().c_str());
    size_t done = 0;
    for (const auto& r : runs) {
      if (rep.result(r)) continue;
      std::printf("momp reproduce: [%zu/%zu] %s\n", ++done, missing, r.name().c_str());
      std::fflush(stdout);
      try {
        rep.ensure(r);
      } catch (const reproduce::TrainingInterrupted& e) {
        std::fprintf(stderr, "momp reproduce: %s\n", e.what());
        return e.exit_code;
      }
    }
  }
  std::string all;
  for (const std::string& id : ids) {
    const std::string md = reproduce::table_markdown(rep, id);
    const fs::path file = fs::path(a.options.results_dir) / a.options.scale / (id + ".md");
    fs::create_directories(file.parent_path());
    write_file_atomic(file.string(), md);
    std::printf("\n%s\nwrote %s\n", md.c_str(), file.string().c_str());
    all += (all.empty() ? "" : "\n") + md;
  }
  if (!a.readme.empty()) {
    std::ifstream in(a.readme);
    if (!in) throw Error(a.readme + ": cannot read it (--readme)");
    std::stringstream text;
    text << in.rdbuf();
    write_file_atomic(a.readme, reproduce::splice_readme(text.str(), a.options.scale, all));
    std::printf("wrote the %s tables into %s\n", a.options.scale.c_str(), a.readme.c_str());
  }
  return 0;
}

std::function<int()> setup_reproduce(CLI::App& sub) {
  auto a = std::make_shared<ReproduceArgs>();
  sub.add_option("table", a->table, "table1 .. table5, deactivation or all")
      ->required()
      ->check(CLI::IsMember({"table1", "table2", "table3", "table4", "table5", "deactivation", "all"}));
  sub.add_option("--scale", a->options.scale,
                 "recipe: tiny (CI smoke), small (8 hours on 2 cores; the default), full (the paper's)")
      ->check(CLI::IsMember({"tiny", "small", "full"}));
  sub.add_option("--seeds", a->options.seeds,
                 "seeds of every row (default: the scale's: 3 for Tables 2, 4, 5)")
      ->check(CLI::Range(1, 100));
  sub.add_option("--results", a->options.results_dir, "where the results and tables go (default results)");
  sub.add_option("--work", a->options.work_dir, "corpora and run directories (default runs/reproduce)");
  sub.add_flag("--tables-only", a->tables_only, "train nothing: write the tables from the results there are");
  sub.add_option("--readme", a->readme, "also write the tables between this file's markers of the scale");
  return [a] { return run_reproduce(*a); };
}

MOMP_REGISTER(Command, "reproduce",
              Command{75, "Train and score the paper's tables (results/, Markdown)", setup_reproduce});

}  // namespace
}  // namespace momp
