// Skeleton videos and frame strips (docs/rendering.md): PT's plot_video (mp4v at 25 /
// skip_frames fps, side by side with the reference after alter_DTW_timing) with the MOMP
// paper's per-frame expert tint, and every Nth frame in one PNG. OpenCV encodes into a scratch
// file; write_file_atomic puts the bytes in place whole.
#include <filesystem>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "core/atomic_output.hpp"
#include "core/error.hpp"
#include "experiments/data/corpus.hpp"
#include "experiments/eval/dtw.hpp"
#include "experiments/render/draw.hpp"

namespace momp::render {

namespace {

void check_alpha(const AlphaTable& alpha, size_t frames, const std::string& path) {
  if (alpha.empty()) return;
  MOMP_REQUIRE(alpha.frames == frames && alpha.values.size() == alpha.frames * alpha.experts, ShapeError,
               path << ": " << alpha.frames << " rows of blending coefficients (" << alpha.values.size()
                    << " values for " << alpha.experts << " experts) for " << frames << " predicted frames");
}

/// The frame style of predicted frame t: tinted and numbered by its argmax expert when alpha is
/// given.
FrameStyle predicted_style(const AlphaTable& alpha, size_t t) {
  return alpha.empty() ? FrameStyle{} : expert_style(alpha.argmax(t));
}

}  // namespace

VideoResult render_video(const std::string& path, const std::vector<float>& pred,
                         const std::vector<float>& gt, const VideoOptions& o) {
  const size_t n_pred = frame_count(pred, path + ": the predicted frames");
  MOMP_REQUIRE(n_pred > 0, ShapeError, path << ": no predicted frame to draw");
  MOMP_REQUIRE(o.skip_frames >= 1 && o.skip_frames <= kBaseFps, Error,
               path << ": skip_frames " << o.skip_frames << " is outside 1.." << kBaseFps);
  check_alpha(o.alpha, n_pred, path);

  VideoResult r;
  r.side_by_side = !gt.empty();
  r.fps = (double)(kBaseFps / o.skip_frames);  // PT: 25 // skip_frames
  r.width = r.side_by_side ? 2 * kCanvas : kCanvas;
  r.height = kCanvas;

  // Side by side: the prediction (and its alpha rows) re-timed onto the reference's clock.
  std::vector<float> frames = pred, ref;
  AlphaTable alpha = o.alpha;
  if (r.side_by_side) {
    const size_t n_gt = frame_count(gt, path + ": the ground-truth frames");
    MOMP_REQUIRE(n_gt > 0, ShapeError, path << ": the ground truth has no frame");
    const metrics::DtwResult dtw = metrics::dtw_mje(gt.data(), n_gt, pred.data(), n_pred, /*want_path=*/true);
    const size_t kept_ref = metrics::counter_truncated_frames(gt.data(), n_gt);
    const size_t kept_hyp = metrics::counter_truncated_frames(pred.data(), n_pred);
    frames =
        metrics::retime_along_path(dtw.path, {pred.data(), kept_hyp, kFrameValues, kFrameValues}, kept_ref);
    if (!alpha.empty()) {
      alpha.values = metrics::retime_along_path(
          dtw.path, {o.alpha.values.data(), kept_hyp, alpha.experts, alpha.experts}, kept_ref);
      alpha.frames = kept_ref;
    }
    ref.assign(gt.begin(), gt.begin() + (std::ptrdiff_t)(kept_ref * kFrameValues));
    r.dtw = dtw.score;
  }
  const size_t n_out = frames.size() / kFrameValues;

  ScratchDir scratch("video");
  const std::string encoded = scratch.path("video.mp4");  // the encoder picks the container by name
  cv::VideoWriter writer(encoded, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), r.fps,
                         cv::Size(r.width, r.height), true);
  MOMP_REQUIRE(
      writer.isOpened(), Error,
      path << ": OpenCV cannot open an mp4v encoder (its videoio needs FFmpeg: libopencv-videoio-dev)");
  for (size_t t = 0; t < n_out; ++t) {
    FrameStyle style = predicted_style(alpha, t);
    cv::Mat left;
    if (r.side_by_side) {
      style.caption = "Predicted Sign Pose";
      style.caption_colour = {0, 0, 255};
      left = draw_frame_mat(frames.data() + t * kFrameValues, style);
      FrameStyle ref_style;
      ref_style.caption = "Ground Truth Pose";
      cv::Mat right = draw_frame_mat(ref.data() + t * kFrameValues, ref_style);
      cv::Mat both;
      cv::hconcat(left, right, both);
      if (!o.sequence_id.empty())
        cv::putText(both, "Sequence ID: " + o.sequence_id, {700, 635}, cv::FONT_HERSHEY_SIMPLEX, 0.6,
                    cv::Scalar(0, 0, 0), 2, cv::LINE_AA);
      writer.write(both);
    } else {
      writer.write(draw_frame_mat(frames.data() + t * kFrameValues, style));
    }
  }
  writer.release();
  write_file_atomic(path, read_file_bytes(encoded));
  r.frames = n_out;
  return r;
}

size_t frame_strip_png(const std::string& path, const std::vector<float>& frames, const StripOptions& o) {
  const size_t n = frame_count(frames, path + ": the frames");
  MOMP_REQUIRE(n > 0, ShapeError, path << ": no frame to draw");
  MOMP_REQUIRE(o.every_n >= 1, Error, path << ": every_n must be >= 1");
  MOMP_REQUIRE(o.frame_width >= 16 && o.frame_width <= 4 * kCanvas, Error,
               path << ": frame_width " << o.frame_width << " is outside 16.." << 4 * kCanvas);
  check_alpha(o.alpha, n, path);
  std::vector<cv::Mat> tiles;
  for (size_t t = 0; t < n; t += o.every_n) {
    FrameStyle style = predicted_style(o.alpha, t);
    style.caption = "frame " + std::to_string(t);
    cv::Mat tile = draw_frame_mat(frames.data() + t * kFrameValues, style);
    if (o.frame_width != kCanvas)
      cv::resize(tile, tile, cv::Size(o.frame_width, o.frame_width), 0, 0, cv::INTER_AREA);
    tiles.push_back(tile);
  }
  cv::Mat strip;
  cv::hconcat(tiles, strip);
  std::vector<uchar> png;
  MOMP_REQUIRE(cv::imencode(".png", strip, png), Error, path << ": OpenCV cannot encode a PNG");
  write_file_atomic(path, std::string(png.begin(), png.end()));
  return tiles.size();
}

VideoInfo read_video_info(const std::string& path) {
  cv::VideoCapture cap(path);
  MOMP_REQUIRE(cap.isOpened(), Error, path << ": OpenCV cannot open it as a video");
  VideoInfo info;
  info.width = (int)cap.get(cv::CAP_PROP_FRAME_WIDTH);
  info.height = (int)cap.get(cv::CAP_PROP_FRAME_HEIGHT);
  info.fps = cap.get(cv::CAP_PROP_FPS);
  for (cv::Mat frame; cap.read(frame);) ++info.frames;
  return info;
}

Image read_image(const std::string& path) {
  MOMP_REQUIRE(std::filesystem::is_regular_file(path), Error, path << ": no such image file");
  const cv::Mat m = cv::imread(path, cv::IMREAD_COLOR);
  MOMP_REQUIRE(!m.empty(), Error, path << ": OpenCV cannot decode it as an image");
  Image out;
  out.width = m.cols;
  out.height = m.rows;
  out.bgr.assign(m.data, m.data + m.total() * m.elemSize());
  return out;
}

}  // namespace momp::render
