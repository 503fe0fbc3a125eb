// PT-format loader, PHOENIX gloss clean-up, vocabularies, data: config, padding and the
// `momp data` command (docs/model.md, Data; docs/design.md, Vocabularies and corpus files).
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/error.hpp"
#include "experiments/data/batching.hpp"
#include "experiments/data/corpus_stats.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/data/gloss_clean.hpp"
#include "experiments/data/pt_loader.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "experiments/data/vocabulary.hpp"
#include "test_support.hpp"

using namespace momp;
namespace fs = std::filesystem;

namespace {

/// A fresh directory under the system temp dir, removed with the object.
struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() /
           ("momp_test_data_" + std::to_string(::getpid()) + "_" + std::to_string(counter()++));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  static int& counter() {
    static int c = 0;
    return c;
  }
  std::string prefix(const std::string& name = "x") const { return (path / name).string(); }
};

void write_file(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

/// A frame line of `frames` frames: joint value k of frame t is (t * 151 + k) * 1e-5 + 0.01,
/// the counter is round(t / frames, 4).
std::string skels_line(size_t frames) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  for (size_t t = 0; t < frames; ++t)
    for (int k = 0; k < kFrameValues; ++k) {
      if (t || k) s << ' ';
      if (k == kJointValues) {
        s.precision(4);
        s << std::round(double(t) / double(frames) * 1e4) / 1e4;
      } else {
        s.precision(5);
        s << double(t * kFrameValues + k) * 1e-5 + 0.01;
      }
    }
  return s.str();
}

/// Writes a small corpus: one sequence per entry of `frames`, text "w0 w1 ..." of `words[i]`
/// tokens, gloss "G0 G1 ...".
void write_corpus(const std::string& prefix, const std::vector<size_t>& frames,
                  const std::vector<size_t>& words) {
  std::string text, gloss, files, skels;
  for (size_t i = 0; i < frames.size(); ++i) {
    for (size_t w = 0; w < words[i]; ++w) {
      text += (w ? " w" : "w") + std::to_string(w);
      gloss += (w ? " G" : "G") + std::to_string(w);
    }
    text += "\n";
    gloss += "\n";
    files += "seq-" + std::to_string(i) + "\n";
    skels += skels_line(frames[i]) + "\n";
  }
  write_file(prefix + ".text", text);
  write_file(prefix + ".gloss", gloss);
  write_file(prefix + ".files", files);
  write_file(prefix + ".skels", skels);
}

std::vector<std::string> read_all_lines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> out;
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

/// The DataError message of `f`, "" when nothing is thrown.
std::string data_error(const std::function<void()>& f) {
  try {
    f();
  } catch (const DataError& e) {
    return e.what();
  }
  return "";
}

std::string config_error(const std::string& yaml) {
  try {
    DataConfig::from_config(ConfigNode::load_string(yaml, "cfg.yaml"));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

const size_t kSampleFrames[3][5] = {
    {86, 126, 168, 185, 71}, {42, 111, 148, 142, 93}, {181, 150, 198, 130, 111}};  // docs/model.md
const char* kSplits[3] = {"train", "dev", "test"};

}  // namespace

// ---- gloss clean-up (docs/model.md, Gloss clean-up) ----

TEST_CASE("clean_phoenix_gloss applies the five gloss clean-up rules (docs/model.md)", "[data]") {
  // 1: markers and __X__ tokens.
  CHECK(clean_phoenix_gloss("__ON__ LIEB ZUSCHAUER ABEND __OFF__") == "LIEB ZUSCHAUER ABEND");
  CHECK(clean_phoenix_gloss("REGEN__LEFTHAND__ __PU__ __??FALSCH:AUSSPRACHE__ SONNE") == "REGEN SONNE");
  CHECK(clean_phoenix_gloss("__EMOTION__ __EPENTHESIS__") == "");
  // 2: prefixes, -PLUSPLUS, RAUM.
  CHECK(clean_phoenix_gloss("loc-NORD cl-KOMMEN neg-cl-KOMMEN") == "NORD KOMMEN neg-KOMMEN");
  CHECK(clean_phoenix_gloss("REGEN-PLUSPLUS loc-ORT-PLUSPLUS") == "REGEN ORT");
  CHECK(clean_phoenix_gloss("NORDRAUM SUEDWESTRAUM RAUM loc-RAUM") == "NORD SUEDWEST RAUM");
  // 3: WIE AUSSEHEN.
  CHECK(clean_phoenix_gloss("JETZT WETTER WIE AUSSEHEN") == "JETZT WETTER WIE-AUSSEHEN");
  // 4: spelled words.
  CHECK(clean_phoenix_gloss("ORT G U NN E R KOMMEN") == "ORT G+U+NN+E+R KOMMEN");
  CHECK(clean_phoenix_gloss("SCH U ABER") == "SCH+U ABER");
  CHECK(clean_phoenix_gloss("A B") == "A+B");
  CHECK(clean_phoenix_gloss("NN NN") == "NN");  // NN never joins NN; then collapsed
  CHECK(clean_phoenix_gloss("REGEN A") == "REGEN A");
  // 5: repeats collapse, after stripping.
  CHECK(clean_phoenix_gloss("REGEN REGEN loc-REGEN SONNE REGEN") == "REGEN SONNE REGEN");
  // Whitespace and idempotence.
  CHECK(clean_phoenix_gloss("  A\tB  ") == "A+B");
  CHECK(clean_phoenix_gloss(clean_phoenix_gloss("loc-NORD G U NN E R")) == "NORD G+U+NN+E+R");
}

TEST_CASE("cleaned PHOENIX14T gloss vocabularies have 1086 / 393 / 411 types", "[data]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  const std::map<std::string, size_t> expected = {{"train", 1086}, {"dev", 393}, {"test", 411}};
  for (const auto& [split, types] : expected) {
    std::set<std::string> seen;
    for (const auto& line : read_lines(data + "/phoenix14t/" + split + ".gloss", true))
      for (const auto& t : split_tokens(line)) seen.insert(t);
    INFO(split);
    CHECK(seen.size() == types);
  }
}

TEST_CASE("cleaning the raw PHOENIX14T lines gives the sample's .gloss lines", "[data]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  for (const char* split : kSplits) {
    auto raw_text = read_lines(data + "/phoenix14t/" + std::string(split) + ".text", false);
    auto raw_gloss = read_lines(data + "/phoenix14t/" + std::string(split) + ".gloss", false);
    auto text = read_lines(data + "/phoenix14t_sample/" + std::string(split) + ".text", false);
    auto gloss = read_lines(data + "/phoenix14t_sample/" + std::string(split) + ".gloss", false);
    REQUIRE(text.size() == 5);
    for (size_t i = 0; i < text.size(); ++i) {
      auto it = std::find(raw_text.begin(), raw_text.end(), text[i]);
      REQUIRE(it != raw_text.end());
      INFO(split << " line " << i + 1);
      CHECK(clean_phoenix_gloss(raw_gloss[size_t(it - raw_text.begin())]) == gloss[i]);
      CHECK(clean_phoenix_gloss(gloss[i]) == gloss[i]);
    }
  }
}

