// The tracker core of vision_proc: image_t in, vision_features_t out. No I/O;
// deterministic (same images in the same order give the same messages; the
// caller stamps utime and processing_ns).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "rig/image_t.hpp"
#include "rig/vision_features_t.hpp"
#include "rig_common/kinematics.hpp"
#include "vision_proc/detector.hpp"
#include "vision_proc/stereo_pairer.hpp"

namespace vision {

struct TrackerConfig {
  DetectorConfig detector;          // class 0: end_effector; class 1: target (if the rig has one)
  std::int64_t max_pair_dt_us = 16667;
  bool triangulate = true;
};

struct TrackerCounters {
  std::array<std::int64_t, kMaxCameras> frames{};     // images received per camera
  std::int64_t bad_images = 0;                         // rejected before detection
  std::int64_t unpaired_frames = 0;                    // left without a stereo partner
  std::int64_t seq_gaps = 0;                           // frames missing by image seq
  std::int64_t published = 0;
  std::array<std::array<std::int64_t, kReasonCount>, kMaxLeds> reasons{};  // per LED, per Reason
};

class Tracker {
 public:
  Tracker(TrackerConfig config, std::vector<rig::Camera> cameras);
  int n_cameras() const { return static_cast<int>(cameras_.size()); }
  const std::vector<rig::Camera>& cameras() const { return cameras_; }
  const TrackerConfig& config() const { return config_; }
  const TrackerCounters& counters() const { return counters_; }
  int camera_index(const std::string& channel) const;  // -1 if not a camera channel

  // Handles one frame; writes 0..2 messages to publish into out and returns
  // how many. A bad image writes nothing and sets *problem to the reason.
  int on_image(int camera, const rig::image_t& image, rig::vision_features_t out[2], std::string* problem);
  // A frame on a camera channel that did not even decode as image_t.
  void count_undecodable(int camera);

 private:
  void fill(const FrameSet& set, rig::vision_features_t& msg);
  bool triangulate(int led, const FrameSet& set, double xyz[3]) const;

  TrackerConfig config_;
  std::vector<rig::Camera> cameras_;
  Detector detector_;
  StereoPairer pairer_;
  int target_class_ = -1;
  TrackerCounters counters_;
  std::array<std::int64_t, kMaxCameras> last_seq_{};
  std::array<bool, kMaxCameras> seen_{};
  std::int64_t seq_ = 0;
  FrameSet sets_[2];
};

}  // namespace vision
