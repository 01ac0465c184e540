#include "vision_proc/detector.hpp"

#include <algorithm>
#include <cmath>

namespace vision {
namespace {

constexpr int kFixed = 1024;  // fixed-point scale of the coarse-scan scores
// An LED colour whose chroma (its distance from grey, in RGB units of 0-255)
// is below this is white for the tracker: scored by intensity, not chroma.
constexpr double kMinChromaNorm = 20.0;
// A class direction that the separation from the other classes' chroma leaves
// shorter than this (unit vectors: two nearly parallel colours) is kept as it was.
constexpr double kMinSeparatedNorm = 0.2;
// The local background (the ROI outline's mean score) is capped at this
// fraction of the seed level, so a blob that fills its ROI cannot raise its own background.
constexpr double kMaxBackgroundOfSeed = 0.5;

// Unit score direction and the score of the lit LED for an RGB colour.
// Coloured LEDs: the chroma direction (orthogonal to grey, so grey background
// of any brightness scores 0). A white LED has no chroma: use intensity.
void rgb_direction(const std::array<double, 3>& c, std::array<double, 3>& dir, double& full) {
  const double mean = (c[0] + c[1] + c[2]) / 3.0;
  std::array<double, 3> chroma{c[0] - mean, c[1] - mean, c[2] - mean};
  const double norm = std::sqrt(chroma[0] * chroma[0] + chroma[1] * chroma[1] + chroma[2] * chroma[2]);
  if (norm < kMinChromaNorm) {
    dir = {1.0 / 3, 1.0 / 3, 1.0 / 3};
    full = mean;
  } else {
    dir = {chroma[0] / norm, chroma[1] / norm, chroma[2] / norm};
    full = norm;
  }
}

inline int score_fixed(const std::uint8_t* p, const std::array<int, 3>& w, bool rgb) {
  return rgb ? w[0] * p[0] + w[1] * p[1] + w[2] * p[2] : w[0] * p[0];
}

inline double score_float(const std::uint8_t* p, const std::array<double, 3>& w, bool rgb) {
  return rgb ? w[0] * p[0] + w[1] * p[1] + w[2] * p[2] : w[0] * p[0];
}

}  // namespace

const char* reason_name(Reason r) {
  switch (r) {
    case Reason::Ok: return "ok";
    case Reason::NotFound: return "not_found";
    case Reason::TooSmall: return "too_small";
    case Reason::TooLarge: return "too_large";
    case Reason::NotRound: return "not_round";
    case Reason::TouchesBorder: return "touches_border";
    case Reason::TooBright: return "too_bright";
    case Reason::TooManyCandidates: return "too_many_candidates";
    case Reason::BadImage: return "bad_image";
  }
  return "unknown";
}

bool view_is_consistent(const ImageView& image) {
  if (!image.data || image.width <= 0 || image.height <= 0) return false;
  const int bpp = image.format == PixelFormat::Rgb8 ? 3 : image.format == PixelFormat::Gray8 ? 1 : 0;
  return bpp != 0 && image.stride >= image.width * bpp;
}

// Makes each coloured class's direction orthogonal to the other classes'
// chroma too, so that light of one LED scores 0 for the others: where the
// (additively rendered, virtual) target lies over the end-effector LED both
// centres stay unbiased. With red and green LEDs this gives R − B and G − B.
void separate_classes(std::vector<std::array<double, 3>>& dirs, const std::vector<LedClassConfig>& classes) {
  std::vector<std::array<double, 3>> chroma(dirs.size());
  std::vector<bool> coloured(dirs.size());
  for (size_t k = 0; k < dirs.size(); ++k) {
    double full;
    rgb_direction(classes[k].color, chroma[k], full);
    coloured[k] = !(chroma[k][0] == chroma[k][1] && chroma[k][1] == chroma[k][2]);
  }
  for (size_t k = 0; k < dirs.size(); ++k) {
    if (!coloured[k]) continue;
    std::array<double, 3> d = chroma[k];
    for (size_t j = 0; j < dirs.size(); ++j) {
      if (j == k || !coloured[j]) continue;
      const double dot = d[0] * chroma[j][0] + d[1] * chroma[j][1] + d[2] * chroma[j][2];
      for (int i = 0; i < 3; ++i) d[i] -= dot * chroma[j][i];
    }
    const double norm = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (norm > kMinSeparatedNorm) dirs[k] = {d[0] / norm, d[1] / norm, d[2] / norm};
  }
}

Detector::Detector(DetectorConfig config) : config_(std::move(config)) {
  config_.coarse_step = std::max(1, config_.coarse_step);
  config_.max_candidates = std::max(1, config_.max_candidates);
  std::vector<std::array<double, 3>> dirs(config_.classes.size());
  for (size_t k = 0; k < dirs.size(); ++k) {
    double full;
    rgb_direction(config_.classes[k].color, dirs[k], full);
  }
  if (config_.separate_classes) separate_classes(dirs, config_.classes);
  for (size_t k = 0; k < config_.classes.size(); ++k) {
    const auto& cc = config_.classes[k];
    for (int mode = 0; mode < 2; ++mode) {
      ClassScore cs{};
      double full = 0;
      if (mode == 0) {
        cs.weight_f = dirs[k];
        full = dirs[k][0] * cc.color[0] + dirs[k][1] * cc.color[1] + dirs[k][2] * cc.color[2];
      } else {
        cs.weight_f = {1.0, 0.0, 0.0};
        full = cc.gray_level;
      }
      for (int i = 0; i < 3; ++i) cs.weight[i] = static_cast<int>(std::lround(cs.weight_f[i] * kFixed));
      cs.seed = static_cast<int>(cc.seed_fraction * full * kFixed);
      cs.peak_max = static_cast<int>(std::min(cc.peak_max_fraction * full * kFixed, 1e9));
      cs.full = full;
      cs.low_fraction = cc.low_fraction;
      cs.high_fraction = std::max(cc.high_fraction, cc.low_fraction + 1e-3);
      (mode == 0 ? rgb_scores_ : gray_scores_).push_back(cs);
    }
  }
  boxes_.reserve(config_.max_candidates + 1);
}

int Detector::class_index(const std::string& name) const {
  for (int k = 0; k < class_count(); ++k)
    if (config_.classes[k].name == name) return k;
  return -1;
}

std::vector<LedDetection> Detector::detect(const ImageView& image) {
  std::vector<LedDetection> out(config_.classes.size());
  detect(image, out.data());
  return out;
}

void Detector::detect(const ImageView& image, LedDetection* out) {
  const bool ok = view_is_consistent(image);
  for (int k = 0; k < class_count(); ++k) {
    if (!ok) {
      out[k] = LedDetection{};
      out[k].reason = Reason::BadImage;
      continue;
    }
    detect_class(image, k, out[k]);
  }
}

void Detector::collect_seeds(const ImageView& image, const ClassScore& cs) {
  const bool rgb = image.format == PixelFormat::Rgb8;
  const int bpp = rgb ? 3 : 1;
  const int step = config_.coarse_step;
  const int reach = step + 1;  // seeds this close belong to one blob
  boxes_.clear();
  overflow_ = false;
  for (int y = step / 2; y < image.height; y += step) {
    const std::uint8_t* row = image.data + static_cast<std::ptrdiff_t>(y) * image.stride;
    for (int x = step / 2; x < image.width; x += step) {
      const int s = score_fixed(row + x * bpp, cs.weight, rgb);
      if (s < cs.seed) continue;
      bool joined = false;
      for (auto& b : boxes_) {
        if (x >= b.x0 - reach && x <= b.x1 + reach && y >= b.y0 - reach && y <= b.y1 + reach) {
          b.x0 = std::min(b.x0, x); b.x1 = std::max(b.x1, x);
          b.y1 = std::max(b.y1, y);
          b.peak = std::max(b.peak, s);
          joined = true;
          break;
        }
      }
      if (joined) continue;
      if (static_cast<int>(boxes_.size()) >= config_.max_candidates) {
        overflow_ = true;
        return;
      }
      boxes_.push_back(Box{x, y, x, y, s});
    }
  }
  // Row-major joining can split a U-shaped blob: merge boxes that touch.
  for (bool merged = true; merged;) {
    merged = false;
    for (std::size_t i = 0; i < boxes_.size() && !merged; ++i) {
      for (std::size_t j = i + 1; j < boxes_.size(); ++j) {
        Box& a = boxes_[i];
        const Box& b = boxes_[j];
        if (b.x0 > a.x1 + reach || a.x0 > b.x1 + reach || b.y0 > a.y1 + reach || a.y0 > b.y1 + reach) continue;
        a = Box{std::min(a.x0, b.x0), std::min(a.y0, b.y0), std::max(a.x1, b.x1), std::max(a.y1, b.y1),
                std::max(a.peak, b.peak)};
        boxes_.erase(boxes_.begin() + static_cast<std::ptrdiff_t>(j));  // no reallocation
        merged = true;
        break;
      }
    }
  }
}

bool Detector::refine(const ImageView& image, const ClassScore& cs, const LedClassConfig& cc,
                      const Box& box, LedDetection& out) const {
  const bool rgb = image.format == PixelFormat::Rgb8;
  const int bpp = rgb ? 3 : 1;
  const int m = config_.coarse_step + config_.roi_margin;
  const int x0 = std::max(0, box.x0 - m), x1 = std::min(image.width - 1, box.x1 + m);
  const int y0 = std::max(0, box.y0 - m), y1 = std::min(image.height - 1, box.y1 + m);
  // Local background: the mean score on the ROI's outline (the ROI extends
  // well past the blob), so a grey or unevenly lit scene does not add weight.
  double outline = 0;
  int n_outline = 0;
  for (int x = x0; x <= x1; ++x) {
    outline += score_float(image.data + static_cast<std::ptrdiff_t>(y0) * image.stride + x * bpp, cs.weight_f, rgb);
    outline += score_float(image.data + static_cast<std::ptrdiff_t>(y1) * image.stride + x * bpp, cs.weight_f, rgb);
    n_outline += 2;
  }
  for (int y = y0 + 1; y < y1; ++y) {
    const std::uint8_t* row = image.data + static_cast<std::ptrdiff_t>(y) * image.stride;
    outline += score_float(row + x0 * bpp, cs.weight_f, rgb) + score_float(row + x1 * bpp, cs.weight_f, rgb);
    n_outline += 2;
  }
  const double background =
      std::clamp(outline / std::max(1, n_outline), 0.0, kMaxBackgroundOfSeed * cs.seed / kFixed);
  const double span = cs.full - background;
  const double low = background + cs.low_fraction * span;
  const double inv_range = 1.0 / std::max(1e-6, (cs.high_fraction - cs.low_fraction) * span);
  double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0, syy = 0, peak = 0;
  bool border = false;
  for (int y = y0; y <= y1; ++y) {
    const std::uint8_t* row = image.data + static_cast<std::ptrdiff_t>(y) * image.stride;
    const double dy = y - y0;
    for (int x = x0; x <= x1; ++x) {
      const double s = score_float(row + x * bpp, cs.weight_f, rgb);
      if (s <= low) continue;
      peak = std::max(peak, s);
      const double w = std::min(1.0, (s - low) * inv_range);
      const double dx = x - x0;
      sw += w; sx += w * dx; sy += w * dy;
      sxx += w * dx * dx; sxy += w * dx * dy; syy += w * dy * dy;
      if (x == 0 || y == 0 || x == image.width - 1 || y == image.height - 1) border = true;
    }
  }
  out = LedDetection{};
  out.area = static_cast<float>(sw);
  if (sw <= 0) { out.reason = Reason::TooSmall; return false; }
  const double mu = sx / sw, mv = sy / sw;
  const double cxx = sxx / sw - mu * mu, cyy = syy / sw - mv * mv, cxy = sxy / sw - mu * mv;
  const double tr = 0.5 * (cxx + cyy), disc = std::sqrt(std::max(0.0, 0.25 * (cxx - cyy) * (cxx - cyy) + cxy * cxy));
  const double l1 = tr + disc, l2 = tr - disc;
  out.u = x0 + mu;
  out.v = y0 + mv;
  out.elongation = l2 > 0 ? static_cast<float>(std::sqrt(l1 / l2)) : 1e9f;
  out.fill = l2 > 0 ? static_cast<float>(sw / (4.0 * M_PI * std::sqrt(l1 * l2))) : 0.f;
  if (border) out.reason = Reason::TouchesBorder;
  else if (sw < cc.min_area) out.reason = Reason::TooSmall;
  else if (sw > cc.max_area) out.reason = Reason::TooLarge;
  else if (peak * kFixed > cs.peak_max) out.reason = Reason::TooBright;
  else if (out.elongation > cc.max_elongation || out.fill < cc.min_fill) out.reason = Reason::NotRound;
  else out.reason = Reason::Ok;
  out.valid = out.reason == Reason::Ok;
  return out.valid;
}

void Detector::detect_class(const ImageView& image, int k, LedDetection& out) {
  const bool rgb = image.format == PixelFormat::Rgb8;
  const ClassScore& cs = rgb ? rgb_scores_[k] : gray_scores_[k];
  const LedClassConfig& cc = config_.classes[k];
  collect_seeds(image, cs);
  out = LedDetection{};
  out.candidates = static_cast<int>(boxes_.size());
  if (overflow_) { out.reason = Reason::TooManyCandidates; return; }
  if (boxes_.empty()) { out.reason = Reason::NotFound; return; }
  // The largest accepted blob wins; with none accepted, report the largest.
  LedDetection best_valid, best_any;
  for (const Box& b : boxes_) {
    LedDetection d;
    refine(image, cs, cc, b, d);
    if (d.valid && d.area > best_valid.area) best_valid = d;
    if (d.area > best_any.area || best_any.reason == Reason::NotFound) best_any = d;
  }
  out = best_valid.valid ? best_valid : best_any;
  if (!out.valid) { out.u = out.v = 0; out.area = 0; }
  out.candidates = static_cast<int>(boxes_.size());
}

}  // namespace vision