// ---- loader on the shared sample ----

TEST_CASE("loading the PT sample: frame counts, +1e-8 offset, counter, ids", "[data]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  for (int s = 0; s < 3; ++s) {
    std::string prefix = data + "/phoenix14t_sample/" + kSplits[s];
    LoadReport rep;
    Split split = load_pt_split(kSplits[s], prefix, LoadOptions{}, &rep);
    REQUIRE(split.sequences.size() == 5);
    CHECK(rep.lines == 5);
    CHECK(rep.has_text);
    CHECK(rep.has_gloss);
    CHECK(rep.has_files);
    CHECK_FALSE(rep.has_prims);
    auto ids = read_all_lines(prefix + ".files");
    auto gloss = read_all_lines(prefix + ".gloss");
    for (size_t i = 0; i < 5; ++i) {
      const Sequence& q = split.sequences[i];
      INFO(kSplits[s] << " sequence " << i);
      CHECK(q.frames == kSampleFrames[s][i]);
      CHECK(q.values.size() == q.frames * kFrameValues);
      CHECK(q.id == ids[i]);
      CHECK(q.gloss == gloss[i]);
      CHECK(q.id.rfind(std::string(kSplits[s]) + "/", 0) == 0);
      for (size_t t = 0; t < q.frames; ++t) {
        const float* f = q.frame(t);
        // Neck (joint 1) is stored as exact zeros: 1e-8 after loading.
        for (int a = 3; a < 6; ++a) REQUIRE(f[a] == static_cast<float>(0.0 + 1e-8));
        // Counter round(t/N, 4) (+1e-8).
        double expect = std::round(double(t) / double(q.frames) * 1e4) / 1e4;
        REQUIRE(std::fabs(double(f[kJointValues]) - expect) < 1e-6);
        for (int k = 0; k < kFrameValues; ++k) REQUIRE(f[k] != 0.0f);  // no real value reads as padding
      }
      CHECK(q.frame(q.frames - 1)[kJointValues] < 1.0f);
    }
  }
  // The first value of train, "-0.00565", plus the offset.
  Split train = load_pt_split("train", data + "/phoenix14t_sample/train", LoadOptions{});
  CHECK(train.sequences[0].values[0] == static_cast<float>(-0.00565 + 1e-8));
  CHECK(train.sequences[0].text.rfind("und nun die wettervorhersage", 0) == 0);
}

TEST_CASE("skip_frames keeps frames 0, k, 2k, ...", "[data]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  std::string prefix = data + "/phoenix14t_sample/train";
  Split full = load_pt_split("train", prefix, LoadOptions{});
  for (int k : {2, 3}) {
    LoadOptions o;
    o.skip_frames = k;
    Split sub = load_pt_split("train", prefix, o);
    for (size_t i = 0; i < 5; ++i) {
      const Sequence &a = full.sequences[i], &b = sub.sequences[i];
      INFO("k=" << k << " sequence " << i);
      REQUIRE(b.frames == (a.frames + size_t(k) - 1) / size_t(k));
      for (size_t t = 0; t < b.frames; ++t)
        REQUIRE(std::equal(b.frame(t), b.frame(t) + kFrameValues, a.frame(t * size_t(k))));
    }
  }
}

TEST_CASE("max_sent_length filters train on frames and source tokens", "[data]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  LoadOptions o;
  o.max_sent_length = 100;
  o.length_filter = true;
  LoadReport rep;
  Split train = load_pt_split("train", data + "/phoenix14t_sample/train", o, &rep);
  REQUIRE(train.sequences.size() == 2);  // 86 and 71 frames are <= 100
  CHECK(train.sequences[0].frames == 86);
  CHECK(train.sequences[1].frames == 71);
  CHECK(rep.dropped_long == 3);
  // skip_frames halves the frames before the filter: 185 -> 93 passes.
  o.skip_frames = 2;
  CHECK(load_pt_split("train", data + "/phoenix14t_sample/train", o).sequences.size() == 5);

  // Source tokens: 3 sequences of 3 frames with 2, 5, 3 words; the limit 4 drops the second.
  TempDir dir;
  write_corpus(dir.prefix(), {3, 3, 3}, {2, 5, 3});
  LoadOptions t;
  t.max_sent_length = 4;
  t.length_filter = true;
  Split s = load_pt_split("train", dir.prefix(), t, &rep);
  REQUIRE(s.sequences.size() == 2);
  CHECK(s.sequences[0].id == "seq-0");
  CHECK(s.sequences[1].id == "seq-2");
  CHECK(rep.dropped_long == 1);
  // The same limit on gloss sources, and no filter without length_filter (dev/test).
  t.src = "gloss";
  CHECK(load_pt_split("train", dir.prefix(), t).sequences.size() == 2);
  t.length_filter = false;
  CHECK(load_pt_split("dev", dir.prefix(), t).sequences.size() == 3);
  // DataConfig turns the filter on for train only.
  DataConfig cfg;
  CHECK(cfg.load_options("train").length_filter);
  CHECK_FALSE(cfg.load_options("dev").length_filter);
  CHECK_FALSE(cfg.load_options("test").length_filter);
}

