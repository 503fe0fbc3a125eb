// Synthetic corpora (see synth_corpus.hpp).
#include "experiments/data/synth/synth_corpus.hpp"

#include <algorithm>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "experiments/data/gloss_clean.hpp"

namespace momp::synth {
namespace {

std::vector<std::string> tokens(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream in(line);
  for (std::string t; in >> t;) out.push_back(t);
  return out;
}

std::vector<std::string> read_file_lines(const std::string& path) {
  std::ifstream in(path);
  MOMP_REQUIRE(in, DataError, path << ": cannot open (synth.source must hold {train,dev,test}.{text,gloss})");
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) {
    while (!l.empty() && (l.back() == '\r' || l.back() == ' ')) l.pop_back();
    lines.push_back(l);
  }
  return lines;
}

}  // namespace

SynthConfig SynthConfig::from_node(const ConfigNode& n) {
  n.check_keys({"corpus", "seed", "primitives", "max_parts", "signers", "noise", "fps", "source", "limit",
                "sizes", "threads"});
  SynthConfig c;
  c.corpus = n.get<std::string>("corpus", c.corpus);
  if (c.corpus != "synth-phoenix" && c.corpus != "synth-quickstart" && c.corpus != "synth-phoenix-unique")
    n.fail("corpus", "unknown corpus '" + c.corpus +
                         "'; valid choices: synth-phoenix, synth-quickstart, synth-phoenix-unique");
  c.seed = (uint64_t)n.get_integer("seed", 1, 0, INT64_MAX);
  c.primitives = (int)n.get_integer("primitives", c.primitives, 1, 1000);
  c.max_parts = (int)n.get_integer("max_parts", c.max_parts, 1, 2);
  c.signers = (int)n.get_integer("signers", c.signers, 1, 1000);
  c.noise = n.get_number("noise", c.noise, 0.0, 10.0);
  c.fps = n.get_number("fps", c.fps, 1.0, 240.0);
  c.source = n.get<std::string>("source", c.source);
  c.limit = (int)n.get_integer("limit", c.limit, 0, 10000000);    // 0: every sentence
  c.threads = (int)n.get_integer("threads", c.threads, 0, 1024);  // 0: all hardware threads
  if (n.has("sizes")) {
    ConfigNode s = n.child("sizes");
    if (!s.is_map()) n.fail("sizes", "expected a mapping {train: N, dev: N, test: N}");
    s.check_keys({"train", "dev", "test"});
    for (size_t i = 0; i < kSplits.size(); ++i)
      c.sizes[i] = (int)s.get_integer(kSplits[i], c.sizes[i], 1, 100000);
  }
  return c;
}

std::vector<std::vector<SentencePair>> source_sentences(const SynthConfig& cfg) {
  if (!cfg.is_phoenix()) {
    // The grammar writes cleaned glosses already; cleaning again keeps every written .gloss
    // line a fixed point of clean_phoenix_gloss, so X.prims gloss positions index the line the
    // loader gives under either data.gloss_cleanup.
    auto splits = weather_corpus({cfg.sizes[0], cfg.sizes[1], cfg.sizes[2]}, cfg.seed);
    for (auto& split : splits)
      for (auto& p : split) p.gloss = clean_phoenix_gloss(p.gloss);
    return splits;
  }
  // The sentences are the PHOENIX14T release's; a user without them is told how to make them.
  for (const char* split : kSplits)
    for (const char* ext : {".text", ".gloss"})
      MOMP_REQUIRE(
          std::filesystem::is_regular_file(cfg.source + "/" + split + ext), DataError,
          "synth.source '" << cfg.source << "' has no " << split << ext << ": the " << cfg.corpus
                           << " sentences come from the official PHOENIX14T release; make them with "
                              "`momp import-phoenix RELEASE --out data/phoenix14t` and set synth.source "
                              "to data/phoenix14t (README, Data and licences)");
  std::vector<std::vector<SentencePair>> out;
  for (const char* split : kSplits) {
    const std::string base = cfg.source + "/" + split;
    auto text = read_file_lines(base + ".text");
    auto gloss = read_file_lines(base + ".gloss");
    MOMP_REQUIRE(text.size() == gloss.size(), DataError,
                 base << ".text has " << text.size() << " lines but " << base << ".gloss has " << gloss.size()
                      << "; they must be line-parallel");
    size_t n = text.size();
    if (cfg.limit > 0) n = std::min(n, size_t(cfg.limit));
    std::vector<SentencePair> pairs(n);
    // synth.source holds the raw PHOENIX annotation; the corpus is written in PT's cleaned form.
    for (size_t i = 0; i < n; ++i) pairs[i] = {text[i], clean_phoenix_gloss(gloss[i])};
    out.push_back(std::move(pairs));
  }
  return out;
}

Lexicon make_lexicon(const SynthConfig& cfg, const std::vector<std::vector<SentencePair>>& splits) {
  const uint64_t lex_seed = mix_keys(cfg.seed, fnv1a64("synth/lexicon-seed"));
  if (cfg.corpus == "synth-phoenix-unique") {
    std::set<std::string> vocab;
    for (const auto& split : splits)
      for (const auto& p : split)
        for (const auto& g : tokens(p.gloss)) vocab.insert(g);
    return Lexicon::unique(std::vector<std::string>(vocab.begin(), vocab.end()), lex_seed, cfg.max_parts);
  }
  return Lexicon::shared(make_inventory(cfg.primitives, cfg.seed), lex_seed, cfg.max_parts);
}

uint64_t sentence_seed(uint64_t seed, const std::string& split, size_t index) {
  return mix_keys(mix_keys(seed, fnv1a64("synth/sentence/" + split)), uint64_t(index));
}

Split render_split(const SynthConfig& cfg, const std::string& split,
                   const std::vector<SentencePair>& sentences, const Lexicon& lexicon,
                   const std::vector<Signer>& signers) {
  Split out;
  out.name = split;
  out.sequences.resize(sentences.size());
  RenderOptions opt;
  opt.fps = cfg.fps;
  opt.noise = cfg.noise;
  unsigned threads = cfg.threads > 0 ? unsigned(cfg.threads) : std::thread::hardware_concurrency();
  threads = std::max(1u, std::min<unsigned>(threads, unsigned(std::max<size_t>(1, sentences.size() / 8))));

  auto work = [&](unsigned worker, std::exception_ptr* error) {
    try {
      for (size_t i = worker; i < sentences.size(); i += threads) {
        const uint64_t s = sentence_seed(cfg.seed, split, i);
        Rng pick(s);
        const Signer& signer = signers[pick.below(int(signers.size()))];
        Sequence& seq = out.sequences[i];
        char id[64];
        std::snprintf(id, sizeof id, "-%05zu-s%d", i, signer.id);
        seq.id = split + "/" + cfg.corpus + id;
        seq.text = sentences[i].text;
        seq.gloss = sentences[i].gloss;
        render_sentence(tokens(seq.gloss), lexicon, signer, pick.next(), opt, seq);
      }
    } catch (...) {
      *error = std::current_exception();
    }
  };
  std::vector<std::exception_ptr> errors(threads);
  std::vector<std::thread> pool;
  for (unsigned w = 1; w < threads; ++w) pool.emplace_back(work, w, &errors[w]);
  work(0, &errors[0]);
  for (auto& t : pool) t.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
  return out;
}

}  // namespace momp::synth
