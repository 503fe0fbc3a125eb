#include "experiments/eval/back_translation.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "core/ag_ops.hpp"
#include "core/ag_softmax.hpp"
#include "core/checkpoint.hpp"
#include "core/ctc.hpp"
#include "experiments/data/batching.hpp"
#include "experiments/eval/metrics.hpp"

namespace momp {

namespace fs = std::filesystem;

TranslatorBatch upload_translator_batch(Device& d, const std::vector<TranslatorExample>& examples,
                                        size_t frame_step, const RunVocabularies& vocabs) {
  const Vocabulary& text_vocab = vocabs.source;
  MOMP_CHECK(!examples.empty() && frame_step >= 1, "upload_translator_batch: empty batch or frame step 0");
  const size_t B = examples.size(), F = kJointValues;
  std::vector<size_t> kept(B);
  size_t T = 1;
  for (size_t b = 0; b < B; ++b) {
    const Sequence& q = *examples[b].seq;
    kept[b] = (q.frames + frame_step - 1) / frame_step;
    T = std::max(T, kept[b]);
  }
  std::vector<float> frames(B * T * F, 0.0f);
  std::vector<int32_t> lengths(B);
  for (size_t b = 0; b < B; ++b) {
    const Sequence& q = *examples[b].seq;
    for (size_t t = 0; t < kept[b]; ++t)
      std::copy(q.frame(t * frame_step), q.frame(t * frame_step) + F, frames.begin() + (b * T + t) * F);
    // A sequence without frames still gets one (zero) frame: the attention needs a key.
    lengths[b] = (int32_t)std::max<size_t>(kept[b], 1);
  }
  TranslatorBatch out;
  out.frames = Tensor::from_host(d, {B, T, F}, frames);
  out.frame_lengths = Tensor::from_host_i32(d, {B}, lengths);
  if (examples[0].text) {
    std::vector<std::vector<int32_t>> input, target;
    for (const TranslatorExample& e : examples) {
      MOMP_CHECK(e.text && !e.text->empty(), "upload_translator_batch: a sequence without text ids");
      target.push_back(*e.text);
      std::vector<int32_t> in = {text_vocab.bos()};
      in.insert(in.end(), e.text->begin(), e.text->end() - 1);
      input.push_back(in);
    }
    const PaddedTokens in = pad_tokens(input, text_vocab.pad()), tg = pad_tokens(target, text_vocab.pad());
    out.text_input = Tensor::from_host_i32(d, {B, in.max_tokens}, in.ids);
    out.text_target = Tensor::from_host_i32(d, {B, tg.max_tokens}, tg.ids);
    out.text_lengths = Tensor::from_host_i32(d, {B}, tg.lengths);
  }
  if (examples[0].gloss) {
    std::vector<std::vector<int32_t>> gloss;
    for (const TranslatorExample& e : examples) gloss.push_back(*e.gloss);
    const int32_t pad = vocabs.gloss.pad();
    const PaddedTokens g = pad_tokens(gloss, pad);
    out.gloss = Tensor::from_host_i32(d, {B, std::max<size_t>(g.max_tokens, 1)},
                                      g.max_tokens ? g.ids : std::vector<int32_t>(B, pad));
    out.gloss_lengths = Tensor::from_host_i32(d, {B}, g.lengths);
  }
  return out;
}

TextDecodeOptions TextDecodeOptions::from_yaml(const ConfigNode& testing) {
  testing.check_keys({"beam_size", "alpha", "max_output_length", "gloss_beam", "batch_size"});
  TextDecodeOptions o;
  o.beam_size = testing.get_size("beam_size", o.beam_size, 1, 64);
  o.alpha = testing.get_number("alpha", o.alpha, -1.0, 10.0);  // -1: no length penalty
  o.max_output_length = testing.get_size("max_output_length", o.max_output_length, 1, 400);
  o.gloss_beam = testing.get_size("gloss_beam", o.gloss_beam, 1, 64);
  o.batch_size = testing.get_size("batch_size", o.batch_size, 1, 4096);
  return o;
}

namespace {

/// Words of ids up to (not including) </s>, specials skipped.
std::string words_of(const Vocabulary& vocab, const std::vector<int32_t>& ids) {
  std::string line;
  for (int32_t id : ids) {
    if (id == vocab.eos()) break;
    if (id == vocab.bos() || id == vocab.pad()) continue;
    line += (line.empty() ? "" : " ") + vocab.token(id);
  }
  return line;
}

/// ((5 + len) / 6)^alpha (GNMT's length penalty, as SLT / JoeyNMT), 1 for alpha -1.
double length_penalty(size_t len, double alpha) {
  return alpha <= -1.0 ? 1.0 : std::pow((5.0 + (double)len) / 6.0, alpha);
}

/// Log-probabilities of the next token after prefixes [R, t] (all of length t) over memory [R, S, d]:
/// host [R * V].
std::vector<float> next_log_probs(Tape& tape, SignTranslator& model, const Var& memory, const Tensor& mem_len,
                                  const std::vector<int32_t>& prefixes, size_t rows, size_t t,
                                  size_t& vocab) {
  Device& d = tape.device();
  Tensor input = Tensor::from_host_i32(d, {rows, t}, prefixes);
  Tensor lengths = Tensor::from_host_i32(d, {rows}, std::vector<int32_t>(rows, (int32_t)t));
  Var logits = model.text_logits(tape, memory, mem_len, input, lengths);
  vocab = logits.shape().back();
  Var last = slice(tape, logits, 1, t - 1, t);
  std::vector<float> lp = log_softmax(tape, last).value().to_host();
  tape.clear();
  return lp;
}

/// Greedy text decoding of a batch: ids per row, </s> excluded.
std::vector<std::vector<int32_t>> greedy_text(Tape& tape, SignTranslator& model, const Var& memory,
                                              const Tensor& mem_len, size_t B, const Vocabulary& vocab,
                                              size_t max_len) {
  std::vector<std::vector<int32_t>> out(B);
  std::vector<int32_t> prefixes(B, vocab.bos());
  std::vector<bool> done(B, false);
  for (size_t t = 1; t <= max_len; ++t) {
    size_t V = 0;
    std::vector<float> lp = next_log_probs(tape, model, memory, mem_len, prefixes, B, t, V);
    std::vector<int32_t> next(B);
    bool all_done = true;
    for (size_t b = 0; b < B; ++b) {
      const float* row = lp.data() + b * V;
      next[b] = (int32_t)(std::max_element(row, row + V) - row);
      if (!done[b]) {
        if (next[b] == vocab.eos())
          done[b] = true;
        else
          out[b].push_back(next[b]);
      }
      all_done = all_done && done[b];
    }
    if (all_done) break;
    std::vector<int32_t> grown(B * (t + 1));
    for (size_t b = 0; b < B; ++b) {
      std::copy(prefixes.begin() + b * t, prefixes.begin() + (b + 1) * t, grown.begin() + b * (t + 1));
      grown[b * (t + 1) + t] = next[b];
    }
    prefixes.swap(grown);
  }
  return out;
}

/// Beam search for one sequence (memory [1, S, d] of `frames` valid positions): JoeyNMT's /
/// SLT's, n_best 1. Each step keeps
/// the beam_size best continuations by summed log-probability; one that ends in </s> is finished
/// with score / length_penalty; the search ends when the best continuation is finished or at
/// max_len (unfinished beams then count as finished).
std::vector<int32_t> beam_text(Tape& tape, SignTranslator& model, const Var& memory, int32_t frames,
                               const Vocabulary& vocab, const TextDecodeOptions& o) {
  struct Hyp {
    std::vector<int32_t> ids;  // after <s>
    double logp = 0;
  };
  std::vector<Hyp> beams = {Hyp{}};
  std::vector<std::pair<double, std::vector<int32_t>>> finished;
  Device& d = tape.device();
  for (size_t t = 1; t <= o.max_output_length && !beams.empty(); ++t) {
    const size_t R = beams.size();
    std::vector<Var> copies(R, memory);
    Var mem = R == 1 ? memory : concat(tape, copies, 0);
    Tensor lens = Tensor::from_host_i32(d, {R}, std::vector<int32_t>(R, frames));
    std::vector<int32_t> prefixes;
    for (const Hyp& h : beams) {
      prefixes.push_back(vocab.bos());
      prefixes.insert(prefixes.end(), h.ids.begin(), h.ids.end());
    }
    size_t V = 0;
    std::vector<float> lp = next_log_probs(tape, model, mem, lens, prefixes, R, t, V);
    struct Cand {
      double logp;
      size_t beam;
      int32_t token;
    };
    std::vector<Cand> cands;
    cands.reserve(R * V);
    for (size_t r = 0; r < R; ++r)
      for (size_t v = 0; v < V; ++v) cands.push_back({beams[r].logp + lp[r * V + v], r, (int32_t)v});
    const size_t k = std::min(o.beam_size, cands.size());
    // Ties broken by (beam, token): the order never depends on the sort's implementation.
    std::partial_sort(cands.begin(), cands.begin() + (std::ptrdiff_t)k, cands.end(),
                      [](const Cand& a, const Cand& b) {
                        if (a.logp != b.logp) return a.logp > b.logp;
                        return a.beam != b.beam ? a.beam < b.beam : a.token < b.token;
                      });
    if (cands[0].token == vocab.eos()) {  // the best continuation is finished: done
      finished.emplace_back(cands[0].logp / length_penalty(t, o.alpha), beams[cands[0].beam].ids);
      beams.clear();
      break;
    }
    std::vector<Hyp> next;
    for (size_t i = 0; i < k; ++i) {
      const Cand& c = cands[i];
      Hyp h{beams[c.beam].ids, c.logp};
      if (c.token == vocab.eos()) {
        finished.emplace_back(c.logp / length_penalty(t, o.alpha), h.ids);
      } else {
        h.ids.push_back(c.token);
        next.push_back(std::move(h));
      }
    }
    beams.swap(next);
  }
  for (const Hyp& h : beams) finished.emplace_back(h.logp / length_penalty(h.ids.size() + 1, o.alpha), h.ids);
  MOMP_CHECK(!finished.empty(), "beam search ended without a hypothesis");
  auto best = std::max_element(finished.begin(), finished.end(),
                               [](const auto& a, const auto& b) { return a.first < b.first; });
  return best->second;
}

}  // namespace

Readings read_back(Device& d, SignTranslator& model, const RunVocabularies& vocabs,
                   const std::vector<const Sequence*>& seqs, size_t frame_step, const TextDecodeOptions& o) {
  Readings out;
  Tape tape(d);
  tape.set_training(false);
  tape.set_recording(false);
  for (size_t first = 0; first < seqs.size(); first += o.batch_size) {
    std::vector<TranslatorExample> ex;
    for (size_t i = first; i < std::min(seqs.size(), first + o.batch_size); ++i) ex.push_back({seqs[i]});
    const size_t B = ex.size();
    TranslatorBatch batch = upload_translator_batch(d, ex, frame_step, vocabs);
    Var memory = model.encode(tape, batch.frames, batch.frame_lengths);
    if (model.has_recognition()) {
      Var glp = log_softmax(tape, model.gloss_logits(tape, memory));
      const std::vector<float> lp = glp.value().to_host();
      const std::vector<int32_t> len = batch.frame_lengths.to_host_i32();
      const size_t T = glp.shape()[1], V = glp.shape()[2];
      for (size_t b = 0; b < B; ++b) {
        const float* row = lp.data() + b * T * V;
        std::vector<int32_t> ids;
        if (o.gloss_beam <= 1) {
          ids = ctc_greedy_decode(row, (size_t)len[b], V, vocabs.gloss.blank());
        } else {
          CtcBeamOptions bo;
          bo.beam_width = o.gloss_beam;
          bo.blank = vocabs.gloss.blank();
          bo.merge_output_repeats = true;  // SLT collapses consecutive duplicates
          ids = ctc_beam_decode(row, (size_t)len[b], V, bo).front().labels;
        }
        std::string line;
        for (int32_t id : ids) line += (line.empty() ? "" : " ") + vocabs.gloss.token(id);
        out.gloss.push_back(line);
      }
    }
    if (o.beam_size <= 1) {
      for (const auto& ids :
           greedy_text(tape, model, memory, batch.frame_lengths, B, vocabs.source, o.max_output_length))
        out.text.push_back(words_of(vocabs.source, ids));
    } else {
      const std::vector<int32_t> len = batch.frame_lengths.to_host_i32();
      for (size_t b = 0; b < B; ++b) {
        Var mem_b = slice(tape, memory, 0, b, b + 1);
        out.text.push_back(words_of(vocabs.source, beam_text(tape, model, mem_b, len[b], vocabs.source, o)));
      }
    }
    tape.clear();
  }
  return out;
}

nlohmann::json BackTranslationScores::to_json() const {
  nlohmann::json j = {{"bleu1", bleu[0]}, {"bleu2", bleu[1]},   {"bleu3", bleu[2]},
                      {"bleu4", bleu[3]}, {"rouge_l", rouge_l}, {"sentences", sentences}};
  if (wer >= 0) j["wer"] = wer;
  return j;
}

std::string BackTranslationScores::line() const {
  std::ostringstream s;
  s << std::fixed << std::setprecision(2) << "BLEU-4 " << bleu[3] << "  BLEU-1 " << bleu[0] << "  BLEU-2 "
    << bleu[1] << "  BLEU-3 " << bleu[2] << "  ROUGE-L " << rouge_l;
  if (wer >= 0) s << "  WER " << wer;
  return s.str();
}

BackTranslationScores score_readings(const Readings& r, const std::vector<std::string>& ref_text,
                                     const std::vector<std::string>& ref_gloss) {
  BackTranslationScores s;
  s.sentences = r.text.size();
  const metrics::BleuResult bleu = metrics::corpus_bleu(r.text, ref_text);
  for (int n = 0; n < 4; ++n) s.bleu[n] = bleu.bleu[n];
  s.rouge_l = metrics::corpus_rouge_l(r.text, ref_text);
  if (!r.gloss.empty() && ref_gloss.size() == r.gloss.size()) s.wer = metrics::corpus_wer(r.gloss, ref_gloss);
  return s;
}

BackTranslationScores score_against(const Readings& readings, const Split& refs) {
  MOMP_CHECK(
      readings.text.size() <= refs.sequences.size(),
      "score_against: " << readings.text.size() << " readings of " << refs.sequences.size() << " sequences");
  std::vector<std::string> text, gloss;
  for (size_t i = 0; i < readings.text.size(); ++i) {
    text.push_back(refs.sequences[i].text);
    gloss.push_back(refs.sequences[i].gloss);
  }
  return score_readings(readings, text, gloss);
}

ModelSizes translator_sizes(const RunVocabularies& vocabs) {
  const bool glosses = vocabs.gloss.size() > vocabs.gloss.specials();
  return {vocabs.source.size(), glosses ? vocabs.gloss.size() : 0, (size_t)kJointValues};
}

Readings TrainedTranslator::read(Device& device, const std::vector<const Sequence*>& seqs,
                                 size_t skip_frames_of_seqs) {
  MOMP_REQUIRE(skip_frames_of_seqs >= 1 && skip_frames % skip_frames_of_seqs == 0, Error,
               "back-translation: the translator in "
                   << run_dir << " reads every " << skip_frames
                   << ". frame (data.skip_frames), the poses come at every " << skip_frames_of_seqs
                   << ". frame: the first must be a multiple of the second");
  return read_back(device, *built.model, vocabs, seqs, skip_frames / skip_frames_of_seqs, decode);
}

TrainedTranslator load_trained_translator(Device& device, const std::string& run_dir,
                                          const std::string& checkpoint) {
  TrainedTranslator m;
  m.run_dir = run_dir;
  auto file = [&](const char* name) { return (fs::path(run_dir) / name).string(); };
  const std::string config_path = file("config.yaml");
  if (!fs::exists(config_path))
    throw Error(config_path + ": missing; train the back-translation evaluator first (momp train " +
                "configs/bt_eval.yaml) or point testing.bt_model at its run directory");
  const ConfigNode root = ConfigNode::load_file(config_path);
  const ConfigNode model = root.section("model");
  if (!is_translator(model))
    throw ConfigError(config_path + ": model type '" + model.get<std::string>("type", "") +
                      "' is not a back-translation model (sign_language_transformer)");
  m.checkpoint = checkpoint.empty() ? file("best.ckpt") : checkpoint;
  if (!fs::exists(m.checkpoint)) throw Error(m.checkpoint + ": no such checkpoint (momp train writes it)");
  m.vocabs = load_run_dir_vocabularies(run_dir);
  m.skip_frames = root.section("data").get_size("skip_frames", 1, 1, 1000);
  const ConfigNode testing = root.child("testing");
  m.decode = TextDecodeOptions::from_yaml(testing);
  m.built = build_translator(model, translator_sizes(m.vocabs), &device);
  load_checkpoint(m.checkpoint, m.built.groups->pointers(), false);
  return m;
}

}  // namespace momp
