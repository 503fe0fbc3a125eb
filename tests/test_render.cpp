// Rendering (experiments/render, docs/rendering.md): PT's skeleton drawing
// and its skip rule, the expert tint, videos that OpenCV reads back with the right frame count
// and size (side by side: re-timed onto the reference), frame strips, the gnuplot plots and a
// missing gnuplot; `momp produce` end to end on a tiny trained run, its input normalisation
// and its refusals.
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.hpp"
#include "experiments/data/corpus.hpp"
#include "experiments/data/pt_loader.hpp"
#include "experiments/data/source_input.hpp"
#include "experiments/eval/dtw.hpp"
#include "experiments/render/render.hpp"
#include "tests/test_support.hpp"

using namespace momp;
namespace fs = std::filesystem;

namespace {

/// A temporary directory removed at the end of the test.
struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& tag) {
    path = fs::temp_directory_path() / ("momp-render-test-" + tag + "-" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string operator/(const std::string& name) const { return (path / name).string(); }
};

/// A stick figure in the stored scale (pixels = value * 720 + (350, 250)): joint j on a spiral
/// around the neck, so every bone has a length and lies inside the canvas; counter t / n.
std::vector<float> figure_frames(size_t n, double sway = 0.0) {
  std::vector<float> v(n * kFrameValues, 0.0f);
  for (size_t t = 0; t < n; ++t) {
    float* f = v.data() + t * kFrameValues;
    for (int j = 0; j < kJoints; ++j) {
      const double r = 0.05 + 0.004 * j, a = 0.7 * j + sway * (double)t;
      f[3 * j] = (float)(r * std::cos(a));
      f[3 * j + 1] = (float)(r * std::sin(a));
      f[3 * j + 2] = 0.1f;
    }
    f[kJointValues] = (float)t / (float)n;
  }
  return v;
}

size_t non_white(const render::Image& img) {
  size_t n = 0;
  for (int y = 0; y < img.height; ++y)
    for (int x = 3; x < img.width; ++x) {  // past PT's separator line at the left edge
      const uint8_t* p = img.pixel(x, y);
      n += !(p[0] == 255 && p[1] == 255 && p[2] == 255);
    }
  return n;
}

/// Pixels within `tol` (per channel) of colour c.
size_t pixels_near(const render::Image& img, render::Bgr c, int tol) {
  size_t n = 0;
  for (size_t i = 0; i + 2 < img.bgr.size(); i += 3)
    n += std::abs(img.bgr[i] - c.b) <= tol && std::abs(img.bgr[i + 1] - c.g) <= tol &&
         std::abs(img.bgr[i + 2] - c.r) <= tol;
  return n;
}

/// The pixel where joint j of frame f is drawn.
std::pair<int, int> joint_pixel(const float* f, int j) {
  return {(int)(f[3 * j] * 720.0 + 350.0), (int)(f[3 * j + 1] * 720.0 + 250.0)};
}

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

TEST_CASE("render: a frame is PT's bones on a white canvas, a bone below -100 px is skipped", "[render]") {
  std::vector<float> f = figure_frames(1);
  const render::Image img = render::draw_frame(f.data());
  REQUIRE(img.width == render::kCanvas);
  REQUIRE(img.height == render::kCanvas);
  REQUIRE(img.bgr.size() == (size_t)(650 * 650 * 3));
  const size_t drawn = non_white(img);
  CHECK(drawn > 500);
  // The head bone (0-1) in PT's head colour (0, 153, 0) at its middle.
  const auto [x0, y0] = joint_pixel(f.data(), 0);
  const auto [x1, y1] = joint_pixel(f.data(), 1);
  const uint8_t* mid = img.pixel((x0 + x1) / 2, (y0 + y1) / 2);
  CHECK((int)mid[0] == 0);
  CHECK((int)mid[1] == 153);
  CHECK((int)mid[2] == 0);

  // Joint 0 at x = -0.5 (-10 px): drawn; at -1 (-370 px, below -100): the head bone goes.
  f[0] = -0.5f;
  const size_t with_far_head = non_white(render::draw_frame(f.data()));
  f[0] = -1.0f;
  const size_t without_head = non_white(render::draw_frame(f.data()));
  CHECK(without_head < drawn);
  CHECK(without_head < with_far_head);
  // Not finite: skipped, never drawn at a garbage pixel.
  f[0] = std::nanf("");
  CHECK(non_white(render::draw_frame(f.data())) == without_head);
}

TEST_CASE("render: a tinted frame takes the expert's colour and shows its number", "[render]") {
  const std::vector<float> f = figure_frames(1);
  const render::Bgr c = render::expert_colour(3);
  const render::Image plain = render::draw_frame(f.data());
  render::FrameStyle s;
  s.tinted = true;
  s.tint = c;
  s.label = "3";
  const render::Image tinted = render::draw_frame(f.data(), s);
  CHECK(pixels_near(plain, c, 2) == 0);
  CHECK(pixels_near(tinted, c, 2) > 100);  // the label, drawn in the tint colour
  // The head bone's colour moved towards the tint: 0.35 * (0, 153, 0) + 0.65 * c.
  const auto [x0, y0] = joint_pixel(f.data(), 0);
  const auto [x1, y1] = joint_pixel(f.data(), 1);
  const uint8_t* mid = tinted.pixel((x0 + x1) / 2, (y0 + y1) / 2);
  CHECK(std::abs((int)mid[0] - (int)std::lround(0.65 * c.b)) <= 1);
  CHECK(std::abs((int)mid[1] - (int)std::lround(0.35 * 153 + 0.65 * c.g)) <= 1);
  CHECK(std::abs((int)mid[2] - (int)std::lround(0.65 * c.r)) <= 1);
}

TEST_CASE("render: a video has one frame per predicted frame at 25 / skip_frames fps", "[render]") {
  TempDir dir("video");
  const std::vector<float> pred = figure_frames(12, 0.05);
  render::VideoOptions o;
  o.skip_frames = 2;
  const render::VideoResult r = render::render_video(dir / "v.mp4", pred, {}, o);
  CHECK(r.frames == 12);
  const render::VideoInfo info = render::read_video_info(dir / "v.mp4");
  CHECK(info.frames == 12);
  CHECK(info.width == 650);
  CHECK(info.height == 650);
  CHECK(info.fps == Approx(12.0));  // PT: 25 // 2
  // Nothing but the video is left beside it (written through a temporary sibling).
  size_t entries = 0;
  for (const auto& e : fs::directory_iterator(dir.path)) entries += e.path().filename() != "v.mp4" ? 1 : 0;
  CHECK(entries == 0);

  // Bad input names the file and writes nothing.
  std::vector<float> broken(pred.begin(), pred.end() - 1);
  CHECK_THROWS_WITH(render::render_video(dir / "bad.mp4", broken, {}, o), Catch::Contains("bad.mp4"));
  o.alpha.frames = 3;
  o.alpha.experts = 2;
  o.alpha.values.assign(6, 0.5f);
  CHECK_THROWS_WITH(render::render_video(dir / "bad.mp4", pred, {}, o),
                    Catch::Contains("12 predicted frames"));
  CHECK_FALSE(fs::exists(dir / "bad.mp4"));
}

TEST_CASE("render: side by side, the prediction is re-timed onto every kept reference frame", "[render]") {
  TempDir dir("sbs");
  const std::vector<float> gt = figure_frames(20, 0.05), pred = figure_frames(13, 0.08);
  // The reference keeps the frames before its largest counter (PT's truncation): 19 of 20.
  const size_t kept = metrics::counter_truncated_frames(gt.data(), 20);
  REQUIRE(kept == 19);
  render::VideoOptions o;
  o.sequence_id = "dev/sequence-1";
  o.alpha.frames = 13;
  o.alpha.experts = 2;
  for (size_t t = 0; t < 13; ++t)
    o.alpha.values.insert(o.alpha.values.end(), {t < 6 ? 0.9f : 0.1f, t < 6 ? 0.1f : 0.9f});
  const render::VideoResult r = render::render_video(dir / "sbs.mp4", pred, gt, o);
  CHECK(r.side_by_side);
  CHECK(r.frames == kept);
  CHECK(r.dtw > 0.0);
  const render::VideoInfo info = render::read_video_info(dir / "sbs.mp4");
  CHECK(info.frames == kept);
  CHECK(info.width == 1300);
  CHECK(info.height == 650);
  CHECK(info.fps == Approx(25.0));
}

TEST_CASE("render: a frame strip is every Nth frame side by side in one PNG", "[render]") {
  TempDir dir("strip");
  const std::vector<float> frames = figure_frames(23, 0.1);
  render::StripOptions o;
  o.every_n = 5;
  o.frame_width = 200;
  const size_t n = render::frame_strip_png(dir / "strip.png", frames, o);
  CHECK(n == 5);  // frames 0, 5, 10, 15, 20
  const render::Image img = render::read_image(dir / "strip.png");
  CHECK(img.width == 5 * 200);
  CHECK(img.height == 200);
  CHECK(non_white(img) > 0);
  o.every_n = 0;
  CHECK_THROWS_WITH(render::frame_strip_png(dir / "zero.png", frames, o), Catch::Contains("every_n"));
  CHECK_THROWS_WITH(render::read_image(dir / "missing.png"), Catch::Contains("missing.png"));
}

TEST_CASE("render: the blending plot is a PNG with a line in each expert's colour", "[render]") {
  TempDir dir("alpha");
  render::AlphaTable a;
  a.frames = 40;
  a.experts = 3;
  for (size_t t = 0; t < a.frames; ++t) {
    const float x = (float)t / 39.0f;
    a.values.insert(a.values.end(), {1.0f - x, x * (1.0f - x), x * x});
  }
  render::plot_alpha_png(dir / "alpha.png", a, "a test_title with 'quotes'");
  const render::Image img = render::read_image(dir / "alpha.png");
  CHECK(img.width == 960);
  CHECK(img.height == 400);
  for (size_t k = 0; k < 3; ++k) CHECK(pixels_near(img, render::expert_colour(k), 12) > 50);
  a.values.pop_back();
  CHECK_THROWS_AS(render::plot_alpha_png(dir / "bad.png", a, "x"), ShapeError);
}

TEST_CASE("render: a missing gnuplot is an error naming it and the package", "[render]") {
  TempDir dir("nognuplot");
  render::AlphaTable a;
  a.frames = 2;
  a.experts = 2;
  a.values = {0.5f, 0.5f, 0.2f, 0.8f};
  const char* old = std::getenv("PATH");
  const std::string saved = old ? old : "";
  ::setenv("PATH", dir.path.string().c_str(), 1);  // an empty directory: no gnuplot there
  std::string message;
  try {
    render::plot_alpha_png(dir / "alpha.png", a, "x");
  } catch (const Error& e) {
    message = e.what();
  }
  ::setenv("PATH", saved.c_str(), 1);
  CHECK_THAT(message, Catch::Contains("gnuplot") && Catch::Contains("gnuplot-nox"));
  CHECK_FALSE(fs::exists(dir / "alpha.png"));
}

TEST_CASE("render: training curves from validations.jsonl, a bad line names file and line", "[render]") {
  TempDir dir("curves");
  {
    std::ofstream v(dir / "validations.jsonl");
    v << R"({"step": 0, "dtw": 9.5})"
      << "\n"
      << R"({"step": 50, "dtw": 8.1, "train": {"ctc": 4.0, "regression": 0.5}})"
      << "\n"
      << R"({"step": 100, "dtw": 7.2, "train": {"ctc": 2.5, "regression": 0.3, "balance": 0.01}})"
      << "\n";
  }
  render::plot_training_curves_png(dir / "curves.png", dir / "validations.jsonl");
  const render::Image img = render::read_image(dir / "curves.png");
  CHECK(img.width == 960);
  CHECK(img.height == 720);
  {
    std::ofstream v(dir / "broken.jsonl");
    v << R"({"step": 0, "dtw": 9.5})"
      << "\n"
      << R"({"step": 50})"
      << "\n";
  }
  CHECK_THROWS_WITH(render::plot_training_curves_png(dir / "b.png", dir / "broken.jsonl"),
                    Catch::Contains("broken.jsonl:2") && Catch::Contains("\"dtw\""));
  CHECK_FALSE(fs::exists(dir / "b.png"));
}

TEST_CASE("render: produce's input is put in the corpus form", "[render]") {
  CHECK(normalise_source_input("Morgen regnet es im NORDEN, später Sonne!", "text", GlossCleanup::none) ==
        "morgen regnet es im norden später sonne .");
  CHECK(normalise_source_input("  ÜBER   Österreich  ", "text", GlossCleanup::none) == "über österreich .");
  CHECK(normalise_source_input("morgen nord regen", "gloss", GlossCleanup::none) == "MORGEN NORD REGEN");
  CHECK(normalise_source_input("REGEN REGEN loc-NORD", "gloss", GlossCleanup::phoenix) == "REGEN NORD");
  CHECK_THROWS_WITH(normalise_source_input(" . ", "text", GlossCleanup::none), Catch::Contains("no word"));
  CHECK_THROWS_WITH(normalise_source_input("a", "skels", GlossCleanup::none), Catch::Contains("'skels'"));
}

namespace {

/// A tiny MOMP text-to-pose run, trained once per process through `momp train` (12 BCD steps
/// on 24 synth-quickstart sentences): its config file.
const std::string& tiny_run_config() {
  static const std::string config = [] {
    const fs::path d = fs::temp_directory_path() / ("momp-render-run-" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    const std::string corpus = (d / "corpus").string();
    const std::string synth = std::string(MOMP_BINARY) + " synth " + MOMP_SOURCE_DIR +
                              "/configs/synth_quickstart.yaml --out " + corpus +
                              " --set synth.sizes.train=24 --set synth.sizes.dev=4 --set synth.sizes.test=4 "
                              "--set synth.threads=1 >/dev/null 2>&1";
    REQUIRE(std::system(synth.c_str()) == 0);
    const std::string path = (d / "tiny.yaml").string();
    std::ofstream y(path);
    y << "data: {src: text, train: " << corpus << "/train, dev: " << corpus << "/dev, test: " << corpus
      << "/test}\n"
      << R"(model:
  type: momp
  encoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}
  decoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}
  pose_head:
    type: motion_primitives
    num_experts: 3
    expert: {hidden_size: 16, num_layers: 1, num_heads: 2, ff_size: 32}
    gating: {hidden_size: 16, num_layers: 1, num_heads: 2, ff_size: 32}
training:
  model_dir: )"
      << (d / "run").string() << R"(
  batch_size: 8
  validation_sentences: 4
  logging_freq: 3
  stage: {type: bcd, f_per_g: 3, eps_start: 0.5, eps_end: 0.0}
  loss_weights: {ctc: 2, regression: 1, balance: 1, variance: 1}
  max_steps: 12
  validation_freq: 6
)";
    y.close();
    const test::RunResult train =
        test::run_command(std::string(MOMP_BINARY) + " train " + test::quoted(path) + " 2>&1");
    INFO(train.output);
    REQUIRE(train.status == 0);
    std::atexit([] {
      std::error_code ec;
      fs::remove_all(fs::temp_directory_path() / ("momp-render-run-" + std::to_string(::getpid())), ec);
    });
    return path;
  }();
  return config;
}

