// `momp import-phoenix` (experiments/data/phoenix_import.hpp): the official release's
// annotation CSVs become the corpus files, in the form of the PHOENIX14T text files; malformed
// CSVs are errors naming file and line, and nothing is written then.
#include <filesystem>
#include <fstream>

#include "experiments/data/phoenix_import.hpp"
#include "experiments/data/pt_loader.hpp"
#include "tests/test_support.hpp"
#include "tests/train_fixtures.hpp"

using namespace momp;
using momp::test::TempDir;

namespace {

const char* kHeader = "name|video|start|end|speaker|orth|translation\n";

void write(const std::string& path, const std::string& text) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  std::ofstream(path) << text;
}

/// A release folder in the official layout with `rows` in every split.
void make_release(const std::string& root, const std::string& rows) {
  for (const char* split : {"train", "dev", "test"})
    write(root + "/PHOENIX-2014-T/annotations/manual/PHOENIX-2014-T." + split + ".corpus.csv",
          std::string(kHeader) + rows);
}

std::string read_all(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

TEST_CASE("import-phoenix: the release's CSVs become .text, .gloss and .files", "[import]") {
  TempDir tmp("import");
  make_release(
      tmp / "release",
      "01April_2010_Thursday_heute-6694|01April_2010_Thursday_heute-6694/1/*.png|-1|-1|Signer04|"
      "JETZT WETTER WIE-AUSSEHEN MORGEN FREITAG ZWEITE APRIL|Und nun die Wettervorhersage für morgen "
      "Freitag den zweiten April .\n"
      "x-1|x-1/1/*.png|-1|-1|Signer01|REGEN  __ON__ loc-NORD|Im Norden regnet es\n");
  const auto r =
      test::run_command(std::string(MOMP_BINARY) + " import-phoenix " + test::quoted(tmp / "release") +
                        " --out " + test::quoted(tmp / "out") + " 2>&1");
  INFO(r.output);
  REQUIRE(r.status == 0);
  CHECK(read_all(tmp / "out/dev.text") ==
        "und nun die wettervorhersage für morgen freitag den zweiten april .\nim norden regnet es .\n");
  // Glosses as annotated (single-spaced): the loader's data.gloss_cleanup: phoenix cleans them.
  CHECK(read_all(tmp / "out/dev.gloss") ==
        "JETZT WETTER WIE-AUSSEHEN MORGEN FREITAG ZWEITE APRIL\nREGEN __ON__ loc-NORD\n");
  CHECK(read_all(tmp / "out/test.files") == "test/01April_2010_Thursday_heute-6694\ntest/x-1\n");
  CHECK(read_lines(tmp / "out/train.gloss", true)[1] == "REGEN NORD");
}

TEST_CASE("import-phoenix: malformed CSVs name file and line, and nothing is written", "[import]") {
  TempDir tmp("import-bad");
  SECTION("a wrong header") {
    write(tmp / "a.csv", "name|orth|translation\nx|A|b .\n");
    CHECK_THROWS_WITH(read_phoenix_csv(tmp / "a.csv"), Catch::Contains("a.csv:1: header"));
  }
  SECTION("a line with too few fields") {
    write(tmp / "a.csv", std::string(kHeader) + "x|v|1|2|S|A B|a b .\ny|v|1|2|S|A B\n");
    CHECK_THROWS_WITH(read_phoenix_csv(tmp / "a.csv"), Catch::Contains("a.csv:3: 6 '|'-separated fields"));
  }
  SECTION("an empty translation") {
    write(tmp / "a.csv", std::string(kHeader) + "x|v|1|2|S|A B| \n");
    CHECK_THROWS_WITH(read_phoenix_csv(tmp / "a.csv"), Catch::Contains("a.csv:2: empty translation"));
  }
  SECTION("a release without the CSVs, and a bad split leaves --out unwritten") {
    CHECK_THROWS_WITH(find_phoenix_csv(tmp / "nothing", "dev"),
                      Catch::Contains("PHOENIX-2014-T.dev.corpus.csv"));
    make_release(tmp / "release", "x|v|1|2|S|A|a .\n");
    write(tmp / "release/PHOENIX-2014-T/annotations/manual/PHOENIX-2014-T.test.corpus.csv", "bad\n");
    const auto r =
        test::run_command(std::string(MOMP_BINARY) + " import-phoenix " + test::quoted(tmp / "release") +
                          " --out " + test::quoted(tmp / "out") + " 2>&1");
    CHECK(r.status != 0);
    CHECK(r.output.find("PHOENIX-2014-T.test.corpus.csv:1: header") != std::string::npos);
    CHECK_FALSE(std::filesystem::exists(tmp / "out"));
  }
}
