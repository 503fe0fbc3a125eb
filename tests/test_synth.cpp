// The synthetic signing renderer (experiments/data/synth, docs/synth.md) and the PT writer:
// determinism, skeleton invariants, IK, text format, labels, lexicon sharing, the quickstart
// grammar and the unique control corpus. Small corpora only, so the suite stays fast.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "core/atomic_output.hpp"
#include "core/config.hpp"
#include "experiments/data/gloss_clean.hpp"
#include "experiments/data/pt_loader.hpp"
#include "experiments/data/pt_writer.hpp"
#include "experiments/data/synth/synth_corpus.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using namespace momp;
using namespace momp::synth;

namespace {

/// A fresh, empty directory under the system temp dir.
std::string temp_dir(const std::string& tag) {
  fs::path p = fs::temp_directory_path() / ("momp-test-synth-" + tag + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

SynthConfig config(const std::string& yaml) {
  return SynthConfig::from_node(ConfigNode::load_string(yaml, "test.yaml").section("synth"));
}

SynthConfig quickstart(uint64_t seed = 1, int threads = 1) {
  SynthConfig c = config("synth: {corpus: synth-quickstart, sizes: {train: 24, dev: 6, test: 6}}");
  c.seed = seed;
  c.threads = threads;
  return c;
}

/// Renders every split of `cfg` and writes them to dir/{train,dev,test}.
void render_to(const SynthConfig& cfg, const std::string& dir) {
  auto sentences = source_sentences(cfg);
  Lexicon lex = make_lexicon(cfg, sentences);
  auto signers = make_signers(cfg.signers, cfg.seed);
  for (size_t s = 0; s < kSplits.size(); ++s)
    write_pt_split(render_split(cfg, kSplits[s], sentences[s], lex, signers), dir + "/" + kSplits[s]);
}

std::string corpus_bytes(const std::string& dir) {
  std::string all;
  for (const char* split : kSplits)
    for (const char* ext : {"text", "gloss", "files", "skels", "prims"})
      all += read_all(dir + "/" + split + "." + ext) + "|";
  return all;
}

double dist(const float* f, int a, int b) {
  double dx = f[3 * a] - f[3 * b], dy = f[3 * a + 1] - f[3 * b + 1], dz = f[3 * a + 2] - f[3 * b + 2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

/// Every rigid segment of the renderer's skeleton: body, wrist links, the drawn elbow->hand
/// root edges, and the 2 x 20 hand bones.
std::vector<std::pair<int, int>> rigid_segments() {
  std::vector<std::pair<int, int>> b = {{0, 1}, {1, 2}, {2, 3}, {3, 4}, {4, 29}, {3, 29},
                                        {1, 5}, {5, 6}, {6, 7}, {7, 8}, {6, 8}};
  for (int root : {8, 29})
    for (int f = 0; f < 5; ++f) {
      int first = root + 1 + 4 * f;
      b.push_back({root, first});
      for (int k = 0; k < 3; ++k) b.push_back({first + k, first + k + 1});
    }
  return b;
}

Split render_quickstart_split(uint64_t seed = 1) {
  SynthConfig cfg = quickstart(seed);
  auto sentences = source_sentences(cfg);
  return render_split(cfg, "train", sentences[0], make_lexicon(cfg, sentences),
                      make_signers(cfg.signers, cfg.seed));
}

}  // namespace

TEST_CASE("synth: same seed gives the same bytes, another seed other bytes, any thread count", "[synth]") {
  const std::string a = temp_dir("a"), b = temp_dir("b"), c = temp_dir("c"), d = temp_dir("d");
  render_to(quickstart(7, 1), a);
  render_to(quickstart(7, 1), b);
  render_to(quickstart(7, 3), c);
  render_to(quickstart(8, 1), d);
  const std::string bytes_a = corpus_bytes(a);
  CHECK(bytes_a.size() > 10000);
  CHECK(bytes_a == corpus_bytes(b));
  CHECK(bytes_a == corpus_bytes(c));
  CHECK(bytes_a != corpus_bytes(d));
  for (const auto& dir : {a, b, c, d}) fs::remove_all(dir);
}

TEST_CASE("synth: bone lengths are constant within and across sequences", "[synth]") {
  const Split split = render_quickstart_split();
  const auto bones = rigid_segments();
  std::vector<double> first(bones.size(), -1);
  double worst = 0;
  for (const Sequence& s : split.sequences)
    for (size_t t = 0; t < s.frames; ++t)
      for (size_t b = 0; b < bones.size(); ++b) {
        double len = dist(s.frame(t), bones[b].first, bones[b].second);
        if (first[b] < 0) first[b] = len;
        worst = std::max(worst, std::fabs(len - first[b]));
      }
  // 5-decimal rounding moves each endpoint by <= 0.5e-5 per axis, so one length is off by at
  // most sqrt(3) * 1e-5 and the difference of two lengths by twice that.
  CHECK(worst < 3.5e-5);
  CHECK(first[1] == Approx(kShoulderLength).margin(2e-5));
  CHECK(first[2] == Approx(kUpperArmLength).margin(2e-5));
  CHECK(first[3] == Approx(kForearmLength).margin(2e-5));
  CHECK(first[4] == Approx(kWristToHand).margin(2e-5));
  CHECK(first[0] == Approx(kHeadLength).margin(2e-5));
}

TEST_CASE("synth: neck at the origin, head above it, every frame", "[synth]") {
  const Split split = render_quickstart_split();
  for (const Sequence& s : split.sequences)
    for (size_t t = 0; t < s.frames; ++t) {
      const float* f = s.frame(t);
      REQUIRE(f[3] == 0.0f);
      REQUIRE(f[4] == 0.0f);
      REQUIRE(f[5] == 0.0f);
      REQUIRE(f[1] < -0.12f);  // head y ~ -0.19 (y grows downwards); it nods and tilts
      REQUIRE(f[1] > -0.21f);
      REQUIRE(f[3 * 2] > 0.1f);  // arm A on the x > 0 side, arm B on x < 0
      REQUIRE(f[3 * 5] < -0.1f);
    }
}

TEST_CASE("synth: two-bone IK reaches reachable targets with exact bone lengths", "[synth]") {
  Rng rng(42);
  const Vec3 s{0.17, 0.0, 0.0};
  const double a = kUpperArmLength, b = kForearmLength;
  for (int i = 0; i < 2000; ++i) {
    Vec3 dir = normalized(Vec3{rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)});
    const double d = rng.uniform(std::fabs(a - b) + 1e-3, kMaxReach - 1e-3);
    const Vec3 target = s + d * dir;
    const Vec3 hint{rng.uniform(-1, 1), 1.0, rng.uniform(-1, 1)};
    IkResult r = two_bone_ik(s, target, hint, a, b, kMaxReach);
    REQUIRE(r.reached);
    REQUIRE(norm(r.wrist - target) < 1e-12);
    REQUIRE(norm(r.elbow - s) == Approx(a).margin(1e-12));
    REQUIRE(norm(r.wrist - r.elbow) == Approx(b).margin(1e-12));
    // The elbow bends towards the hint's side of the shoulder->target line.
    Vec3 h = hint - dot(hint, dir) * dir;
    if (norm(h) > 1e-3) REQUIRE(dot(r.elbow - s, h) > 0);
  }
  // Out of reach: the wrist stops at the reach limit along the same direction, bones exact.
  IkResult far = two_bone_ik(s, s + Vec3{0, 2.0, 0}, Vec3{1, 0, 0}, a, b, kMaxReach);
  CHECK_FALSE(far.reached);
  CHECK(norm(far.wrist - s) == Approx(kMaxReach).margin(1e-12));
  CHECK(norm(far.wrist - far.elbow) == Approx(b).margin(1e-12));
  CHECK(far.wrist.x == Approx(s.x).margin(1e-12));
}

TEST_CASE("synth: skels text has 151 values per frame, joints 5 decimals, counter round(i/N, 4)", "[synth]") {
  const std::string dir = temp_dir("fmt");
  render_to(quickstart(), dir);
  std::ifstream in(dir + "/train.skels");
  std::string line;
  int lines = 0;
  while (std::getline(in, line)) {
    ++lines;
    REQUIRE(line.back() != ' ');
    std::istringstream ss(line);
    std::vector<std::string> tok;
    for (std::string t; ss >> t;) tok.push_back(t);
    REQUIRE(tok.size() % 151 == 0);
    const size_t n = tok.size() / 151;
    for (size_t i = 0; i < n; ++i) {
      for (int k = 0; k < 151; ++k) {
        const std::string& v = tok[i * 151 + k];
        const size_t dot_pos = v.find('.');
        REQUIRE(dot_pos != std::string::npos);
        REQUIRE(v.size() - dot_pos - 1 == (k == 150 ? 4u : 5u));
        REQUIRE(v != "-0.00000");
      }
      char expect[16];
      std::snprintf(expect, sizeof expect, "%.4f", counter_value(i, n));
      REQUIRE(tok[i * 151 + 150] == expect);
    }
    REQUIRE(tok[0 * 151 + 150] == "0.0000");
  }
  CHECK(lines == 24);
  fs::remove_all(dir);
}

TEST_CASE("synth: the counter follows Python's round(i/N, 4), ties included", "[synth]") {
  // Printed by Python 3: 1/160 = 0.00625 lies just above the tie as a double -> 0.0063;
  // 1/32 = 0.03125 is an exact tie -> even 0.0312; 3/32 -> 0.0938; 85/86 -> 0.9884 (docs/model.md).
  CHECK(counter_value(0, 86) == 0.0);
  CHECK(counter_value(1, 160) == 0.0063);
  CHECK(counter_value(1, 32) == 0.0312);
  CHECK(counter_value(3, 32) == 0.0938);
  CHECK(counter_value(85, 86) == 0.9884);
  CHECK(counter_value(1, 96) == 0.0104);
  CHECK(counter_value(474, 475) == 0.9979);
}

TEST_CASE("synth: prims labels line up with frames, also after skip_frames", "[synth]") {
  const std::string dir = temp_dir("prims");
  SynthConfig cfg = quickstart();
  auto sentences = source_sentences(cfg);
  Lexicon lex = make_lexicon(cfg, sentences);
  Split split = render_split(cfg, "train", sentences[0], lex, make_signers(cfg.signers, cfg.seed));
  write_pt_split(split, dir + "/train");
  // The .prims text: one token per frame, primitive:glosspos.
  std::ifstream in(dir + "/train.prims");
  std::string line;
  for (const Sequence& s : split.sequences) {
    REQUIRE(std::getline(in, line));
    std::istringstream ss(line);
    size_t count = 0;
    for (std::string t; ss >> t; ++count) {
      const int p = s.prim[count], g = s.prim_gloss_pos[count];
      REQUIRE(t == std::to_string(p) + ":" + std::to_string(g));
      REQUIRE(((p == -1) == (g == -1)));
    }
    REQUIRE(count == s.frames);
    // Rest at both ends; every gloss position appears, in order.
    REQUIRE(s.prim.front() == -1);
    REQUIRE(s.prim.back() == -1);
    const size_t glosses = split_tokens(s.gloss).size();
    int last = -1;
    std::set<int> seen;
    for (int g : s.prim_gloss_pos)
      if (g >= 0) {
        REQUIRE(g >= last);
        last = g;
        seen.insert(g);
      }
    REQUIRE(seen.size() == glosses);
  }
  for (int skip : {1, 2, 3}) {
    LoadOptions opt;
    opt.skip_frames = skip;
    Split back = load_pt_split("train", dir + "/train", opt);
    REQUIRE(back.sequences.size() == split.sequences.size());
    for (size_t i = 0; i < back.sequences.size(); ++i) {
      const Sequence& b = back.sequences[i];
      const Sequence& s = split.sequences[i];
      REQUIRE(b.prim.size() == b.frames);
      REQUIRE(b.frames == (s.frames + skip - 1) / skip);
      for (size_t t = 0; t < b.frames; ++t) {
        REQUIRE(b.prim[t] == s.prim[t * skip]);
        REQUIRE(b.prim_gloss_pos[t] == s.prim_gloss_pos[t * skip]);
        REQUIRE(b.frame(t)[7] == Approx(s.frame(t * skip)[7]).margin(1e-6));
      }
    }
  }
  fs::remove_all(dir);
}

TEST_CASE("synth: the lexicon is deterministic and shares primitives across glosses", "[synth]") {
  SynthConfig cfg = quickstart();
  Lexicon a = Lexicon::shared(make_inventory(24, 5), 99, 2);
  Lexicon b = Lexicon::shared(make_inventory(24, 5), 99, 2);
  Lexicon other = Lexicon::shared(make_inventory(24, 5), 100, 2);
  std::map<int, std::set<std::string>> users;
  int differs = 0, two_parts = 0;
  for (int i = 0; i < 300; ++i) {
    const std::string g = "GLOSS" + std::to_string(i);
    GlossSign x = a.sign(g), y = b.sign(g);
    REQUIRE(x.parts.size() == y.parts.size());
    REQUIRE((x.parts.size() == 1 || x.parts.size() == 2));
    two_parts += x.parts.size() == 2;
    for (size_t k = 0; k < x.parts.size(); ++k) {
      REQUIRE(x.parts[k].id == y.parts[k].id);
      REQUIRE(x.parts[k].start.x == y.parts[k].start.x);
      REQUIRE(x.parts[k].duration == y.parts[k].duration);
      REQUIRE(x.parts[k].id < 24);
      users[x.parts[k].id].insert(g);
    }
    GlossSign z = other.sign(g);
    differs += z.parts.size() != x.parts.size() || z.parts[0].id != x.parts[0].id;
  }
  CHECK(differs > 200);   // another lexicon seed, another lexicon
  CHECK(two_parts > 50);  // 1-2 primitives per gloss
  CHECK(two_parts < 200);
  CHECK(users.size() == 24);                                           // every primitive is used ...
  for (const auto& [id, glosses] : users) CHECK(glosses.size() >= 3);  // ... by many glosses
  // The same primitive in two glosses differs only by the small per-gloss variation.
  const auto& inv = a.inventory();
  for (int i = 0; i < 50; ++i)
    for (const Primitive& p : a.sign("G" + std::to_string(i)).parts) {
      REQUIRE(norm(p.start - inv[p.id].start) < 0.03);
      REQUIRE(p.path == inv[p.id].path);
      REQUIRE(p.hands == inv[p.id].hands);
      REQUIRE(p.handshape == inv[p.id].handshape);
    }
  (void)cfg;
}

TEST_CASE("synth: the inventory covers every path and hands type", "[synth]") {
  const auto inv = make_inventory(24, 1);
  REQUIRE(inv.size() == 24);
  std::set<std::pair<int, int>> pairs;
  std::set<int> shapes, locs;
  for (const auto& p : inv) {
    pairs.insert({int(p.path), int(p.hands)});
    shapes.insert(p.handshape);
    locs.insert(p.location);
  }
  CHECK(pairs.size() == 21);  // 6 paths x (dominant, mirrored, parallel) + 3 non-dominant
  CHECK(shapes.size() == handshapes().size());
  CHECK(locs.size() == locations().size());
}

TEST_CASE("synth: the quickstart grammar pairs German text with sign-order glosses", "[synth]") {
  std::map<std::string, std::string> seen;
  for (uint64_t k = 0; k < 20000; ++k) {
    SentencePair p = weather_sentence(k);
    REQUIRE(p.text.size() > 2);
    REQUIRE(p.text.substr(p.text.size() - 2) == " .");
    for (char c : p.text) REQUIRE(!(c >= 'A' && c <= 'Z'));
    for (char c : p.gloss) REQUIRE(((c >= 'A' && c <= 'Z') || c == ' ' || c == '-' || c == '+'));
    REQUIRE(clean_phoenix_gloss(p.gloss) == p.gloss);
    seen[p.text] = p.gloss;
  }
  REQUIRE(seen.count("morgen regnet es im norden ."));
  CHECK(seen["morgen regnet es im norden ."] == "MORGEN NORD REGEN");
  REQUIRE(seen.count("heute nacht schneit es in den bergen ."));
  CHECK(seen["heute nacht schneit es in den bergen ."] == "HEUTE NACHT BERG SCHNEE");
  CHECK(seen.size() > 3000);  // enough distinct sentences for a few thousand pairs

  auto corpus = weather_corpus({300, 40, 40}, 3);
  std::set<std::string> all;
  size_t total = 0;
  for (const auto& split : corpus) {
    total += split.size();
    for (const auto& p : split) all.insert(p.text);
  }
  CHECK(corpus[0].size() == 300);
  CHECK(all.size() == total);  // no sentence in two splits
  auto again = weather_corpus({300, 40, 40}, 3);
  CHECK(again[2].back().text == corpus[2].back().text);
}

TEST_CASE("synth: the unique lexicon gives every gloss private primitives", "[synth]") {
  std::vector<std::string> vocab;
  for (int i = 0; i < 200; ++i) vocab.push_back("W" + std::to_string(i));
  Lexicon lex = Lexicon::unique(vocab, 11, 2);
  std::map<int, std::string> owner;
  for (const auto& g : vocab)
    for (const Primitive& p : lex.sign(g).parts) {
      REQUIRE(p.location == -1);  // drawn freely, not from the named inventory
      auto [it, fresh] = owner.emplace(p.id, g);
      REQUIRE((fresh || it->second == g));
      REQUIRE(p.id < lex.label_count());
    }
  CHECK(owner.size() >= vocab.size());
  CHECK_THROWS_AS(lex.sign("NOT-IN-VOCAB"), DataError);
}

TEST_CASE("synth: the writer refuses to overwrite without force and leaves no temp files", "[synth]") {
  const std::string dir = temp_dir("force");
  Split split = render_quickstart_split();
  write_pt_split(split, dir + "/train");
  CHECK_THROWS_AS(write_pt_split(split, dir + "/train"), DataError);
  CHECK_NOTHROW(write_pt_split(split, dir + "/train", true));
  for (const auto& e : fs::directory_iterator(dir))
    CHECK(e.path().string().find(".tmp") == std::string::npos);
  Split bad = split;
  bad.sequences[0].values.pop_back();
  CHECK_THROWS_AS(write_pt_split(bad, dir + "/bad"), DataError);
  CHECK_FALSE(fs::exists(dir + "/bad.skels"));
  fs::remove_all(dir);
}

TEST_CASE("synth: config keys are checked", "[synth]") {
  CHECK_THROWS_AS(config("synth: {corpus: synth-nope}"), ConfigError);
  CHECK_THROWS_AS(config("synth: {primitve: 3}"), ConfigError);
  CHECK_THROWS_AS(config("synth: {noise: -1}"), ConfigError);
  CHECK_THROWS_AS(config("synth: {sizes: {train: 0}}"), ConfigError);
  for (const char* f : {"synth_phoenix.yaml", "synth_quickstart.yaml", "synth_phoenix_unique.yaml"}) {
    INFO(f);
    ConfigNode root = ConfigNode::load_file(std::string(MOMP_SOURCE_DIR) + "/configs/" + f);
    CHECK_NOTHROW(SynthConfig::from_node(root.section("synth")));
    CHECK(root.section("data").has("train"));
  }
}

TEST_CASE("synth: synth-phoenix renders PHOENIX14T sentences near its frame counts", "[synth]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  SynthConfig cfg = config("synth: {corpus: synth-phoenix, limit: 400}");
  cfg.source = data + "/phoenix14t";
  auto sentences = source_sentences(cfg);
  REQUIRE(sentences[0].size() == 400);
  Lexicon lex = make_lexicon(cfg, sentences);
  Split train = render_split(cfg, "train", sentences[0], lex, make_signers(cfg.signers, cfg.seed));
  double frames = 0;
  size_t lo = SIZE_MAX, hi = 0;
  for (const auto& s : train.sequences) {
    frames += double(s.frames);
    lo = std::min(lo, s.frames);
    hi = std::max(hi, s.frames);
    REQUIRE(s.gloss.find("__") == std::string::npos);  // cleaned (docs/model.md, Gloss clean-up)
  }
  const double mean = frames / double(train.sequences.size());
  INFO("mean " << mean << " min " << lo << " max " << hi);
  CHECK(std::fabs(mean - 116.6) < 0.1 * 116.6);  // PHOENIX14T train mean (docs/model.md)
  CHECK(lo >= 16);
  CHECK(hi <= 475);
  // The unique control corpus over the same sentences: private labels per gloss.
  cfg.corpus = "synth-phoenix-unique";
  Lexicon uniq = make_lexicon(cfg, sentences);
  Split u = render_split(cfg, "train", sentences[0], uniq, make_signers(cfg.signers, cfg.seed));
  std::map<int, std::string> owner;
  for (const auto& s : u.sequences) {
    auto g = split_tokens(s.gloss);
    for (size_t t = 0; t < s.frames; ++t)
      if (s.prim[t] >= 0) {
        auto [it, fresh] = owner.emplace(s.prim[t], g[s.prim_gloss_pos[t]]);
        REQUIRE((fresh || it->second == g[s.prim_gloss_pos[t]]));
      }
  }
}

TEST_CASE("synth: the skeleton constants match the PHOENIX14T sample", "[synth][measure]") {
  // Re-measures the bone lengths written into skeleton.hpp (mean over all sample frames).
  MOMP_REQUIRE_SHARED_DATA(data);
  std::vector<std::pair<int, int>> body = {{0, 1}, {1, 2}, {2, 3}, {3, 4}, {4, 29}};
  std::vector<double> expect = {kHeadLength, kShoulderLength, kUpperArmLength, kForearmLength, kWristToHand};
  for (int f = 0; f < 5; ++f) {
    int first = 29 + 1 + 4 * f;
    body.push_back({29, first});
    expect.push_back(kHandBones[f][0]);
    for (int k = 0; k < 3; ++k) {
      body.push_back({first + k, first + k + 1});
      expect.push_back(kHandBones[f][k + 1]);
    }
  }
  std::vector<double> sum(body.size(), 0.0);
  size_t frames = 0;
  for (const char* split : kSplits) {
    LoadOptions opt;
    Split s = load_pt_split(split, data + "/phoenix14t_sample/" + split, opt);
    for (const auto& q : s.sequences)
      for (size_t t = 0; t < q.frames; ++t, ++frames)
        for (size_t b = 0; b < body.size(); ++b) sum[b] += dist(q.frame(t), body[b].first, body[b].second);
  }
  REQUIRE(frames == 1942);  // docs/model.md, PHOENIX14T sizes
  for (size_t b = 0; b < body.size(); ++b) {
    INFO("bone " << body[b].first << "-" << body[b].second << " measured " << sum[b] / frames);
    CHECK(sum[b] / double(frames) == Approx(expect[b]).margin(5e-4));
  }
}

TEST_CASE("synth: momp synth writes its directory whole, alone, never over foreign files", "[synth][cli]") {
  using momp::test::quoted;
  using momp::test::run_command;
  const std::string dir = temp_dir("cli");
  const std::string config = std::string(MOMP_SOURCE_DIR) + "/configs/synth_quickstart.yaml";
  const std::string synth =
      quoted(MOMP_BINARY) + " synth " + quoted(config) + " --set 'synth.sizes={train: 12, dev: 4, test: 4}'";
  auto split_bytes = [](const std::string& d) {
    std::string all;
    for (const char* split : kSplits)
      for (const char* ext : {"text", "gloss", "files", "skels", "prims"})
        all += read_all(d + "/" + split + "." + ext) + "|";
    return all;
  };
  // References for two seeds, one at a time.
  for (const char* seed : {"1", "2"}) {
    const auto r = run_command(synth + " --seed " + seed + " --out " + quoted(dir + "/ref" + seed) + " 2>&1");
    INFO(r.output);
    REQUIRE(r.status == 0);
  }
  const std::string ref1 = split_bytes(dir + "/ref1"), ref2 = split_bytes(dir + "/ref2");
  REQUIRE(ref1 != ref2);
  CHECK(fs::exists(dir + "/ref1/config.yaml"));
  CHECK(fs::exists(dir + "/ref1/" + std::string(kOutputMarker)));

  // Two writers of one directory started together: each run either wins the lock or is refused
  // naming it, and the directory holds one seed's corpus, never a mix.
  const std::string out = quoted(dir + "/both");
  auto writer = [&](const std::string& k) {
    return "(" + synth + " --seed " + k + " --out " + out + " > " + quoted(dir + "/log" + k) +
           " 2>&1; echo $? > " + quoted(dir + "/rc" + k) + ")";
  };
  const auto r = run_command(writer("1") + " & " + writer("2") + " & wait");
  REQUIRE(r.status == 0);
  for (const char* k : {"1", "2"}) {
    const std::string rc = read_all(dir + "/rc" + k), log = read_all(dir + "/log" + k);
    INFO("writer " << k << ": exit " << rc << log);
    CHECK((rc == "0\n" || (rc == "1\n" && log.find("another writer holds it") != std::string::npos)));
  }
  CHECK((read_all(dir + "/rc1") == "0\n" || read_all(dir + "/rc2") == "0\n"));
  const std::string both = split_bytes(dir + "/both");
  CHECK((both == ref1 || both == ref2));
  const std::string seed_line = both == ref1 ? "seed: 1" : "seed: 2";
  CHECK(read_all(dir + "/both/config.yaml").find(seed_line) != std::string::npos);

  // Our own output is replaced without --force; a failure half-way leaves it as it was.
  CHECK(run_command(synth + " --seed 1 --out " + out + " 2>&1").status == 0);
  const auto failed = run_command(synth + " --out " + out + " --set synth.corpus=synth-phoenix" +
                                  " --set synth.source=/nonexistent 2>&1");
  CHECK(failed.status == 1);
  CHECK(failed.output.find("momp import-phoenix") != std::string::npos);  // how to make the sentences
  CHECK(split_bytes(dir + "/both") == ref1);

  // A directory holding a file momp did not write is refused, then replaced with --force.
  fs::create_directories(dir + "/foreign");
  std::ofstream(dir + "/foreign/notes.txt") << "mine";
  const auto refused = run_command(synth + " --out " + quoted(dir + "/foreign") + " 2>&1");
  CHECK(refused.status == 1);
  CHECK(refused.output.find("notes.txt") != std::string::npos);
  CHECK(refused.output.find("--force") != std::string::npos);
  CHECK(fs::exists(dir + "/foreign/notes.txt"));
  CHECK(run_command(synth + " --out " + quoted(dir + "/foreign") + " --force 2>&1").status == 0);
  CHECK_FALSE(fs::exists(dir + "/foreign/notes.txt"));
  CHECK(split_bytes(dir + "/foreign") == ref1);

  // Nothing but the outputs: no staging, set-aside or lock siblings.
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_directory()) names.insert(e.path().filename().string());
  CHECK(names == std::set<std::string>{"both", "foreign", "ref1", "ref2"});
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    CHECK((e.is_directory() || n.rfind("log", 0) == 0 || n.rfind("rc", 0) == 0));
  }
  fs::remove_all(dir);
}

TEST_CASE(
    "synth: the data: section, the prefixes, --seed and --threads are checked before anything is written",
    "[synth][cli][inputs]") {
  using momp::test::quoted;
  using momp::test::run_command;
  const std::string dir = temp_dir("checks");
  const std::string config = std::string(MOMP_SOURCE_DIR) + "/configs/synth_quickstart.yaml";
  const std::string out = dir + "/out";
  const std::string synth = quoted(MOMP_BINARY) + " synth " + quoted(config) + " --out " + quoted(out) +
                            " --set 'synth.sizes={train: 4, dev: 2, test: 2}' ";
  auto refused = [&](const std::string& args, const std::string& message) {
    const auto r = run_command(synth + args + " 2>&1");
    INFO(args << ": " << r.output);
    CHECK(r.status != 0);
    CHECK_THAT(r.output, Catch::Contains(message));
    CHECK_FALSE(fs::exists(out));
  };
  // The data: section --out copies into out/config.yaml is read as `momp data` will read it.
  refused("--set data.skip_frames=0", "key 'data.skip_frames': expected an integer in [1, 1000], got '0'");
  refused("--set data.bogus=1", "key 'data.bogus': unknown key");
  refused("--set data.src=video", "key 'data.src': expected text or gloss");
  // Empty, hidden and shared prefixes (dot-files and merged splits before).
  refused("--set 'data.train=\"\"'", "key 'data.train': expected a path prefix, got an empty string");
  refused("--set data.train=data/", "key 'data.train': expected a file prefix");
  refused("--set data.train=data/.x", "key 'data.train': the prefix '.x' would write hidden files");
  refused("--set data.dev=data/synth_quickstart/train",
          "key 'data.dev': 'data/synth_quickstart/train' is also "
          "the train prefix");
  refused("--set data.train=a/x --set data.dev=b/x", "key 'data.dev': two splits share the basename 'x'");
  // Negative --seed and --threads were ignored before.
  refused("--seed -5", "--seed: Value -5 not in range");
  refused("--threads -2", "--threads: Value -2 not in range");
  CHECK(run_command(synth + "--seed 3 --threads 1 2>&1").status == 0);
  CHECK(fs::exists(out + "/train.skels"));
  fs::remove_all(dir);
}