std::string run_dir_of(const std::string& config) {
  return (fs::path(config).parent_path() / "run").string();
}

}  // namespace

TEST_CASE("render: momp produce writes the PT files, alpha, video and plots, unknown words go on as <unk>",
          "[render][produce]") {
  const std::string config = tiny_run_config();
  TempDir dir("produce");
  const std::string out = dir / "out";
  const test::RunResult r = test::run_command(std::string(MOMP_BINARY) + " produce " + test::quoted(config) +
                                              " --text 'Morgen regnet es im Norden, xyzzy!' --out " +
                                              test::quoted(out) + " --max-frames 40 2>&1");
  INFO(r.output);
  REQUIRE(r.status == 0);
  CHECK_THAT(r.output, Catch::Contains("unknown words") && Catch::Contains(" xyzzy"));
  CHECK_THAT(r.output, Catch::Contains("morgen regnet es im norden xyzzy ."));

  // The PT files read back through the loader.
  LoadOptions lo;
  lo.src = "text";
  const Split back = load_pt_split("produced", out + "/produced", lo);
  REQUIRE(back.sequences.size() == 1);
  const Sequence& q = back.sequences[0];
  CHECK(q.text == "morgen regnet es im norden xyzzy .");
  REQUIRE(q.frames >= 1);
  CHECK(q.frames <= 40);

  // alpha.csv: a header of 3 experts, one row per frame, each row on the simplex.
  std::istringstream csv(read_text(out + "/alpha.csv"));
  std::string line;
  REQUIRE(std::getline(csv, line));
  CHECK(line == "expert_0,expert_1,expert_2");
  size_t rows = 0;
  while (std::getline(csv, line)) {
    ++rows;
    double sum = 0.0;
    std::istringstream cells(line);
    for (std::string cell; std::getline(cells, cell, ',');) sum += std::stod(cell);
    CHECK(sum == Approx(1.0).margin(1e-4));
  }
  CHECK(rows == q.frames);

  const render::VideoInfo video = render::read_video_info(out + "/produced.mp4");
  CHECK(video.frames == q.frames);
  CHECK(video.width == 650);
  CHECK(video.height == 650);
  const render::Image alpha = render::read_image(out + "/alpha.png");
  CHECK(alpha.width == 960);
  const render::Image strip = render::read_image(out + "/strip.png");
  CHECK(strip.height == 325);
  CHECK(strip.width % 325 == 0);
  CHECK((size_t)(strip.width / 325) == (q.frames + ((q.frames + 9) / 10) - 1) / ((q.frames + 9) / 10));

  // The run's own training curves plot from the trainer's validations.jsonl.
  render::plot_training_curves_png(dir / "curves.png", run_dir_of(config) + "/validations.jsonl");
  CHECK(render::read_image(dir / "curves.png").height == 720);

  // A second produce into its own output replaces it whole.
  const test::RunResult again =
      test::run_command(std::string(MOMP_BINARY) + " produce " + test::quoted(config) +
                        " --text 'morgen sonne' --out " + test::quoted(out) + " --max-frames 5 2>&1");
  INFO(again.output);
  CHECK(again.status == 0);
  CHECK(load_pt_split("produced", out + "/produced", lo).sequences[0].text == "morgen sonne .");
}