// ---- malformed input ----

TEST_CASE("malformed PT files raise DataError naming file and line", "[data]") {
  TempDir dir;
  const std::string p = dir.prefix();
  auto load = [&] { load_pt_split("train", p, LoadOptions{}); };
  auto reset = [&] { write_corpus(p, {3, 4, 2}, {2, 3, 1}); };
  auto set_skels_line = [&](size_t line, const std::string& content) {
    auto lines = read_all_lines(p + ".skels");
    lines[line - 1] = content;
    std::string all;
    for (const auto& l : lines) all += l + "\n";
    write_file(p + ".skels", all);
  };

  reset();
  REQUIRE(data_error(load).empty());

  SECTION("value count not a multiple of 151") {
    set_skels_line(2, skels_line(4) + " 0.5 0.25");
    std::string e = data_error(load);
    CHECK_THAT(e, Catch::Contains(p + ".skels:2:"));
    CHECK_THAT(e, Catch::Contains("606 values is not a multiple of 151"));
  }
  SECTION("a non-number") {
    std::string line = skels_line(2);
    set_skels_line(3, line.replace(line.find(' '), 1, " abc "));
    std::string e = data_error(load);
    CHECK_THAT(e, Catch::Contains(p + ".skels:3:"));
    CHECK_THAT(e, Catch::Contains("'abc'"));
    CHECK_THAT(e, Catch::Contains("is not a number"));
  }
  SECTION("a number with trailing garbage") {
    set_skels_line(1, "0.1x " + skels_line(3).substr(skels_line(3).find(' ') + 1));
    CHECK_THAT(data_error(load), Catch::Contains(p + ".skels:1: value 1 ('0.1x') is not a number"));
  }
  SECTION("NaN and Inf") {
    for (const char* bad : {"nan", "NaN", "inf", "-Infinity", "1e999"}) {
      std::string line = skels_line(2);
      set_skels_line(2, "0.5 " + std::string(bad) + line.substr(line.find(' ', line.find(' ') + 1)));
      std::string e = data_error(load);
      INFO(bad);
      CHECK_THAT(e, Catch::Contains(p + ".skels:2: value 2"));
      CHECK((e.find("is NaN") != std::string::npos || e.find("Inf") != std::string::npos));
    }
  }
  SECTION("a file with more lines") {
    write_file(p + ".text", "a b\nc d e\nf\nextra line\n");
    std::string e = data_error(load);
    CHECK_THAT(e, Catch::Contains(p + ".text: has 4 lines"));
    CHECK_THAT(e, Catch::Contains(p + ".skels has 3"));
  }
  SECTION("a file with fewer lines") {
    write_file(p + ".files", "seq-0\nseq-1\n");
    std::string e = data_error(load);
    CHECK_THAT(e, Catch::Contains(p + ".files: has 2 lines"));
    CHECK_THAT(e, Catch::Contains(p + ".skels has more (line 3)"));
  }
  SECTION("an empty split") {
    write_corpus(p, {}, {});
    CHECK_THAT(data_error(load), Catch::Contains(p + ".skels: split 'train' is empty (0 lines)"));
    // Lines with no or one value are skipped as in PT, which can also leave nothing.
    write_file(p + ".skels", "\n0.5\n");
    write_file(p + ".text", "a\nb\n");
    write_file(p + ".gloss", "A\nB\n");
    write_file(p + ".files", "s0\ns1\n");
    CHECK_THAT(data_error(load), Catch::Contains("is empty (2 lines, 2 without frames)"));
  }
  SECTION("a line with one value is skipped, as PT does") {
    set_skels_line(2, "garbage");
    LoadReport rep;
    Split s = load_pt_split("train", p, LoadOptions{}, &rep);
    CHECK(s.sequences.size() == 2);
    CHECK(rep.skipped_empty == 1);
    CHECK(s.sequences[1].id == "seq-2");
  }
  SECTION("a length filter that drops everything") {
    LoadOptions o;
    o.max_sent_length = 1;
    o.length_filter = true;
    CHECK_THAT(data_error([&] { load_pt_split("train", p, o); }),
               Catch::Contains("3 longer than max_sent_length 1"));
  }
  SECTION("a missing file") {
    for (const char* ext : {"skels", "text", "gloss", "files"}) {
      reset();
      fs::remove(p + "." + ext);
      INFO(ext);
      CHECK_THAT(data_error(load), Catch::Contains(p + "." + ext + ": cannot open"));
    }
    // .text is optional when the source is the gloss file.
    reset();
    fs::remove(p + ".text");
    LoadOptions g;
    g.src = "gloss";
    CHECK(load_pt_split("train", p, g).sequences.size() == 3);
  }
  SECTION("CRLF line ends and a missing final newline are accepted") {
    std::string skels = skels_line(3) + "\r\n" + skels_line(4) + "\r\n" + skels_line(2);
    write_file(p + ".skels", skels);
    write_file(p + ".text", "a b\r\nc d e\r\nf");
    Split s = load_pt_split("train", p, LoadOptions{});
    REQUIRE(s.sequences.size() == 3);
    CHECK(s.sequences[0].text == "a b");
    CHECK(s.sequences[2].frames == 2);
    LoadOptions counted;  // counting the values sees the same line ends
    counted.parse_values = false;
    Split c = load_pt_split("train", p, counted);
    REQUIRE(c.sequences.size() == 3);
    CHECK(c.sequences[1].frames == 4);
    CHECK(c.sequences[2].frames == 2);
  }
}

