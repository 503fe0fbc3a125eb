// `momp score --hyp FILE --ref FILE [--gloss]`: BLEU-1..4, ROUGE-L and chrF (plus WER for
// glosses) of line-parallel hypothesis/reference files, one "NAME value" line each, 2 decimals.
// Definitions: experiments/metrics/metrics.hpp and docs/metrics.md.
#include <cstdio>
#include <memory>
#include <string>

#include "core/error.hpp"
#include "experiments/cli/command.hpp"
#include "experiments/metrics/metrics.hpp"

namespace momp {
namespace {

struct ScoreOptions {
  std::string hyp, ref;
  bool gloss = false;
};

int run_score(const ScoreOptions& o) {
  const auto hyps = metrics::read_lines(o.hyp, "hypothesis file");
  const auto refs = metrics::read_lines(o.ref, "reference file");
  MOMP_REQUIRE(hyps.size() == refs.size(), DataError,
               "hypothesis file '" << o.hyp << "' has " << hyps.size()
                                   << " lines but reference file '" << o.ref << "' has "
                                   << refs.size() << "; they must be line-parallel");
  MOMP_REQUIRE(!hyps.empty(), DataError,
               "hypothesis file '" << o.hyp << "' and reference file '" << o.ref
                                   << "' have no lines to score");

  const metrics::BleuResult bleu = metrics::corpus_bleu(hyps, refs);
  for (int n = 0; n < 4; ++n) std::printf("BLEU-%d %.2f\n", n + 1, bleu.bleu[n]);
  std::printf("ROUGE-L %.2f\n", metrics::corpus_rouge_l(hyps, refs));
  std::printf("chrF %.2f\n", metrics::corpus_chrf(hyps, refs));
  if (o.gloss) std::printf("WER %.2f\n", metrics::corpus_wer(hyps, refs));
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
              Command{80, "Score hypotheses against references (BLEU, ROUGE-L, chrF, WER)",
                      setup_score});

}  // namespace
}  // namespace momp
