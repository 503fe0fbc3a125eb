// `momp produce CONFIG (--text S | --gloss S) --out DIR [--ckpt FILE] [--set k=v]... [--force]`:
// one sentence (or gloss sequence) to signing with a trained run (docs/rendering.md;
// docs/design.md, Inference and evaluation). The input is put in the corpus form of data.src
// (normalise_source_input), words missing from the run's source vocabulary are listed on stderr
// and decoded as <unk>, and the model decodes free-running from the run's start frame until its
// counter passes the run's threshold (free_running_threshold of max_train_frames) or
// --max-frames. DIR gets produced.{skels,text,gloss,files} (the PT files, readable by the
// loader), alpha.csv and alpha.png when the model is a mixture, produced.mp4 and strip.png. DIR
// is written whole through a OneShotOutputDir (docs/outputs.md): a non-empty DIR that momp
// produce did not write is refused unless --force.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "core/atomic_output.hpp"
#include "core/config.hpp"
#include "core/device.hpp"
#include "experiments/app/command.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/data/pt_writer.hpp"
#include "experiments/data/source_input.hpp"
#include "experiments/eval/greedy.hpp"
#include "experiments/render/render.hpp"
#include "experiments/train/trained_model.hpp"

namespace momp {
namespace {

using Clock = std::chrono::steady_clock;

struct ProduceArgs {
  std::string config, text, gloss, out, ckpt;
  std::vector<std::string> overrides;
  bool force = false;
  size_t max_frames = 300;
  size_t strip_every = 0;
};

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

int run_produce(const ProduceArgs& a) {
  const auto t_start = Clock::now();
  ConfigNode root = ConfigNode::load_file(a.config);
  for (const auto& o : a.overrides) root.apply_override(o);
  const DataConfig data = DataConfig::from_config(root);
  const bool given_text = !a.text.empty();
  if (given_text == !a.gloss.empty()) throw Error("momp produce: give exactly one of --text and --gloss");
  const std::string given = given_text ? "text" : "gloss";
  if (given != data.src)
    root.section("data").fail("src", "the run translates from " + data.src + " (a " + data.src +
                                         "-to-pose model), but --" + given + " was given; pass --" +
                                         data.src);

  // Locks DIR and refuses a foreign one before the model is loaded.
  OneShotOutputDir out(a.out, a.force, "produce");

  Device& device = *cli_device();
  TrainedModel m = load_trained_model(device, root, a.ckpt);
  const std::string line =
      normalise_source_input(given_text ? a.text : a.gloss, data.src, data.gloss_cleanup);
  std::vector<std::string> unknown;
  for (const std::string& token : split_tokens(line))
    if (!m.vocabs.source.contains(token)) unknown.push_back(token);
  std::printf("checkpoint %s (step %llu)\n", m.checkpoint.c_str(),
              (unsigned long long)m.state.value("step", (uint64_t)0));
  std::printf("input (%s, as the corpus writes it): %s\n", data.src.c_str(), line.c_str());
  if (!unknown.empty()) {
    std::string list;
    for (const auto& w : unknown) list += " " + w;
    std::fprintf(stderr, "unknown words (not in the run's source vocabulary, decoded as <unk>):%s\n",
                 list.c_str());
  }

  // One sentence, decoded free-running from the run's mean start frame.
  const auto t_decode = Clock::now();
  const std::vector<int32_t> ids = m.vocabs.source.encode(line);
  ModelBatch batch;
  batch.src = Tensor::from_host_i32(device, {1, ids.size()}, ids);
  batch.src_lengths = Tensor::from_host_i32(device, {1}, {(int32_t)ids.size()});
  const Tensor bos = Tensor::from_host(device, {m.start_frame.size()}, m.start_frame);
  GreedyOptions g;
  g.timing = Timing::free;
  g.max_output_length = a.max_frames;
  g.stop_threshold = free_running_threshold(std::max<size_t>(m.max_train_frames, 1));
  const std::unique_ptr<StepModel> inner = m.built.model->step_model(m.built.model->default_run());
  AlphaRecorder step(*inner);
  const GreedyResult r = greedy_decode(step, batch, g, bos);
  const size_t F = m.built.model->frame_size(), rows = r.frames.dim(1);
  const std::vector<float> all = r.frames.to_host();
  const size_t T = (size_t)std::max(r.lengths.to_host_i32()[0] - 1, 0);
  MOMP_CHECK(T >= 1 && T + 1 <= rows, "momp produce: the decode gave " << T << " frames");
  // Row 0 is the start frame, not produced: the files hold the predicted frames 1..T.
  std::vector<float> frames(all.begin() + (std::ptrdiff_t)F, all.begin() + (std::ptrdiff_t)((T + 1) * F));
  render::AlphaTable alpha;
  if (step.alpha().defined()) {
    const std::vector<float> host = step.alpha().to_host();
    alpha.experts = step.alpha().dim(2);
    alpha.frames = T;
    alpha.values.assign(host.begin(), host.begin() + (std::ptrdiff_t)(T * alpha.experts));
  }
  const double decode_seconds = seconds_since(t_decode);
  const bool stopped = frames[T * F - 1] >= g.stop_threshold;  // the last frame's counter
  std::printf("decoded %zu frames (free timing, %s) in %.2f s\n", T,
              stopped ? "the counter reached the run's threshold" : "stopped at --max-frames",
              decode_seconds);

  // The PT files, as the loader reads them back.
  Split split;
  split.name = "produced";
  Sequence seq;
  seq.id = "produced/1";
  seq.text = data.src == "text" ? line : "";
  seq.gloss = data.src == "gloss" ? line : "";
  seq.frames = T;
  seq.values = frames;
  split.sequences.push_back(std::move(seq));
  write_pt_split(split, out.path("produced"));

  const auto t_render = Clock::now();
  if (!alpha.empty()) {
    std::ostringstream csv;
    for (size_t k = 0; k < alpha.experts; ++k) csv << (k ? "," : "") << "expert_" << k;
    csv << "\n";
    for (size_t t = 0; t < T; ++t) {
      std::string row;
      for (size_t k = 0; k < alpha.experts; ++k) {
        if (k) row += ",";
        append_fixed(row, alpha.row(t)[k], 6);
      }
      csv << row << "\n";
    }
    write_file_atomic(out.path("alpha.csv"), csv.str());
    render::plot_alpha_png(out.path("alpha.png"), alpha, "blending coefficients: " + line);
  }
  render::VideoOptions vo;
  vo.skip_frames = data.skip_frames;
  vo.alpha = alpha;
  const render::VideoResult video = render::render_video(out.path("produced.mp4"), frames, {}, vo);
  render::StripOptions so;
  so.every_n = a.strip_every ? a.strip_every : (T + 9) / 10;  // default: at most 10 frames
  so.frame_width = render::kCanvas / 2;
  so.alpha = alpha;
  const size_t strip_frames = render::frame_strip_png(out.path("strip.png"), frames, so);
  out.commit();

  std::printf(
      "wrote %s: produced.{skels,text,gloss,files}%s, produced.mp4 (%zu frames, %dx%d, %.0f fps%s), "
      "strip.png (%zu frames, every %zu) in %.2f s\n",
      out.dir().c_str(), alpha.empty() ? " (no mixture: no alpha.csv, alpha.png)" : ", alpha.csv, alpha.png",
      video.frames, video.width, video.height, video.fps, alpha.empty() ? "" : ", tinted by argmax expert",
      strip_frames, so.every_n, seconds_since(t_render));
  std::printf("done in %.2f s\n", seconds_since(t_start));
  return 0;
}

std::function<int()> setup_produce(CLI::App& sub) {
  auto a = std::make_shared<ProduceArgs>();
  sub.add_option("config", a->config, "the experiment YAML the run was trained with")->required();
  auto* text = sub.add_option("--text", a->text, "a sentence, for a text-to-pose run (data.src: text)");
  auto* gloss =
      sub.add_option("--gloss", a->gloss, "a gloss sequence, for a gloss-to-pose run (data.src: gloss)");
  text->excludes(gloss);
  sub.add_option("--out", a->out, "output directory, written whole")->required();
  sub.add_option("--ckpt", a->ckpt, "checkpoint (default: <training.model_dir>/best.ckpt)");
  sub.add_option("--set", a->overrides, "override a key (value parsed as YAML)");
  sub.add_flag("--force", a->force,
               "replace an output directory that holds files momp produce did not write");
  sub.add_option("--max-frames", a->max_frames, "most frames to produce (default 300)")
      ->check(CLI::PositiveNumber);
  sub.add_option("--strip-every", a->strip_every,
                 "strip.png shows every Nth frame (default: at most 10 frames)")
      ->check(CLI::PositiveNumber);
  return [a] { return run_produce(*a); };
}

MOMP_REGISTER(Command, "produce",
              Command{55, "Produce signing for one sentence: PT files, alpha.csv, video and plots",
                      setup_produce});

}  // namespace
}  // namespace momp