TEST_CASE("render: momp produce refuses a foreign output directory and the wrong kind of input",
          "[render][produce]") {
  const std::string config = tiny_run_config();
  TempDir dir("refuse");
  const std::string out = dir / "out";
  fs::create_directories(out);
  { std::ofstream(out + "/notes.txt") << "mine\n"; }
  const std::string base = std::string(MOMP_BINARY) + " produce " + test::quoted(config) + " --out " +
                           test::quoted(out) + " --max-frames 5 ";
  const test::RunResult foreign = test::run_command(base + "--text 'morgen sonne' 2>&1");
  INFO(foreign.output);
  CHECK(foreign.status != 0);
  CHECK_THAT(foreign.output, Catch::Contains(out) && Catch::Contains("--force"));
  CHECK(read_text(out + "/notes.txt") == "mine\n");
  CHECK_FALSE(fs::exists(out + "/produced.skels"));

  const test::RunResult gloss = test::run_command(base + "--gloss 'MORGEN SONNE' 2>&1");
  INFO(gloss.output);
  CHECK(gloss.status == 2);
  CHECK_THAT(gloss.output, Catch::Contains("data.src") && Catch::Contains("--text"));

  const test::RunResult forced = test::run_command(base + "--text 'morgen sonne' --force 2>&1");
  INFO(forced.output);
  CHECK(forced.status == 0);
  CHECK_FALSE(fs::exists(out + "/notes.txt"));
  CHECK(fs::exists(out + "/produced.skels"));
}