TEST_CASE(".prims labels: parsed, subsampled like frames, validated", "[data]") {
  TempDir dir;
  const std::string p = dir.prefix();
  write_corpus(p, {4, 3}, {2, 2});
  write_file(p + ".prims", "-1:-1 3:0 3:0 5:1\n2:1 -1:-1 -1:-1\n");
  Split s = load_pt_split("train", p, LoadOptions{});
  REQUIRE(s.sequences.size() == 2);
  CHECK(s.sequences[0].prim == std::vector<int>{-1, 3, 3, 5});
  CHECK(s.sequences[0].prim_gloss_pos == std::vector<int>{-1, 0, 0, 1});
  CHECK(s.sequences[1].prim == std::vector<int>{2, -1, -1});

  LoadOptions k2;
  k2.skip_frames = 2;
  Split h = load_pt_split("train", p, k2);
  CHECK(h.sequences[0].prim == std::vector<int>{-1, 3});
  CHECK(h.sequences[0].prim_gloss_pos == std::vector<int>{-1, 0});
  CHECK(h.sequences[1].prim == std::vector<int>{2, -1});
  CHECK(h.sequences[1].frames == 2);

  auto load = [&] { load_pt_split("train", p, LoadOptions{}); };
  write_file(p + ".prims", "-1:-1 3:0 3:0\n2:1 -1:-1 -1:-1\n");
  CHECK_THAT(data_error(load), Catch::Contains(p + ".prims:1: 3 primitive labels for 4 skeleton frames"));
  write_file(p + ".prims", "-1:-1 3:0 3:0 5:1\n2:1 x -1:-1\n");
  CHECK_THAT(data_error(load), Catch::Contains(p + ".prims:2: frame 2: 'x' is not primitive:glosspos"));
  write_file(p + ".prims", "-1:-1 3:0 3:0 5:2\n2:1 -1:-1 -1:-1\n");
  CHECK_THAT(data_error(load),
             Catch::Contains(p + ".prims:1: frame 4: gloss position 2 is past the 2 glosses"));
  write_file(p + ".prims", "-1:-1 3:0 3:0 5:1\n");
  CHECK_THAT(data_error(load), Catch::Contains(p + ".prims: has 1 lines"));
}

TEST_CASE("gloss_cleanup: PT-format glosses load as written by default, cleaned with phoenix", "[data]") {
  TempDir dir;
  const std::string p = dir.prefix();
  write_corpus(p, {3, 3}, {1, 1});
  write_file(p + ".gloss", "REGEN REGEN SONNE\nA A B\n");
  Split as_written = load_pt_split("train", p, LoadOptions{});
  CHECK(as_written.sequences[0].gloss == "REGEN REGEN SONNE");  // PT keeps repeated neighbours
  CHECK(as_written.sequences[1].gloss == "A A B");
  LoadOptions phoenix;
  phoenix.gloss_cleanup = GlossCleanup::phoenix;
  Split cleaned = load_pt_split("train", p, phoenix);
  CHECK(cleaned.sequences[0].gloss == "REGEN SONNE");
  CHECK(cleaned.sequences[1].gloss == "A+A+B");  // single letters join as spelling (rule 4)

  // The data: key reaches the loader and the vocabularies.
  // dev reads a copy: two splits on one prefix are refused.
  for (const char* ext : {".text", ".gloss", ".files", ".skels"})
    std::filesystem::copy_file(p + ext, p + "_dev" + ext, std::filesystem::copy_options::overwrite_existing);
  const std::string yaml = "data:\n  train: " + p + "\n  dev: " + p + "_dev\n  test: " + p + "_test\n";
  DataConfig none = DataConfig::from_config(ConfigNode::load_string(yaml, "cfg.yaml"));
  DataConfig clean =
      DataConfig::from_config(ConfigNode::load_string(yaml + "  gloss_cleanup: phoenix\n", "cfg.yaml"));
  CHECK(none.load("dev").sequences[0].gloss == "REGEN REGEN SONNE");
  CHECK(clean.load("dev").sequences[0].gloss == "REGEN SONNE");
  CHECK(load_run_vocabularies(none).gloss.contains("A"));
  CHECK(load_run_vocabularies(clean).gloss.tokens() ==
        std::vector<std::string>{"<si>", "<unk>", "<pad>", "A+A+B", "REGEN", "SONNE"});

  // .prims gloss positions index the line as loaded: position 2 is the third gloss of
  // "REGEN REGEN SONNE" but past the end of its cleaned form.
  write_file(p + ".prims", "0:0 0:1 1:2\n2:0 2:1 3:2\n");
  CHECK(load_pt_split("train", p, LoadOptions{}).sequences[0].prim_gloss_pos == std::vector<int>{0, 1, 2});
  CHECK_THAT(
      data_error([&] { load_pt_split("train", p, phoenix); }),
      Catch::Contains(
          p + ".prims:1: frame 3: gloss position 2 is past the 2 glosses of the gloss line as loaded"));
}

