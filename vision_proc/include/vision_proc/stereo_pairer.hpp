// Pairs frames of two cameras by time stamp. Every frame leaves in exactly one
// output: with its partner when the two are at most max_dt apart, otherwise
// alone and flagged unpaired (when it can no longer be paired: its partner
// is too far off, or the same camera delivered the next frame first). With
// one camera every frame is its own complete set.
#pragma once

#include <array>
#include <cstdint>

#include "vision_proc/detector.hpp"

namespace vision {

constexpr int kMaxCameras = 2;
constexpr int kMaxLeds = 2;

struct FrameResult {
  std::int64_t utime = 0;
  std::int64_t seq = 0;
  std::array<LedDetection, kMaxLeds> leds{};
};

struct FrameSet {
  bool paired = false;                        // all cameras present and within max_dt
  std::array<bool, kMaxCameras> present{};
  std::array<FrameResult, kMaxCameras> frames{};
};

class StereoPairer {
 public:
  StereoPairer(int n_cameras, std::int64_t max_dt_us);
  int n_cameras() const { return n_cameras_; }
  std::int64_t max_dt_us() const { return max_dt_us_; }
  // Writes 0..2 completed sets to out and returns how many.
  int push(int camera, const FrameResult& frame, FrameSet out[2]);

 private:
  void emit_alone(int camera, FrameSet& out);
  int n_cameras_;
  std::int64_t max_dt_us_;
  std::array<bool, kMaxCameras> waiting_{};
  std::array<FrameResult, kMaxCameras> pending_{};
};

}  // namespace vision
