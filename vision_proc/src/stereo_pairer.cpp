#include "vision_proc/stereo_pairer.hpp"

#include <cstdlib>
#include <stdexcept>

namespace vision {

StereoPairer::StereoPairer(int n_cameras, std::int64_t max_dt_us) : n_cameras_(n_cameras), max_dt_us_(max_dt_us) {
  if (n_cameras < 1 || n_cameras > kMaxCameras) throw std::invalid_argument("StereoPairer: 1 or 2 cameras");
}

void StereoPairer::emit_alone(int camera, FrameSet& out) {
  out = FrameSet{};
  out.paired = false;
  out.present[camera] = true;
  out.frames[camera] = pending_[camera];
  waiting_[camera] = false;
}

int StereoPairer::push(int camera, const FrameResult& frame, FrameSet out[2]) {
  if (camera < 0 || camera >= n_cameras_) return 0;
  if (n_cameras_ == 1) {
    out[0] = FrameSet{};
    out[0].paired = true;
    out[0].present[0] = true;
    out[0].frames[0] = frame;
    return 1;
  }
  int n = 0;
  if (waiting_[camera]) emit_alone(camera, out[n++]);  // its partner never came
  pending_[camera] = frame;
  waiting_[camera] = true;
  const int other = 1 - camera;
  if (!waiting_[other]) return n;
  if (std::llabs(pending_[0].utime - pending_[1].utime) <= max_dt_us_) {
    FrameSet& set = out[n++];
    set = FrameSet{};
    set.paired = true;
    set.present = {true, true};
    set.frames = pending_;
    waiting_ = {false, false};
    return n;
  }
  // Too far apart: the older frame can never be paired (stamps increase).
  const int older = pending_[0].utime < pending_[1].utime ? 0 : 1;
  emit_alone(older, out[n++]);
  return n;
}

}  // namespace vision
