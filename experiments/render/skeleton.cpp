// The skeleton drawing of the Progressive Transformers code (plot_videos.py `draw_frame_2D`,
// `getSkeletalModelStructure`, `get_bone_colour`; docs/rendering.md): the bone list with the
// wrists left out, PT's colour per bone group, its scale, offset and skip rule.
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "core/error.hpp"
#include "experiments/data/corpus.hpp"
#include "experiments/render/draw.hpp"

namespace momp::render {

namespace {

/// Colour groups of PT's get_bone_colour, in BGR: the head, the shoulders, each arm's upper and
/// lower part, and one colour per finger (the palm bone to the finger's base and its chain).
enum Group { kHead, kShoulder, kUpperArmA, kLowerArmA, kUpperArmB, kLowerArmB, kFinger0 };
constexpr Bgr kGroupColour[] = {
    {0, 153, 0},      // head
    {0, 0, 255},      // shoulders
    {0, 102, 204},    // upper arm, joints 2-3
    {0, 204, 204},    // lower arm, elbow 3 to hand root 29
    {0, 153, 0},      // upper arm, joints 5-6
    {0, 204, 0},      // lower arm, elbow 6 to hand root 8
    {0, 0, 255},      // finger 0 (both hands)
    {51, 255, 51},    // finger 1
    {255, 0, 0},      // finger 2
    {204, 153, 255},  // finger 3
    {51, 255, 255},   // finger 4
};

struct Bone {
  int from, to, group;
};

/// PT's 47 drawing edges (docs/model.md, Joint layout and bones): the body, then the hand
/// rooted at 8 (reached from elbow 6) and the one rooted at 29 (from elbow 3), each with five
/// fingers of a palm edge and three chain edges.
std::vector<Bone> make_bones() {
  std::vector<Bone> bones = {{0, 1, kHead},     {1, 2, kShoulder},  {2, 3, kUpperArmA}, {3, 29, kLowerArmA},
                             {1, 5, kShoulder}, {5, 6, kUpperArmB}, {6, 8, kLowerArmB}};
  for (int root : {8, 29})
    for (int finger = 0; finger < 5; ++finger) {
      const int base = root + 1 + 4 * finger;
      bones.push_back({root, base, kFinger0 + finger});
      for (int j = base; j < base + 3; ++j) bones.push_back({j, j + 1, kFinger0 + finger});
    }
  return bones;
}

const std::vector<Bone>& bones() {
  static const std::vector<Bone> b = make_bones();
  return b;
}

cv::Scalar scalar(Bgr c) { return cv::Scalar(c.b, c.g, c.r); }

Bgr mix(Bgr a, Bgr b, double weight_b) {
  auto m = [&](uint8_t x, uint8_t y) { return (uint8_t)std::lround((1.0 - weight_b) * x + weight_b * y); };
  return {m(a.b, b.b), m(a.g, b.g), m(a.r, b.r)};
}

/// PT's skip rule (an endpoint coordinate below -100, where its data marks missing joints),
/// plus what would overflow the integer pixel coordinates.
bool drawable(double x, double y) {
  return std::isfinite(x) && std::isfinite(y) && x > -100.0 && y > -100.0 && x < 1e5 && y < 1e5;
}

// Scale and offset of plot_videos.py: the stored values are pose / 3 (docs/model.md, Skeleton
// frame format), PT multiplies by 3, then by 10 * 12 * 2 = 240 pixels, and moves the neck to
// (350, 250).
constexpr double kUnitsToPixels = 3.0 * 240.0;
constexpr double kOffsetX = 350.0, kOffsetY = 250.0;

}  // namespace

Bgr expert_colour(size_t k) {
  // The ten colours of matplotlib's tab10 palette, in BGR.
  static constexpr Bgr kPalette[] = {{180, 119, 31},  {14, 127, 255}, {44, 160, 44},   {40, 39, 214},
                                     {189, 103, 148}, {75, 86, 140},  {194, 119, 227}, {127, 127, 127},
                                     {34, 189, 188},  {207, 190, 23}};
  return kPalette[k % (sizeof kPalette / sizeof kPalette[0])];
}

size_t AlphaTable::argmax(size_t t) const {
  MOMP_CHECK(t < frames && experts > 0, "AlphaTable::argmax: frame " << t << " of " << frames);
  const float* r = row(t);
  size_t best = 0;
  for (size_t k = 1; k < experts; ++k)
    if (r[k] > r[best]) best = k;
  return best;
}

FrameStyle expert_style(size_t k) {
  FrameStyle s;
  s.tinted = true;
  s.tint = expert_colour(k);
  s.label = std::to_string(k);
  return s;
}

cv::Mat draw_frame_mat(const float* frame, const FrameStyle& style) {
  cv::Mat img(kCanvas, kCanvas, CV_8UC3, cv::Scalar(255, 255, 255));
  // PT's separator at the left edge, between frames put side by side.
  cv::line(img, {1, 0}, {1, kCanvas - 1}, cv::Scalar(0, 0, 0), 2);
  auto joint = [&](int j) {
    return cv::Point2d(frame[3 * j] * kUnitsToPixels + kOffsetX,
                       frame[3 * j + 1] * kUnitsToPixels + kOffsetY);
  };
  for (const Bone& b : bones()) {
    const cv::Point2d p = joint(b.from), q = joint(b.to);
    if (!drawable(p.x, p.y) || !drawable(q.x, q.y)) continue;
    // A filled ellipse of half-width 1 px along the bone (PT's draw_line), antialiased.
    const cv::Point centre((int)((p.x + q.x) / 2), (int)((p.y + q.y) / 2));
    const int half_length = (int)(std::hypot(p.x - q.x, p.y - q.y) / 2);
    const double angle = std::atan2(p.x - q.x, p.y - q.y) * 180.0 / M_PI;
    Bgr colour = kGroupColour[b.group];
    if (style.tinted) colour = mix(colour, style.tint, 0.65);
    cv::ellipse(img, centre, cv::Size(1, half_length), -angle, 0.0, 360.0, scalar(colour), cv::FILLED,
                cv::LINE_AA);
  }
  if (!style.label.empty())
    cv::putText(img, style.label, {24, 72}, cv::FONT_HERSHEY_SIMPLEX, 2.0, scalar(style.tint), 4,
                cv::LINE_AA);
  if (!style.caption.empty()) {
    int baseline = 0;
    const cv::Size size = cv::getTextSize(style.caption, cv::FONT_HERSHEY_SIMPLEX, 1.0, 2, &baseline);
    cv::putText(img, style.caption, {(kCanvas - size.width) / 2, 600}, cv::FONT_HERSHEY_SIMPLEX, 1.0,
                scalar(style.caption_colour), 2, cv::LINE_AA);
  }
  return img;
}

Image draw_frame(const float* frame, const FrameStyle& style) {
  const cv::Mat m = draw_frame_mat(frame, style);
  Image out;
  out.width = m.cols;
  out.height = m.rows;
  out.bgr.assign(m.data, m.data + m.total() * m.elemSize());
  return out;
}

size_t frame_count(const std::vector<float>& values, const std::string& what) {
  MOMP_REQUIRE(values.size() % kFrameValues == 0, ShapeError,
               what << ": " << values.size() << " values are not whole frames of " << kFrameValues);
  return values.size() / kFrameValues;
}

}  // namespace momp::render
