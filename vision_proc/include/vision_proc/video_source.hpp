// A camera source backed by cv::VideoCapture (V4L2 device index or path,
// video file, any OpenCV-readable stream) publishing image_t frames.
#pragma once

#include <lcm/lcm-cpp.hpp>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include <csignal>
#include <cstdint>
#include <string>

#include "rig/image_t.hpp"
#include "vision_proc/detector.hpp"

namespace vision {

// BGR (or grey) OpenCV frame → image_t of the requested format; false if the
// frame is empty or not 8-bit with 1 or 3 channels.
bool frame_to_image(const cv::Mat& frame, PixelFormat format, std::int64_t utime, std::int64_t seq,
                    rig::image_t& out);

struct CameraOptions {
  std::string source;          // "0" → /dev/video0 by index; anything else a path or URL
  std::string channel;
  PixelFormat format = PixelFormat::Rgb8;
  int width = 0, height = 0;   // the configured size; frames of another size are an error...
  bool resize = false;         // ...unless resized (which changes the intrinsics: recalibrate)
  double rate_hz = 0;          // pace file playback; 0: as fast as the source delivers
  bool loop = false;           // restart a file at its end
  std::int64_t max_frames = -1;
};

class VideoSource {
 public:
  bool open(const CameraOptions& options, std::string* error);
  // Next frame as image_t; false at the end of a file (after looping, if asked) or on error.
  bool next(rig::image_t& out, std::string* error);
  bool is_file() const { return is_file_; }

 private:
  CameraOptions options_;
  cv::VideoCapture capture_;
  cv::Mat frame_, resized_;
  std::int64_t seq_ = 0;
  bool is_file_ = false;
};

// Publishes frames until the source ends, max_frames, or *stop. Returns the
// number published; *error set on failure.
std::int64_t run_camera(VideoSource& source, const CameraOptions& options, lcm::LCM& lcm,
                        volatile std::sig_atomic_t* stop, std::string* error);

}  // namespace vision