// ---- vocabularies ----

TEST_CASE("vocabulary layout, ordering, encoding and files", "[data]") {
  std::vector<std::string> lines = {"b a c", "a b", "a d", "c"};  // a:3 b:2 c:2 d:1
  Vocabulary src = Vocabulary::build(Vocabulary::Kind::source, lines);
  CHECK(src.tokens() == std::vector<std::string>{"<unk>", "<pad>", "<s>", "</s>", "a", "b", "c", "d"});
  CHECK(src.unk() == 0);
  CHECK(src.pad() == 1);
  CHECK(src.bos() == 2);
  CHECK(src.eos() == 3);
  CHECK(src.encode("a zz d") == std::vector<int32_t>{4, 0, 7, 3});  // unknown -> <unk>, </s> appended

  Vocabulary gloss = Vocabulary::build(Vocabulary::Kind::gloss, {"B A", "A C", "C"});
  CHECK(gloss.tokens() == std::vector<std::string>{"<si>", "<unk>", "<pad>", "A", "C", "B"});
  CHECK(gloss.blank() == 0);
  CHECK(gloss.unk() == 1);
  CHECK(gloss.pad() == 2);
  CHECK(gloss.encode("A Q B") == std::vector<int32_t>{3, 1, 5});  // no BOS/EOS
  CHECK(gloss.decode({0, 3, 5}) == "<si> A B");

  CHECK(Vocabulary::build(Vocabulary::Kind::source, lines, 2).size() == 4 + 3);  // min_freq drops d

  TempDir dir;
  std::string path = dir.prefix("vocab.txt");
  src.save(path);
  CHECK(read_all_lines(path).size() == src.size());
  Vocabulary back = Vocabulary::load(path, Vocabulary::Kind::source);
  CHECK(back.tokens() == src.tokens());
  // A file without specials gets them prepended (JoeyNMT); PT's src_vocab.txt lists them.
  write_file(path, "x\ny\n");
  CHECK(Vocabulary::load(path, Vocabulary::Kind::gloss).tokens() ==
        std::vector<std::string>{"<si>", "<unk>", "<pad>", "x", "y"});
  write_file(path, "x\ny\nx\n");
  CHECK_THAT(data_error([&] { Vocabulary::load(path, Vocabulary::Kind::source); }),
             Catch::Contains(path + ":3: token 'x' repeats"));
  write_file(path, "x\n\ny\n");
  CHECK_THAT(data_error([&] { Vocabulary::load(path, Vocabulary::Kind::source); }),
             Catch::Contains(path + ":2: expected one token per line"));
  write_file(path, "x\n<unk>\n");
  CHECK_THAT(data_error([&] { Vocabulary::load(path, Vocabulary::Kind::source); }),
             Catch::Contains(path + ":2: special '<unk>' out of place"));
  CHECK_THAT(data_error([&] { Vocabulary::load(dir.prefix("none.txt"), Vocabulary::Kind::source); }),
             Catch::Contains("cannot open"));
}

TEST_CASE("PHOENIX14T train vocabularies: text 2888 + 4, gloss 1086 + 3", "[data]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  Vocabulary text =
      Vocabulary::build(Vocabulary::Kind::source, read_lines(data + "/phoenix14t/train.text", false));
  CHECK(text.size() == 2892);
  CHECK(text.token(4) == ".");  // every sentence ends with " ."
  Vocabulary gloss =
      Vocabulary::build(Vocabulary::Kind::gloss, read_lines(data + "/phoenix14t/train.gloss", true));
  CHECK(gloss.size() == 1089);
  CHECK(gloss.size() - gloss.specials() == 1086);
  CHECK_FALSE(gloss.contains("__ON__"));
  // G2P uses the cleaned glosses as the source: 1086 + 4.
  CHECK(Vocabulary::build(Vocabulary::Kind::source, read_lines(data + "/phoenix14t/train.gloss", true))
            .size() == 1090);
}

