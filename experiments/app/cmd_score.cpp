// `momp score --hyp FILE --ref FILE [--gloss]`: BLEU-1..4, ROUGE-L and chrF (plus WER for
// glosses) of line-parallel hypothesis/reference files, one "NAME value" line each, 2 decimals.
// Definitions: experiments/eval/metrics.hpp and docs/metrics.md.
#include <cstdio>
#include <memory>
#include <string>

#include "core/error.hpp"
#include "experiments/app/command.hpp"
#include "experiments/eval/metrics.hpp"

namespace momp {
namespace {

struct ScoreOptions {
  std::string hyp, ref;
  bool gloss = false;
};

int run_score(const ScoreOptions& o) {
  for (const auto& [name, value] : metrics::score_files(o.hyp, o.ref, o.gloss))
    std::printf("%s %.2f\n", name.c_str(), value);
  return 0;
}

std::function<int()> setup_score(CLI::App& sub) {
  auto o = std::make_shared<ScoreOptions>();
  sub.add_option("--hyp", o->hyp, "hypotheses, one sentence per line (UTF-8)")->required();
  sub.add_option("--ref", o->ref, "references, line-parallel to --hyp")->required();
  sub.add_flag("--gloss", o->gloss, "the lines are glosses: also print WER");
  return [o] { return run_score(*o); };
}

MOMP_REGISTER(Command, "score",
              Command{80, "Score hypotheses against references (BLEU, ROUGE-L, chrF, WER)", setup_score});

}  // namespace
}  // namespace momp
