// Test images: anti-aliased disks rendered by supersampling, on a flat
// background, with optional Gaussian noise. Coordinates: origin at the centre
// of the top-left pixel, like the detector.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "vision_proc/detector.hpp"

namespace vision::testing {

struct Disk {
  double u, v, radius;
  std::array<double, 3> color;
};

struct Canvas {
  int width, height, channels;
  std::vector<double> pixels;  // linear, row-major, channels interleaved
  Canvas(int w, int h, int ch, std::array<double, 3> background) : width(w), height(h), channels(ch),
      pixels(static_cast<std::size_t>(w) * h * ch) {
    for (std::size_t i = 0; i < pixels.size(); ++i) pixels[i] = background[i % ch];
  }
  // Fraction of pixel (x, y) inside the disk, by n×n supersampling of edge pixels.
  static double coverage(const Disk& d, int x, int y, int n) {
    const double dx = std::abs(x - d.u), dy = std::abs(y - d.v);
    const double near = std::hypot(std::max(0.0, dx - 0.5), std::max(0.0, dy - 0.5));
    const double far = std::hypot(dx + 0.5, dy + 0.5);
    if (near >= d.radius) return 0.0;
    if (far <= d.radius) return 1.0;
    int inside = 0;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        const double px = x - 0.5 + (i + 0.5) / n, py = y - 0.5 + (j + 0.5) / n;
        if ((px - d.u) * (px - d.u) + (py - d.v) * (py - d.v) <= d.radius * d.radius) ++inside;
      }
    return static_cast<double>(inside) / (n * n);
  }
  void draw(const Disk& d, int n = 32) {
    const int x0 = std::max(0, static_cast<int>(std::floor(d.u - d.radius - 1)));
    const int x1 = std::min(width - 1, static_cast<int>(std::ceil(d.u + d.radius + 1)));
    const int y0 = std::max(0, static_cast<int>(std::floor(d.v - d.radius - 1)));
    const int y1 = std::min(height - 1, static_cast<int>(std::ceil(d.v + d.radius + 1)));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const double c = coverage(d, x, y, n);
        if (c <= 0) continue;
        double* p = &pixels[(static_cast<std::size_t>(y) * width + x) * channels];
        for (int ch = 0; ch < channels; ++ch) p[ch] = (1 - c) * p[ch] + c * d.color[ch];
      }
  }
  // Light added on top (the simulator's virtual target), anti-aliased like draw().
  void add(const Disk& d, int n = 32) {
    for (int y = std::max(0, static_cast<int>(d.v - d.radius - 1)); y <= std::min(height - 1, static_cast<int>(d.v + d.radius + 2)); ++y)
      for (int x = std::max(0, static_cast<int>(d.u - d.radius - 1)); x <= std::min(width - 1, static_cast<int>(d.u + d.radius + 2)); ++x) {
        const double c = coverage(d, x, y, n);
        double* p = &pixels[(static_cast<std::size_t>(y) * width + x) * channels];
        for (int ch = 0; ch < channels; ++ch) p[ch] += c * d.color[ch];
      }
  }
  // Flat-colour rectangle (an occluder), hard-edged.
  void fill_rect(int x0, int y0, int x1, int y1, std::array<double, 3> color) {
    for (int y = std::max(0, y0); y <= std::min(height - 1, y1); ++y)
      for (int x = std::max(0, x0); x <= std::min(width - 1, x1); ++x)
        for (int ch = 0; ch < channels; ++ch)
          pixels[(static_cast<std::size_t>(y) * width + x) * channels + ch] = color[ch];
  }
  // 8-bit image with optional Gaussian noise (sigma in grey levels).
  std::vector<std::uint8_t> quantize(double noise_sigma = 0, std::uint32_t seed = 1) const {
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 1.0);
    std::vector<std::uint8_t> out(pixels.size());
    for (std::size_t i = 0; i < pixels.size(); ++i) {
      const double v = pixels[i] + (noise_sigma > 0 ? noise_sigma * noise(rng) : 0.0);
      out[i] = static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
    return out;
  }
  ImageView view(const std::vector<std::uint8_t>& bytes) const {
    return ImageView{bytes.data(), width, height, width * channels,
                     channels == 3 ? PixelFormat::Rgb8 : PixelFormat::Gray8};
  }
};

inline const std::array<double, 3> kRed{255, 40, 40};
inline const std::array<double, 3> kGreen{40, 255, 40};
inline const std::array<double, 3> kDark{25, 25, 30};

inline DetectorConfig two_led_config() {
  DetectorConfig c;
  LedClassConfig ee;
  ee.name = "end_effector";
  ee.color = kRed;
  ee.gray_level = 255;
  LedClassConfig target;
  target.name = "target";
  target.color = kGreen;
  target.gray_level = 150;
  c.classes = {ee, target};
  return c;
}

}  // namespace vision::testing
