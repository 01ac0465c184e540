#include "vision_proc/vision_config.hpp"

#include <algorithm>
#include <cmath>

namespace vision {
namespace {

template <class T>
T get_or(const YAML::Node& node, const char* key, T fallback) {
  if (!node || !node[key] || node[key].IsNull()) return fallback;
  try {
    return node[key].as<T>();
  } catch (const YAML::Exception&) {
    throw rig::ConfigError(std::string("vision.yaml: bad value for '") + key + "'");
  }
}

LedClassConfig led_class(const std::string& name, const YAML::Node& rig_led, const YAML::Node& tuning) {
  LedClassConfig c;
  c.name = name;
  const YAML::Node color = rig_led["color"];
  if (!color || !color.IsSequence() || color.size() != 3)
    throw rig::ConfigError("rig leds." + name + ".color must be [r, g, b]");
  for (int i = 0; i < 3; ++i) c.color[i] = color[i].as<double>();
  c.gray_level = get_or(tuning, "gray_level", 0.299 * c.color[0] + 0.587 * c.color[1] + 0.114 * c.color[2]);
  c.seed_fraction = get_or(tuning, "seed_fraction", c.seed_fraction);
  c.low_fraction = get_or(tuning, "low_fraction", c.low_fraction);
  c.high_fraction = get_or(tuning, "high_fraction", c.high_fraction);
  c.peak_max_fraction = get_or(tuning, "peak_max_fraction", c.peak_max_fraction);
  c.min_area = get_or(tuning, "min_area", c.min_area);
  c.max_area = get_or(tuning, "max_area", c.max_area);
  c.max_elongation = get_or(tuning, "max_elongation", c.max_elongation);
  c.min_fill = get_or(tuning, "min_fill", c.min_fill);
  if (!(c.low_fraction >= 0 && c.low_fraction < c.high_fraction && c.seed_fraction > c.low_fraction &&
        c.min_area >= 0 && c.max_area > c.min_area && c.max_elongation >= 1 && c.gray_level > 0))
    throw rig::ConfigError("vision.yaml: inconsistent levels for LED '" + name + "'");
  return c;
}

}  // namespace

TrackerConfig tracker_config(const rig::Rig& rig, const YAML::Node& vision) {
  TrackerConfig tc;
  const YAML::Node leds = rig.raw["leds"];
  if (!leds || !leds["end_effector"]) throw rig::ConfigError(rig.path + ": leds.end_effector is missing");
  if (rig.cameras.empty() || rig.cameras.size() > static_cast<std::size_t>(kMaxCameras))
    throw rig::ConfigError(rig.path + ": vision_proc handles 1 or 2 cameras");
  const YAML::Node tuning = vision["leds"];
  for (const char* name : {"end_effector", "target"}) {
    if (!leds[name]) continue;
    const YAML::Node t = tuning && tuning[name] ? tuning[name] : YAML::Node();
    tc.detector.classes.push_back(led_class(name, leds[name], t));
  }
  // GRAY8 cannot tell colours apart: with two LEDs of different luminance, split
  // at the midpoint unless the file sets the levels explicitly.
  if (tc.detector.classes.size() == 2) {
    auto& a = tc.detector.classes[0];
    auto& b = tc.detector.classes[1];
    auto& dim = a.gray_level < b.gray_level ? a : b;
    auto& bright = a.gray_level < b.gray_level ? b : a;
    const double mid = 0.5 * (dim.gray_level + bright.gray_level);
    const auto explicit_key = [&](const LedClassConfig& c, const char* key) {
      return tuning && tuning[c.name] && tuning[c.name][key];
    };
    if (bright.gray_level - dim.gray_level > 20) {
      if (!explicit_key(dim, "peak_max_fraction")) dim.peak_max_fraction = mid / dim.gray_level;
      if (!explicit_key(bright, "seed_fraction"))
        bright.seed_fraction = std::max(bright.seed_fraction, mid / bright.gray_level);
    }
  }
  tc.detector.coarse_step = get_or(vision, "coarse_step", tc.detector.coarse_step);
  tc.detector.roi_margin = get_or(vision, "roi_margin", tc.detector.roi_margin);
  tc.detector.max_candidates = get_or(vision, "max_candidates", tc.detector.max_candidates);
  tc.detector.separate_classes = get_or(vision, "separate_classes", tc.detector.separate_classes);
  if (tc.detector.coarse_step < 1 || tc.detector.coarse_step > 8 || tc.detector.roi_margin < 1 ||
      tc.detector.max_candidates < 1)
    throw rig::ConfigError("vision.yaml: coarse_step 1..8, roi_margin >= 1, max_candidates >= 1");
  double max_rate = 0;
  for (const auto& c : rig.cameras) max_rate = std::max(max_rate, c.rate_hz);
  double min_rate = max_rate;
  for (const auto& c : rig.cameras) min_rate = std::min(min_rate, c.rate_hz);
  if (!(min_rate > 0)) throw rig::ConfigError(rig.path + ": camera rate_hz must be > 0");
  const double max_dt = get_or(vision, "max_pair_dt_s", 0.5 / min_rate);
  if (!(max_dt > 0)) throw rig::ConfigError("vision.yaml: max_pair_dt_s must be > 0");
  tc.max_pair_dt_us = static_cast<std::int64_t>(std::llround(max_dt * 1e6));
  tc.triangulate = get_or(vision, "triangulate", true);
  return tc;
}

TrackerConfig load_tracker_config(const rig::Rig& rig) {
  return tracker_config(rig, rig::process_config("vision", rig.name));
}

}  // namespace vision
