// LED blob detector: I/O-free, allocation-free after construction.
//
// Each LED class has a linear per-pixel score (RGB8: projection of the pixel on
// the LED's chroma direction, so grey background and shading-independent
// greys score 0; GRAY8: the intensity). Pixels above a seed level on a coarse
// grid start candidate blobs; each candidate is refined at full resolution in
// a small ROI with a "soft mask" weight w = clamp((score - low) / (high - low)),
// which is the pixel's coverage for an anti-aliased uniform disk, so the
// weighted moments give the disk's centre to a few hundredths of a pixel
// without the brightness bias of plain intensity weighting. The levels are
// relative to the local background (the mean score on the ROI's outline).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace vision {

enum class PixelFormat : std::int8_t { Gray8 = 1, Rgb8 = 2 };

// A borrowed view of one image; rows of `stride` bytes, `width` pixels.
struct ImageView {
  const std::uint8_t* data = nullptr;
  int width = 0;
  int height = 0;
  int stride = 0;
  PixelFormat format = PixelFormat::Rgb8;
};

struct LedClassConfig {
  std::string name;
  std::array<double, 3> color{255, 255, 255};  // RGB of the lit LED (RGB8 images)
  double gray_level = 255;                      // intensity of the lit LED (GRAY8 images)
  // Score levels as fractions of the full LED score.
  double seed_fraction = 0.5;   // a coarse-grid pixel at or above this starts a blob
  double low_fraction = 0.12;   // weight 0 at or below (noise floor)
  double high_fraction = 0.9;   // weight 1 at or above
  double peak_max_fraction = 1e9;  // reject blobs whose peak is above (GRAY8: tells a dim LED from a bright one)
  double min_area = 4;          // px², sum of weights
  double max_area = 3000;
  double max_elongation = 1.5;  // major / minor axis of the second moments
  double min_fill = 0.6;        // area / (4π sqrt(det Σ)): 1 for a filled disk
};

struct DetectorConfig {
  std::vector<LedClassConfig> classes;
  int coarse_step = 2;          // coarse grid spacing, px (≤ the smallest LED radius)
  int roi_margin = 3;           // px around the coarse bounding box
  int max_candidates = 32;      // per class and image; more means a cluttered scene: invalid
  bool separate_classes = true; // score directions blind to the other LEDs (see detector.cpp)
};

enum class Reason : std::int8_t {
  Ok = 0,
  NotFound,         // no pixel above the seed level
  TooSmall,
  TooLarge,
  NotRound,         // elongated or not filled (partly occluded, reflection, streak)
  TouchesBorder,    // cut by the image edge: the centre would be biased
  TooBright,        // peak above the class's peak_max (another, brighter LED)
  TooManyCandidates,
  BadImage,
};
const char* reason_name(Reason r);
constexpr int kReasonCount = 9;

struct LedDetection {
  bool valid = false;
  double u = 0, v = 0;     // px, origin at the centre of the top-left pixel
  float area = 0;          // px² (0 when invalid)
  float elongation = 0;
  float fill = 0;
  int candidates = 0;      // candidate blobs seen for this class
  Reason reason = Reason::NotFound;
};

class Detector {
 public:
  explicit Detector(DetectorConfig config);
  const DetectorConfig& config() const { return config_; }
  int class_count() const { return static_cast<int>(config_.classes.size()); }
  int class_index(const std::string& name) const;  // -1 when not configured

  // Fills out[0..class_count()); out must hold class_count() entries.
  // Never allocates; a malformed view gives Reason::BadImage for every class.
  void detect(const ImageView& image, LedDetection* out);
  std::vector<LedDetection> detect(const ImageView& image);  // convenience (allocates)

 private:
  struct Box { int x0, y0, x1, y1; int peak; };
  struct ClassScore {
    std::array<int, 3> weight;  // fixed-point (×1024) score weights for r,g,b or grey
    int seed, peak_max;         // ×1024
    double full;                // score of the lit LED
    double low_fraction, high_fraction;
    std::array<double, 3> weight_f;
  };
  void detect_class(const ImageView& image, int k, LedDetection& out);
  void collect_seeds(const ImageView& image, const ClassScore& cs);
  bool refine(const ImageView& image, const ClassScore& cs, const LedClassConfig& cc,
              const Box& box, LedDetection& out) const;

  DetectorConfig config_;
  std::vector<ClassScore> rgb_scores_, gray_scores_;
  std::vector<Box> boxes_;   // capacity max_candidates + 1, reused
  bool overflow_ = false;
};

bool view_is_consistent(const ImageView& image);

}  // namespace vision