TEST_CASE("run vocabularies come from the train sequences the length filter keeps, as in PT", "[data]") {
  TempDir dir;
  const std::string train = dir.prefix("train");
  // t2 is dropped by its 8 frames, t3 by its 6 words (max_sent_length 5); each holds a word and
  // a gloss no kept sequence has.
  write_file(train + ".text",
             "regen heute\nsonne heute\nregen selten\nschnee kommt heute und morgen wieder\n");
  write_file(train + ".gloss", "REGEN HEUTE\nSONNE HEUTE\nREGEN SELTEN\nSCHNEE\n");
  write_file(train + ".files", "t0\nt1\nt2\nt3\n");
  write_file(train + ".skels",
             skels_line(3) + "\n" + skels_line(4) + "\n" + skels_line(8) + "\n" + skels_line(3) + "\n");
  auto config = [&](const std::string& extra) {
    return DataConfig::from_config(ConfigNode::load_string("data:\n  train: " + train + "\n  dev: " + train +
                                                               "_dev\n  test: " + train + "_test" +
                                                               "\n  max_sent_length: 5\n" + extra,
                                                           "cfg.yaml"));
  };
  const DataConfig cfg = config("");
  RunVocabularies v = load_run_vocabularies(cfg);
  CHECK(v.source.tokens() ==
        std::vector<std::string>{"<unk>", "<pad>", "<s>", "</s>", "heute", "regen", "sonne"});
  CHECK(v.gloss.tokens() == std::vector<std::string>{"<si>", "<unk>", "<pad>", "HEUTE", "REGEN", "SONNE"});
  CHECK_THAT(v.origin, Catch::Contains("the 2 sequences of " + train));
  // The loaded train split gives the same tables without reading the files again.
  Split loaded = cfg.load("train");
  REQUIRE(loaded.sequences.size() == 2);
  RunVocabularies w = load_run_vocabularies(cfg, loaded);
  CHECK(w.source.tokens() == v.source.tokens());
  CHECK(w.gloss.tokens() == v.gloss.tokens());
  // skip_frames applies before the filter: t2's 8 frames keep 4.
  CHECK(load_run_vocabularies(config("  skip_frames: 2\n")).gloss.contains("SELTEN"));
  // With glosses as the source, t3's source is 1 token and it stays.
  RunVocabularies g = load_run_vocabularies(config("  src: gloss\n"));
  CHECK(g.source.contains("SCHNEE"));
  CHECK(g.gloss.contains("SCHNEE"));
  CHECK_FALSE(g.source.contains("SELTEN"));

  // The cheap path counts values instead of parsing them: same frames, no values, and a count
  // that is not a multiple of 151 is still an error.
  LoadOptions counted = cfg.load_options("train");
  counted.parse_values = false;
  Split c = load_pt_split("train", train, counted);
  REQUIRE(c.sequences.size() == 2);
  CHECK(c.sequences[1].frames == 4);
  CHECK(c.sequences[1].values.empty());
  write_file(train + ".skels",
             skels_line(3) + "\n" + skels_line(4) + " 0.5\n" + skels_line(8) + "\n" + skels_line(3) + "\n");
  CHECK_THAT(data_error([&] { load_pt_split("train", train, counted); }),
             Catch::Contains(train + ".skels:2: 605 values is not a multiple of 151"));

  // With both vocabulary files set no corpus file is read.
  v.source.save(dir.prefix("src.txt"));
  v.gloss.save(dir.prefix("gloss.txt"));
  fs::remove(train + ".skels");
  RunVocabularies files = load_run_vocabularies(
      config("  src_vocab: " + dir.prefix("src.txt") + "\n  gloss_vocab: " + dir.prefix("gloss.txt") + "\n"));
  CHECK(files.source.tokens() == v.source.tokens());
  CHECK_THAT(
      data_error([&] { load_run_vocabularies(config("  src_vocab: " + dir.prefix("src.txt") + "\n")); }),
      Catch::Contains(train + ".skels: cannot open"));
}

// ---- malformed inputs (issue 14) ----

TEST_CASE("data: values outside float range, directories for files and splits on one prefix are refused",
          "[data][inputs]") {
  TempDir dir;
  const std::string p = dir.prefix("train");
  write_corpus(p, {3, 2}, {2, 3});
  auto load = [&] { load_pt_split("train", p, LoadOptions{}); };
  REQUIRE(data_error(load).empty());
  // 1e39 is a double but Inf as a float (the statistics printed inf before).
  std::string line = skels_line(2);
  line.replace(0, line.find(' '), "1e39");
  write_file(p + ".skels", skels_line(3) + "\n" + line + "\n");
  CHECK_THAT(data_error(load), Catch::Contains(p + ".skels:2: value 1 ('1e39') is outside float range"));
  line = skels_line(2);
  line.replace(0, line.find(' '), "-3.5e38");
  write_file(p + ".skels", skels_line(3) + "\n" + line + "\n");
  CHECK_THAT(data_error(load), Catch::Contains(p + ".skels:2: value 1 ('-3.5e38') is outside float range"));
  write_corpus(p, {3, 2}, {2, 3});

  // A directory where a file belongs: the loader names it, the data: reader names its key.
  fs::remove(p + ".gloss");
  fs::create_directory(p + ".gloss");
  CHECK_THAT(data_error(load), Catch::Contains(p + ".gloss: is a directory, expected a file"));
  const std::string yaml =
      "data:\n  train: " + p + "\n  dev: " + dir.prefix("dev") + "\n  test: " + dir.prefix("test") + "\n";
  CHECK_THAT(config_error(yaml), Catch::Contains("cfg.yaml:2: key 'data.train': '" + p +
                                                 ".gloss' is a directory, expected a file"));
  CHECK_THAT(config_error(yaml + "  src_vocab: " + dir.path.string() + "\n"),
             Catch::Contains("cfg.yaml:5: key 'data.src_vocab'") && Catch::Contains("is a directory"));
  CHECK_THAT(data_error([&] { Vocabulary::load(dir.path.string(), Vocabulary::Kind::source); }),
             Catch::Contains(dir.path.string() + ": is a directory"));
  CHECK_THROWS_WITH(ConfigNode::load_file(dir.path.string()),
                    Catch::Contains(dir.path.string() + ": is a directory, expected a YAML config file"));

  // Two splits on one prefix (also after normalisation) would read the same files.
  CHECK_THAT(config_error("data:\n  train: a/train\n  dev: a/train\n  test: a/test\n"),
             Catch::Contains("cfg.yaml:3: key 'data.dev': 'a/train' is also the train prefix"));
  CHECK_THAT(config_error("data:\n  train: a/train\n  dev: a/dev\n  test: ./a/../a/dev\n"),
             Catch::Contains("cfg.yaml:4: key 'data.test'") && Catch::Contains("also the dev prefix"));
  CHECK(config_error("data:\n  train: a/train\n  dev: a/train2\n  test: a/test\n").empty());
}

// ---- data: config ----

