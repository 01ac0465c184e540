#include "vision_proc/tracker.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "vision_proc/image_check.hpp"

namespace vision {
namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}

Tracker::Tracker(TrackerConfig config, std::vector<rig::Camera> cameras)
    : config_(std::move(config)),
      cameras_(std::move(cameras)),
      detector_(config_.detector),
      pairer_(static_cast<int>(cameras_.size()), config_.max_pair_dt_us) {
  if (detector_.class_count() < 1 || detector_.class_count() > kMaxLeds)
    throw std::invalid_argument("Tracker: 1 or 2 LED classes");
  target_class_ = detector_.class_index("target");
}

int Tracker::camera_index(const std::string& channel) const {
  for (int i = 0; i < n_cameras(); ++i)
    if (cameras_[i].channel == channel) return i;
  return -1;
}

int Tracker::on_image(int camera, const rig::image_t& image, rig::vision_features_t out[2], std::string* problem) {
  if (camera < 0 || camera >= n_cameras()) return 0;
  ++counters_.frames[camera];
  if (seen_[camera] && image.seq > last_seq_[camera] + 1) counters_.seq_gaps += image.seq - last_seq_[camera] - 1;
  seen_[camera] = true;
  last_seq_[camera] = image.seq;

  ImageView view;
  const std::string why = check_image(image, cameras_[camera].width, cameras_[camera].height, &view);
  if (!why.empty()) {
    ++counters_.bad_images;
    if (problem) *problem = why;
    return 0;
  }
  FrameResult frame;
  frame.utime = image.utime;
  frame.seq = image.seq;
  detector_.detect(view, frame.leds.data());
  for (int k = 0; k < detector_.class_count(); ++k) ++counters_.reasons[k][static_cast<int>(frame.leds[k].reason)];

  const int n = pairer_.push(camera, frame, sets_);
  for (int i = 0; i < n; ++i) {
    if (!sets_[i].paired) ++counters_.unpaired_frames;
    fill(sets_[i], out[i]);
  }
  counters_.published += n;
  return n;
}

void Tracker::count_undecodable(int camera) {
  if (camera < 0 || camera >= n_cameras()) return;
  ++counters_.frames[camera];
  ++counters_.bad_images;
}

void Tracker::fill(const FrameSet& set, rig::vision_features_t& msg) {
  const int nc = n_cameras();
  msg.utime = 0;
  msg.seq = seq_++;
  msg.n_cameras = static_cast<std::int8_t>(nc);
  msg.source_utime.assign(nc, 0);
  msg.source_seq.assign(nc, -1);
  msg.paired = set.paired;
  msg.n = static_cast<std::int8_t>(2 * nc);
  msg.ee.assign(2 * nc, kNaN);
  msg.target.assign(2 * nc, kNaN);
  msg.ee_valid.assign(nc, false);
  msg.target_valid.assign(nc, false);
  msg.ee_area.assign(nc, 0.f);
  msg.target_area.assign(nc, 0.f);
  msg.processing_ns = 0;
  for (int c = 0; c < nc; ++c) {
    if (!set.present[c]) continue;
    const FrameResult& f = set.frames[c];
    msg.source_utime[c] = f.utime;
    msg.source_seq[c] = f.seq;
    const LedDetection& ee = f.leds[0];
    if (ee.valid) {
      msg.ee[2 * c] = ee.u;
      msg.ee[2 * c + 1] = ee.v;
      msg.ee_valid[c] = true;
      msg.ee_area[c] = ee.area;
    }
    if (target_class_ >= 0 && f.leds[target_class_].valid) {
      const LedDetection& t = f.leds[target_class_];
      msg.target[2 * c] = t.u;
      msg.target[2 * c + 1] = t.v;
      msg.target_valid[c] = true;
      msg.target_area[c] = t.area;
    }
  }
  for (int i = 0; i < 3; ++i) msg.ee_xyz[i] = msg.target_xyz[i] = kNaN;
  msg.has_triangulation = false;
  if (config_.triangulate && nc == 2 && set.paired) {
    const bool ee_ok = triangulate(0, set, msg.ee_xyz);
    const bool target_ok = target_class_ >= 0 && triangulate(target_class_, set, msg.target_xyz);
    msg.has_triangulation = ee_ok && target_ok;
  }
}

bool Tracker::triangulate(int led, const FrameSet& set, double xyz[3]) const {
  cv::Mat points[2];
  cv::Matx34d projection[2];
  for (int c = 0; c < 2; ++c) {
    const LedDetection& d = set.frames[c].leds[led];
    if (!d.valid) return false;
    const rig::Camera& cam = cameras_[c];
    const cv::Matx33d k(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
    const cv::Matx<double, 1, 5> dist(cam.distortion[0], cam.distortion[1], cam.distortion[2], cam.distortion[3],
                                      cam.distortion[4]);
    const cv::Matx<double, 1, 2> px(d.u, d.v);
    cv::Mat normalized;
    cv::undistortPoints(cv::Mat(px).reshape(2), normalized, k, dist);  // → normalized image coordinates
    points[c] = normalized.reshape(1).t();                             // 2×1
    for (int r = 0; r < 3; ++r) {
      for (int col = 0; col < 3; ++col) projection[c](r, col) = cam.rotation(r, col);
      projection[c](r, 3) = cam.translation(r);
    }
  }
  cv::Mat homogeneous;
  cv::triangulatePoints(projection[0], projection[1], points[0], points[1], homogeneous);
  homogeneous.convertTo(homogeneous, CV_64F);
  const double w = homogeneous.at<double>(3, 0);
  if (std::abs(w) < 1e-12) return false;
  for (int i = 0; i < 3; ++i) xyz[i] = homogeneous.at<double>(i, 0) / w;
  return true;
}

}  // namespace vision
