// The metric set `momp score` prints, in its order and with its names, so the command and the
// tests share one definition of what "the scores" of a hypothesis file are.
#include "core/error.hpp"
#include "experiments/eval/metrics.hpp"

namespace momp::metrics {

std::vector<std::pair<std::string, double>> text_scores(const std::vector<std::string>& hyps,
                                                        const std::vector<std::string>& refs, bool gloss) {
  MOMP_REQUIRE(hyps.size() == refs.size(), DataError,
               "scores: " << hyps.size() << " hypotheses but " << refs.size() << " references");
  MOMP_REQUIRE(!hyps.empty(), DataError, "scores: no lines to score");
  std::vector<std::pair<std::string, double>> out;
  const BleuResult bleu = corpus_bleu(hyps, refs);
  for (int n = 0; n < 4; ++n) out.emplace_back("BLEU-" + std::to_string(n + 1), bleu.bleu[n]);
  out.emplace_back("ROUGE-L", corpus_rouge_l(hyps, refs));
  out.emplace_back("chrF", corpus_chrf(hyps, refs));
  if (gloss) out.emplace_back("WER", corpus_wer(hyps, refs));
  return out;
}

std::vector<std::pair<std::string, double>> score_files(const std::string& hyp_path,
                                                        const std::string& ref_path, bool gloss) {
  const auto hyps = read_lines(hyp_path, "hypothesis file");
  const auto refs = read_lines(ref_path, "reference file");
  MOMP_REQUIRE(hyps.size() == refs.size(), DataError,
               "hypothesis file '" << hyp_path << "' has " << hyps.size() << " lines but reference file '"
                                   << ref_path << "' has " << refs.size() << "; they must be line-parallel");
  MOMP_REQUIRE(
      !hyps.empty(), DataError,
      "hypothesis file '" << hyp_path << "' and reference file '" << ref_path << "' have no lines to score");
  try {
    return text_scores(hyps, refs, gloss);
  } catch (const DataError& e) {  // e.g. WER over references without a token: name the files
    throw DataError("reference file '" + ref_path + "' (hypothesis file '" + hyp_path + "'): " + e.what());
  }
}

}  // namespace momp::metrics