TEST_CASE("data: config reader: defaults, validation, errors naming file:line:key", "[data]") {
  DataConfig c = DataConfig::from_config(
      ConfigNode::load_string("data:\n  train: a/train\n  dev: a/dev\n  test: a/test\n", "cfg.yaml"));
  CHECK(c.src == "text");
  CHECK(c.trg == "skels");
  CHECK(c.files == "files");
  CHECK(c.gloss == "gloss");
  CHECK(c.skip_frames == 1);
  CHECK(c.max_sent_length == 300);
  CHECK(c.src_vocab.empty());
  CHECK(c.gloss_cleanup == GlossCleanup::none);
  CHECK(c.prefix("dev") == "a/dev");

  const std::string ok = "data:\n  train: t\n  dev: d\n  test: x\n";
  CHECK_THAT(config_error(ok + "  skip_frame: 2\n"),
             Catch::Contains("cfg.yaml:5: key 'data.skip_frame': unknown key; valid keys here: src, trg"));
  CHECK_THAT(
      config_error(ok + "  skip_frames: two\n"),
      Catch::Contains("cfg.yaml:5: key 'data.skip_frames': expected an integer in [1, 1000], got 'two'"));
  CHECK_THAT(config_error(ok + "  max_sent_length: [1]\n"),
             Catch::Contains("cfg.yaml:5: key 'data.max_sent_length': expected an integer"));
  CHECK_THAT(config_error(ok + "  skip_frames: 0\n"),
             Catch::Contains("key 'data.skip_frames': expected an integer in [1, 1000], got '0'"));
  CHECK_THAT(config_error(ok + "  src: video\n"),
             Catch::Contains("cfg.yaml:5: key 'data.src': expected text or gloss, got 'video'"));
  CHECK_THAT(config_error(ok + "  gloss_cleanup: slt\n"),
             Catch::Contains("cfg.yaml:5: key 'data.gloss_cleanup': expected none or phoenix, got 'slt'"));
  CHECK(DataConfig::from_config(ConfigNode::load_string(ok + "  gloss_cleanup: phoenix\n", "cfg.yaml"))
            .gloss_cleanup == GlossCleanup::phoenix);
  CHECK_THAT(config_error(ok + "  gloss: .gloss\n"),
             Catch::Contains("key 'data.gloss': expected a file extension"));
  CHECK_THAT(config_error("data:\n  train: t\n  dev: d\n"),
             Catch::Contains("cfg.yaml:2: key 'data.test': required key is missing"));
  CHECK_THAT(config_error("model: {}\n"), Catch::Contains("key 'data': required section is missing"));

  // --set overrides go through the same checks.
  ConfigNode root = ConfigNode::load_string(ok, "cfg.yaml");
  root.apply_override("data.skip_frames=2");
  CHECK(DataConfig::from_config(root).skip_frames == 2);
  root.apply_override("data.bogus=1");
  CHECK_THROWS_AS(DataConfig::from_config(root), ConfigError);

  DataConfig rel = DataConfig::from_config(ConfigNode::load_string(ok + "  src_vocab: v.txt\n", "cfg.yaml"));
  rel.make_absolute("/base/dir");
  CHECK(rel.train == "/base/dir/t");
  CHECK(rel.src_vocab == "/base/dir/v.txt");
  rel.make_absolute("/other");
  CHECK(rel.train == "/base/dir/t");  // absolute paths stay
}

TEST_CASE("configs/phoenix_sample.yaml loads every split of the sample", "[data]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  DataConfig cfg = DataConfig::from_config(
      ConfigNode::load_file(std::string(MOMP_SOURCE_DIR) + "/configs/phoenix_sample.yaml"));
  cfg.make_absolute(MOMP_SOURCE_DIR);  // its paths are relative to the repository root
  for (int s = 0; s < 3; ++s) {
    Split split = cfg.load(kSplits[s]);
    REQUIRE(split.sequences.size() == 5);
    CHECK(split.sequences[4].frames == kSampleFrames[s][4]);
  }
}

// ---- padding ----

TEST_CASE("padded batches: lengths mask exactly the frames PT's != 0 masks", "[data]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  Split train = load_pt_split("train", data + "/phoenix14t_sample/train", LoadOptions{});
  PaddedFrames p = pad_frames(train, {0, 1, 2, 3, 4});
  REQUIRE(p.batch == 5);
  REQUIRE(p.max_frames == 185);
  CHECK(p.lengths == std::vector<int32_t>{86, 126, 168, 185, 71});
  REQUIRE(p.values.size() == 5u * 185u * kFrameValues);
  size_t masked_real = 0, unmasked_pad = 0;
  for (size_t b = 0; b < p.batch; ++b)
    for (size_t t = 0; t < p.max_frames; ++t)
      for (int k = 0; k < kFrameValues; ++k) {
        bool pt_valid = p.frame(b, t)[k] != 0.0f;  // PT: mask = (trg != 0), elementwise
        bool ours = int32_t(t) < p.lengths[b];
        masked_real += ours && !pt_valid;
        unmasked_pad += !ours && pt_valid;
      }
  CHECK(masked_real == 0);
  CHECK(unmasked_pad == 0);
  // Values land unchanged in row-major (B, T, 151).
  CHECK(std::equal(p.frame(2, 100), p.frame(2, 101), train.sequences[2].frame(100)));

  // Order is the caller's; tokens pad with <pad>.
  PaddedFrames q = pad_frames(train, {4, 0});
  CHECK(q.max_frames == 86);
  CHECK(q.lengths == std::vector<int32_t>{71, 86});
  PaddedTokens tok = pad_tokens({{5, 6, 3}, {7, 3}}, 1);
  CHECK(tok.max_tokens == 3);
  CHECK(tok.ids == std::vector<int32_t>{5, 6, 3, 7, 3, 1});
  CHECK(tok.lengths == std::vector<int32_t>{3, 2});
  CHECK_THROWS_AS(pad_frames(train, {5}), ShapeError);
}

// ---- statistics and bands ----

