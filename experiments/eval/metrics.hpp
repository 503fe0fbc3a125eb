// Text metrics for back-translation and gloss recognition (docs/model.md, Text metrics), host
// only: corpus BLEU-1..4, ROUGE-L, WER and chrF, each reproducing the Python code SLT/PT report
// numbers with, down to its tokenisation. docs/metrics.md gives the exact definitions and sources;
// dtw.hpp has DTW-MJE.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace momp::metrics {

// ---- tokenisation (tokenize.cpp) ----

/// Python's `s.split()`: splits on runs of Unicode whitespace (ASCII \t\n\v\f\r, \x1c-\x1f,
/// space, U+0085, U+00A0, U+1680, U+2000-U+200A, U+2028, U+2029, U+202F, U+205F, U+3000 in
/// UTF-8) and drops empty pieces. BLEU and WER tokenise this way. Views point into `s`.
std::vector<std::string_view> split_whitespace(std::string_view s);

/// Python's `s.split(" ")`: splits on every single space and keeps empty pieces, so "" gives
/// one empty token and "a  b" gives {"a", "", "b"}. ROUGE-L (MS-COCO code) tokenises this way.
std::vector<std::string_view> split_single_space(std::string_view s);

/// Decodes UTF-8 into code points (Python str characters). An invalid byte b becomes U+DC00+b,
/// as Python's surrogateescape does, so no input is rejected.
std::u32string utf8_code_points(std::string_view s);

/// True for the code points Python's str.isspace() accepts (the set listed at split_whitespace).
bool is_python_space(char32_t c);

// ---- corpus BLEU (bleu.cpp) ----

struct BleuResult {
  std::array<double, 4> bleu{};       ///< cumulative BLEU-1..4, x100
  std::array<double, 4> precision{};  ///< n-gram precisions x100 (0 where total is 0)
  std::array<int64_t, 4> correct{};   ///< clipped n-gram matches per order
  std::array<int64_t, 4> total{};     ///< hypothesis n-grams per order
  int64_t sys_len = 0;                ///< hypothesis tokens
  int64_t ref_len = 0;                ///< reference tokens (closest reference; one reference here)
  double brevity_penalty = 1.0;
};

/// sacreBLEU 1.4.2 `raw_corpus_bleu(hyps, [refs]).scores` as vendored in SLT: whitespace tokens,
/// no lowercasing, "floor" smoothing with value 0 (a zero precision at any order <= n makes
/// BLEU-n exactly 0), corpus-level clipped counts and brevity penalty. Effective order is on, but
/// the cumulative scores use order n for BLEU-n regardless, so a corpus without 4-grams has
/// BLEU-4 = 0 (see bleu.cpp). Throws DataError when the sizes differ.
BleuResult corpus_bleu(const std::vector<std::string>& hyps, const std::vector<std::string>& refs);

// ---- ROUGE-L (rouge.cpp) ----

constexpr double kRougeBeta = 1.2;

/// Sentence ROUGE-L F-measure in [0, 1] (MS-COCO `Rouge.calc_score`, one reference): tokens from
/// split_single_space, P = LCS/|hyp|, R = LCS/|ref|, F = (1+b^2)PR/(R+b^2 P), 0 if P or R is 0.
double sentence_rouge_l(std::string_view hyp, std::string_view ref, double beta = kRougeBeta);

/// SLT `rouge`: the mean of sentence_rouge_l over the pairs, x100. Throws DataError when the
/// sizes differ or there are no pairs.
double corpus_rouge_l(const std::vector<std::string>& hyps, const std::vector<std::string>& refs);

// ---- WER (wer.cpp) ----

struct WerStats {
  int64_t ref_len = 0, del = 0, ins = 0, sub = 0;
  int64_t errors() const { return del + ins + sub; }
};

/// SLT `wer_single`: whitespace tokens, weighted edit-distance DP (deletion 3, insertion 3,
/// substitution 4) used only to pick the alignment, then D, I and S counted along its backtrace.
WerStats sentence_wer(std::string_view hyp, std::string_view ref);

/// Corpus WER x100 = sum of errors / sum of reference lengths (SLT `wer_list`); `stats`, if given,
/// receives the summed counts. Throws DataError when the sizes differ or no reference has a token.
double corpus_wer(const std::vector<std::string>& hyps, const std::vector<std::string>& refs,
                  WerStats* stats = nullptr);

// ---- chrF (chrf.cpp) ----

/// sacreBLEU 1.4.2 `corpus_chrf(hyps, refs).score * 100` (SLT `chrf`): whitespace removed,
/// character (code point) n-grams of order 1..6 with statistics summed over the corpus, precision
/// and recall averaged over the orders where both sides have n-grams, F-beta with beta 2.
double corpus_chrf(const std::vector<std::string>& hyps, const std::vector<std::string>& refs, int order = 6,
                   double beta = 2.0);

// ---- the `momp score` set (scores.cpp) ----

/// Every text metric in `momp score` order, named as it prints them: BLEU-1..4, ROUGE-L, chrF,
/// and WER when `gloss` is set (the lines are gloss sequences). Throws DataError when the sizes
/// differ or there are no lines.
std::vector<std::pair<std::string, double>> text_scores(const std::vector<std::string>& hyps,
                                                        const std::vector<std::string>& refs, bool gloss);

/// `momp score`: text_scores of two line-parallel files; a DataError naming both files when
/// their line counts differ or they have no lines.
std::vector<std::pair<std::string, double>> score_files(const std::string& hyp_path,
                                                        const std::string& ref_path, bool gloss);

// ---- line files (lines.cpp) ----

/// The lines of a UTF-8 text file, as Python's text-mode reading would give them minus the line
/// ending: "\n" and "\r\n" both end a line, a final line ending adds no empty line, a leading
/// UTF-8 byte-order mark is dropped; empty lines are kept. `what` names the file's role in the
/// DataError thrown when it cannot be read ("hypothesis file 'x.txt': cannot open ...").
std::vector<std::string> read_lines(const std::string& path, const std::string& what = "file");

}  // namespace momp::metrics
