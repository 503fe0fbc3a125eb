// `momp import-phoenix RELEASE --out DIR [--force]`: the official RWTH-PHOENIX-Weather-2014T
// release's annotation CSVs into DIR/{train,dev,test}.{text,gloss,files}
// (experiments/data/phoenix_import.hpp, docs/data.md), the form of the sentence files
// `momp synth` reads through synth.source. DIR is written as a whole (docs/outputs.md).
#include <cstdio>
#include <memory>
#include <string>

#include "core/atomic_output.hpp"
#include "experiments/app/command.hpp"
#include "experiments/data/phoenix_import.hpp"

namespace momp {
namespace {

struct ImportArgs {
  std::string release, out;
  bool force = false;
};

std::string joined(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += l + "\n";
  return s;
}

int run_import(const ImportArgs& a) {
  // Every CSV is read and checked before anything is written.
  std::vector<std::pair<std::string, ImportedSplit>> splits;
  for (const char* split : {"train", "dev", "test"}) {
    const std::string csv = find_phoenix_csv(a.release, split);
    splits.emplace_back(split, import_phoenix_split(read_phoenix_csv(csv), split));
    std::printf("%-5s %5zu sentences from %s\n", split, splits.back().second.text.size(), csv.c_str());
  }
  OneShotOutputDir out(a.out, a.force, "import-phoenix");
  for (const auto& [split, lines] : splits) {
    write_file_atomic(out.path(split + ".text"), joined(lines.text));
    write_file_atomic(out.path(split + ".gloss"), joined(lines.gloss));
    write_file_atomic(out.path(split + ".files"), joined(lines.files));
  }
  out.commit();
  std::printf(
      "wrote %s/{train,dev,test}.{text,gloss,files}; render a corpus from them with\n"
      "  momp synth configs/synth_phoenix.yaml --set synth.source=%s\n",
      a.out.c_str(), a.out.c_str());
  return 0;
}

std::function<int()> setup_import(CLI::App& sub) {
  auto a = std::make_shared<ImportArgs>();
  sub.add_option("release", a->release,
                 "the PHOENIX-2014-T release folder (or its annotations/manual folder) holding "
                 "PHOENIX-2014-T.{train,dev,test}.corpus.csv")
      ->required();
  sub.add_option("--out", a->out, "output directory for {train,dev,test}.{text,gloss,files}")->required();
  sub.add_flag("--force", a->force, "replace a non-empty --out that momp import-phoenix did not write");
  return [a] { return run_import(*a); };
}

MOMP_REGISTER(Command, "import-phoenix",
              Command{25, "Convert the official PHOENIX14T annotation CSVs into .text/.gloss/.files",
                      setup_import});

}  // namespace
}  // namespace momp