TEST_CASE("corpus statistics and bands on the sample", "[data]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  Split train = load_pt_split("train", data + "/phoenix14t_sample/train", LoadOptions{});
  CorpusStats s = compute_stats(train, "text");
  CHECK(s.sequences == 5);
  CHECK(s.frames_total == 636);
  CHECK(s.frames_min == 71);
  CHECK(s.frames_max == 185);
  CHECK(s.frames_median == 126.0);
  CHECK(s.frames_mean == Approx(127.2));
  CHECK(s.axis_min[0] == Approx(-0.414).margin(5e-4));
  CHECK(s.axis_max[1] == Approx(0.472).margin(5e-4));
  CHECK(s.counter_bad == 0);
  CHECK(skeleton_bones().size() == 47);  // PT's drawing list (49 is the IK tree's bone count)
  CHECK(rigid_bones().size() == 49);     // the IK tree of 50 joints
  // "Constant bone lengths" holds only up to a per-frame scale: raw lengths vary by ~1e-2, the
  // scale-fit residual is at the 5-decimal rounding level.
  double raw = 0, fit = 0;
  for (size_t b = 0; b < s.bone_raw_dev.size(); ++b) {
    raw = std::max(raw, s.bone_raw_dev[b]);
    fit = std::max(fit, s.bone_fit_dev[b]);
  }
  CHECK(raw > 1e-2);
  CHECK(fit < 3e-5);
  CHECK(s.bone_mean[1] == Approx(0.170).margin(2e-3));  // shoulder 1-2

  // Against itself every band passes; a corpus scaled 3x, with a broken counter, fails the
  // size, range, motion, variance and counter bands but keeps bone constancy.
  for (const auto& row : compare_stats(s, s, 1)) {
    INFO(row.name);
    CHECK(row.pass);
  }
  Split big = train;
  for (auto& q : big.sequences)
    for (size_t t = 0; t < q.frames; ++t) {
      float* f = q.values.data() + t * kFrameValues;
      for (int k = 0; k < kJointValues; ++k) f[k] *= 3.0f;
      f[kJointValues] = 1.0f - f[kJointValues];
    }
  std::map<std::string, bool> pass;
  for (const auto& row : compare_stats(compute_stats(big, "text"), s, 1)) pass[row.name] = row.pass;
  CHECK(pass.at("frames/seq mean"));
  CHECK(pass.at("bone length deviation (scaled)"));  // a uniform scale keeps bones rigid
  CHECK_FALSE(pass.at("skeleton size (body)"));
  CHECK_FALSE(pass.at("range x"));
  CHECK_FALSE(pass.at("speed mean (all)"));
  CHECK_FALSE(pass.at("accel p95 (hands)"));
  CHECK_FALSE(pass.at("joint variance, median ratio"));
  CHECK_FALSE(pass.at("counter"));
  // A joint that jumps 0.01 on odd frames stretches its bones beyond any per-frame scale.
  Split wobbly = train;
  for (auto& q : wobbly.sequences)
    for (size_t t = 1; t < q.frames; t += 2) q.values[t * kFrameValues + 3 * 20] += 0.01f;
  std::map<std::string, bool> w;
  for (const auto& row : compare_stats(compute_stats(wobbly, "text"), s, 1)) w[row.name] = row.pass;
  CHECK_FALSE(w.at("bone length deviation (scaled)"));
  // skip_frames scales the PHOENIX frames reference: 127.2 frames is not 116.6 / 2.
  std::map<std::string, bool> k2;
  for (const auto& row : compare_stats(s, s, 2)) k2[row.name] = row.pass;
  CHECK_FALSE(k2.at("frames/seq mean"));
}

// ---- momp data ----

TEST_CASE("momp data prints statistics and --compare exits by the bands", "[data]") {
  MOMP_REQUIRE_SHARED_DATA(data);
  TempDir dir;
  std::string out = dir.prefix("out.txt");
  auto run = [&](const std::string& args) {
    std::string cmd = "cd '" + std::string(MOMP_SOURCE_DIR) + "' && '" + MOMP_BINARY + "' data " + args +
                      " > '" + out + "' 2>&1";
    int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  };
  auto output = [&] {
    std::ifstream in(out);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  REQUIRE(run("configs/phoenix_sample.yaml") == 0);
  std::string text = output();
  CHECK_THAT(text, Catch::Contains("train  ../shared/data/phoenix14t_sample/train: 5 sequences"));
  CHECK_THAT(text, Catch::Contains("frames/seq mean"));
  CHECK_THAT(text, Catch::Contains("vocabulary: source (text) 66"));

  // Real against real (train vs dev of the sample) meets every band.
  CHECK(run("configs/phoenix_sample.yaml --compare ../shared/data/phoenix14t_sample/dev") == 0);
  text = output();
  CHECK_THAT(text, Catch::Contains("checks passed"));
  CHECK_THAT(text, !Catch::Contains("FAIL"));
  // The test split as candidate misses the frames band (mean 154.0 vs 116.6): exit 3.
  // (train and test swapped: two splits on one prefix are refused.)
  CHECK(run("configs/phoenix_sample.yaml --set data.train=../shared/data/phoenix14t_sample/test "
            "--set data.test=../shared/data/phoenix14t_sample/train --compare "
            "../shared/data/phoenix14t_sample/dev") == 3);
  CHECK_THAT(output(), Catch::Contains("FAIL"));
  // A bad prefix and a bad key are errors with their own exit codes.
  CHECK(run("configs/phoenix_sample.yaml --compare ../shared/data/phoenix14t_sample/train.skels") == 1);
  CHECK(run("configs/phoenix_sample.yaml --set data.skipframes=2") == 2);
  CHECK_THAT(output(), Catch::Contains("key 'data.skipframes': unknown key"));
}
