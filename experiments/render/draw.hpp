// Inside experiments/render only: the OpenCV form of the drawing (render.hpp has the public
// one), and a scratch directory for files that encoders and gnuplot write by name before they
// are put in place whole.
#pragma once
#include <string>

#include <opencv2/core.hpp>

#include "experiments/render/render.hpp"

namespace momp::render {

/// draw_frame as a cv::Mat (CV_8UC3, kCanvas x kCanvas).
cv::Mat draw_frame_mat(const float* frame, const FrameStyle& style);

/// The frame style of a predicted frame with expert `k` the argmax: tinted, numbered.
FrameStyle expert_style(size_t k);

/// A fresh directory under the system temporary directory, removed with everything in it when
/// the object goes (never throws then).
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& tag);
  ~ScratchDir();
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  std::string path(const std::string& name) const;

 private:
  std::string dir_;
};

/// The bytes of a file (an Error naming it when it cannot be read).
std::string read_file_bytes(const std::string& path);

}  // namespace momp::render
