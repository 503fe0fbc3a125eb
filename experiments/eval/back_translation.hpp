// Back-translation (docs/evaluation.md): skeletons, produced or ground truth, read back into
// text and glosses by a trained SignTranslator (layers/sign_translator.hpp), and the scores of
// those readings: BLEU-1..4 and ROUGE-L against the source sentences (the paper's tables), WER
// against the glosses. The translator's batches, its greedy and beam text decoding and its
// CTC gloss decoding live here too, so training-time validation and `momp test` read the same
// way.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/config.hpp"
#include "experiments/data/corpus.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "layers/sign_translator.hpp"

namespace momp {

/// One sequence for the translator: its frames and, for teacher forcing, its ids.
struct TranslatorExample {
  const Sequence* seq = nullptr;
  const std::vector<int32_t>* text = nullptr;   ///< source-vocabulary ids w_1 .. w_n </s>
  const std::vector<int32_t>* gloss = nullptr;  ///< CTC ids (nullptr: none)
};

/// Pads a batch: the joints of every frame_step-th frame (the counter dropped); with ids, the
/// decoder input <s> w_1 .. w_n and target w_1 .. w_n </s> (vocabs.source), and the CTC glosses
/// (padded with vocabs.gloss's <pad>).
TranslatorBatch upload_translator_batch(Device& device, const std::vector<TranslatorExample>& examples,
                                        size_t frame_step, const RunVocabularies& vocabs);

/// How text and glosses are decoded (the `testing:` keys of a translator config).
struct TextDecodeOptions {
  size_t beam_size = 1;           ///< 1: greedy; SLT's beam search otherwise
  double alpha = -1.0;            ///< length penalty ((5 + len) / 6)^alpha; -1: none
  size_t max_output_length = 30;  ///< tokens, </s> excluded (SLT's hard cap)
  size_t gloss_beam = 1;          ///< CTC prefix beam width; 1: best path
  size_t batch_size = 32;         ///< sequences per encoder batch
  /// Reads beam_size, alpha, max_output_length, gloss_beam, batch_size of `testing` (absent
  /// keys keep their defaults).
  static TextDecodeOptions from_yaml(const ConfigNode& testing);
};

/// What the translator read: one text line and one gloss line per sequence (gloss empty
/// without a recognition head).
struct Readings {
  std::vector<std::string> text, gloss;
};

/// Reads `seqs` back (inference: eval mode, nothing recorded).
Readings read_back(Device& device, SignTranslator& model, const RunVocabularies& vocabs,
                   const std::vector<const Sequence*>& seqs, size_t frame_step,
                   const TextDecodeOptions& options);

struct BackTranslationScores {
  double bleu[4] = {0, 0, 0, 0};  ///< BLEU-1..4 x 100 (corpus, sacreBLEU 1.4.2 as SLT)
  double rouge_l = 0;             ///< sentence ROUGE-L F x 100, averaged
  double wer = -1;                ///< gloss WER x 100 (-1: no glosses read)
  size_t sentences = 0;
  nlohmann::json to_json() const;
  /// "BLEU-4 12.34  BLEU-1 ...  ROUGE-L ...  WER ..." for logs and tables.
  std::string line() const;
};

/// Scores readings against the references (text always, glosses when both sides have them).
BackTranslationScores score_readings(const Readings& readings, const std::vector<std::string>& ref_text,
                                     const std::vector<std::string>& ref_gloss);

/// score_readings against the first readings.text.size() sequences of `refs` (their text and
/// glosses): readings of refs' own poses, or of poses produced from refs' sources.
BackTranslationScores score_against(const Readings& readings, const Split& refs);

/// A trained translator loaded from its run directory (config.yaml, vocabularies, a checkpoint).
struct TrainedTranslator {
  std::string run_dir, checkpoint;
  RunVocabularies vocabs;
  size_t skip_frames = 1;  ///< the frame rate it was trained at (data.skip_frames)
  TextDecodeOptions decode;
  BuiltTranslator built;

  /// Text and glosses of `seqs`, given at `skip_frames_of_seqs` (their data.skip_frames): every
  /// (skip_frames / skip_frames_of_seqs)-th frame is read (an Error when that is no integer).
  Readings read(Device& device, const std::vector<const Sequence*>& seqs, size_t skip_frames_of_seqs);
};

/// Loads `run_dir` (a directory `momp train` wrote for a translator config); checkpoint ""
/// means best.ckpt. Errors name the missing file and what writes it.
TrainedTranslator load_trained_translator(Device& device, const std::string& run_dir,
                                          const std::string& checkpoint = "");

/// The ModelSizes of a translator: the text vocabulary, the gloss vocabulary when the data has
/// glosses (0 otherwise: no recognition head), the joints of a frame.
ModelSizes translator_sizes(const RunVocabularies& vocabs);

}  // namespace momp
