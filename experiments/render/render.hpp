// Pictures of skeleton sequences (docs/rendering.md): one 151-value frame drawn as the
// Progressive Transformers code draws it (plot_videos.py: 650x650 white canvas, bones per body
// part and both hands, a colour per bone group), mp4 videos side by side with the ground truth
// (the prediction re-timed onto it along the DTW path), each frame tinted by its argmax expert
// (the MOMP paper's Figure 3), frame strips, and gnuplot plots of the blending coefficients
// (Figure 4) and of a run's training curves. The only code that uses OpenCV and gnuplot; this
// header shows neither. Every file is written whole (core/atomic_output.hpp).
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace momp::render {

constexpr int kCanvas = 650;  ///< PT's frame: 650 x 650 pixels
constexpr int kBaseFps = 25;  ///< PHOENIX14T's frame rate; a video runs at kBaseFps / skip_frames

/// A colour in OpenCV's byte order.
struct Bgr {
  uint8_t b = 0, g = 0, r = 0;
  bool operator==(const Bgr& o) const { return b == o.b && g == o.g && r == o.r; }
};

/// Expert k's colour, the same in the videos, the strips and the blending plot (ten distinct
/// colours, then repeating).
Bgr expert_colour(size_t k);

/// Per-frame blending coefficients: frames x experts, row-major (the "alpha" output of a MOMP
/// model). Empty (experts == 0) means none.
struct AlphaTable {
  size_t frames = 0, experts = 0;
  std::vector<float> values;
  bool empty() const { return experts == 0; }
  const float* row(size_t t) const { return values.data() + t * experts; }
  /// The expert with the largest coefficient at frame t (the first of equal ones).
  size_t argmax(size_t t) const;
};

/// How one frame is drawn besides the skeleton.
struct FrameStyle {
  bool tinted = false;  ///< mix every bone's colour with `tint` (the argmax expert's colour)
  Bgr tint;
  std::string label;    ///< drawn large at the top left in the tint colour (the expert number)
  std::string caption;  ///< drawn at the bottom, as PT's "Predicted Sign Pose"
  Bgr caption_colour;
};

/// An 8-bit BGR image, row-major, width * height * 3 bytes.
struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> bgr;
  const uint8_t* pixel(int x, int y) const {
    return bgr.data() + ((size_t)y * (size_t)width + (size_t)x) * 3;
  }
};

/// Draws `frame` (151 values in the stored scale: 50 joints x (x, y, z) / 3, then the counter) on
/// a white kCanvas x kCanvas canvas: x, y times 3 * 240 plus (350, 250), z dropped; each bone a
/// filled, antialiased ellipse of half-width 1 px along it; a bone with an endpoint coordinate
/// below -100 (PT's rule), or not finite, or beyond 10^5 pixels, is skipped. The wrists (joints 4
/// and 7) are not drawn: the arms run from the elbows to the hand roots, as in PT.
Image draw_frame(const float* frame, const FrameStyle& style = {});

/// Number of 151-value frames in `values`; a ShapeError naming `what` when the size is not a
/// multiple of 151.
size_t frame_count(const std::vector<float>& values, const std::string& what);

struct VideoOptions {
  int skip_frames = 1;      ///< data.skip_frames of the frames: fps = 25 / skip_frames (1..25)
  std::string sequence_id;  ///< written under a side-by-side video, as PT does
  AlphaTable alpha;         ///< per predicted frame; given: each frame tinted by its argmax expert
};

struct VideoResult {
  size_t frames = 0;  ///< frames written
  int width = 0, height = 0;
  double fps = 0.0;
  bool side_by_side = false;
  double dtw = 0.0;  ///< side by side: the pair's DTW-MJE (the re-timing's alignment cost)
};

/// Writes an mp4 (OpenCV VideoWriter, fourcc mp4v) of `pred` (frames x 151). With `gt` (not
/// empty) the video is kCanvas*2 wide, prediction left, ground truth right, and the prediction
/// is re-timed onto the reference along the DTW-MJE path (PT's alter_DTW_timing: both cut by
/// their counters, several predicted frames on one reference frame averaged), so it has as
/// many frames as the reference keeps after its counter truncation; without, one frame per
/// predicted frame. With options.alpha (one row per predicted frame) each predicted frame is
/// tinted by its argmax expert and the expert's number drawn on it (re-timed, the alpha rows
/// are averaged along the same path). Written whole: encoded into a scratch file, then put in
/// place through write_file_atomic. Errors name `path`.
VideoResult render_video(const std::string& path, const std::vector<float>& pred,
                         const std::vector<float>& gt, const VideoOptions& options = {});

struct StripOptions {
  size_t every_n = 10;        ///< frames 0, n, 2n, ...
  int frame_width = kCanvas;  ///< each frame scaled to frame_width x frame_width
  AlphaTable alpha;           ///< given: frames tinted and numbered by argmax expert
};

/// Writes a PNG of frames 0, n, 2n, ... side by side (width = their number x frame_width);
/// returns how many frames it holds. Errors name `path`.
size_t frame_strip_png(const std::string& path, const std::vector<float>& frames,
                       const StripOptions& options);

/// The blending coefficients over frames, one line per expert in expert_colour(k) (the paper's
/// Figure 4), as a PNG drawn by gnuplot (pngcairo terminal) run as a child process. An Error
/// naming gnuplot when it is missing from PATH or fails (with its messages).
void plot_alpha_png(const std::string& path, const AlphaTable& alpha, const std::string& title);

/// A run's training curves from its validations.jsonl (experiments/train/trainer.cpp): dev
/// DTW-MJE ("dtw") over "step" in the top panel, the train loss terms ("train": {term: value})
/// in the bottom one, as a gnuplot PNG. A DataError naming the file and line for a line that is
/// not JSON or lacks "step" or "dtw", or a file with no line.
void plot_training_curves_png(const std::string& path, const std::string& validations_jsonl);

/// What OpenCV's VideoCapture reads back from a video: its size, fps and decoded frames.
struct VideoInfo {
  size_t frames = 0;  ///< counted by decoding every frame
  int width = 0, height = 0;
  double fps = 0.0;
};
VideoInfo read_video_info(const std::string& path);

/// An image file decoded by OpenCV's imread (BGR); an Error naming the path when it does not
/// decode.
Image read_image(const std::string& path);

}  // namespace momp::render
