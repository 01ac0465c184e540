#include "vision_proc/video_source.hpp"

#include <opencv2/imgproc.hpp>

#include <chrono>
#include <cstring>
#include <thread>

namespace vision {
namespace {
std::int64_t wall_utime() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch()).count();
}
bool is_index(const std::string& s) {
  return !s.empty() && s.size() < 4 && s.find_first_not_of("0123456789") == std::string::npos;
}
}  // namespace

bool frame_to_image(const cv::Mat& frame, PixelFormat format, std::int64_t utime, std::int64_t seq,
                    rig::image_t& out) {
  if (frame.empty() || frame.depth() != CV_8U || (frame.channels() != 1 && frame.channels() != 3)) return false;
  cv::Mat converted;
  const int bpp = format == PixelFormat::Rgb8 ? 3 : 1;
  if (format == PixelFormat::Rgb8)
    cv::cvtColor(frame, converted, frame.channels() == 3 ? cv::COLOR_BGR2RGB : cv::COLOR_GRAY2RGB);
  else if (frame.channels() == 3)
    cv::cvtColor(frame, converted, cv::COLOR_BGR2GRAY);
  else
    converted = frame;
  out.utime = utime;
  out.seq = seq;
  out.width = converted.cols;
  out.height = converted.rows;
  out.row_stride = converted.cols * bpp;
  out.pixel_format = format == PixelFormat::Rgb8 ? rig::image_t::RGB8 : rig::image_t::GRAY8;
  out.size = out.row_stride * out.height;
  out.data.resize(out.size);
  for (int y = 0; y < converted.rows; ++y)
    std::memcpy(out.data.data() + static_cast<std::size_t>(y) * out.row_stride, converted.ptr(y), out.row_stride);
  return true;
}

bool VideoSource::open(const CameraOptions& options, std::string* error) {
  options_ = options;
  is_file_ = !is_index(options.source) && options.source.rfind("/dev/", 0) != 0;
  bool ok = is_index(options.source) ? capture_.open(std::stoi(options.source)) : capture_.open(options.source);
  if (!ok || !capture_.isOpened()) {
    *error = "cannot open video source '" + options.source + "'";
    return false;
  }
  if (!is_file_ && options.width > 0) {  // ask a live camera for the configured size
    capture_.set(cv::CAP_PROP_FRAME_WIDTH, options.width);
    capture_.set(cv::CAP_PROP_FRAME_HEIGHT, options.height);
  }
  return true;
}

bool VideoSource::next(rig::image_t& out, std::string* error) {
  if (!capture_.read(frame_) || frame_.empty()) {
    if (!(is_file_ && options_.loop)) return false;
    capture_.set(cv::CAP_PROP_POS_FRAMES, 0);
    if (!capture_.read(frame_) || frame_.empty()) return false;
  }
  const cv::Mat* use = &frame_;
  if (options_.width > 0 && (frame_.cols != options_.width || frame_.rows != options_.height)) {
    if (!options_.resize) {
      *error = "source delivers " + std::to_string(frame_.cols) + "x" + std::to_string(frame_.rows) +
               ", the camera is configured " + std::to_string(options_.width) + "x" + std::to_string(options_.height) +
               " (use --resize and recalibrate, or fix the config)";
      return false;
    }
    cv::resize(frame_, resized_, cv::Size(options_.width, options_.height), 0, 0, cv::INTER_AREA);
    use = &resized_;
  }
  if (!frame_to_image(*use, options_.format, wall_utime(), seq_, out)) {
    *error = "unsupported frame type from the source";
    return false;
  }
  ++seq_;
  return true;
}

std::int64_t run_camera(VideoSource& source, const CameraOptions& options, lcm::LCM& lcm,
                        volatile std::sig_atomic_t* stop, std::string* error) {
  rig::image_t image;
  std::int64_t published = 0;
  const bool paced = options.rate_hz > 0;
  const auto period = std::chrono::duration<double>(paced ? 1.0 / options.rate_hz : 0.0);
  auto next_time = std::chrono::steady_clock::now();
  while (!(stop && *stop) && (options.max_frames < 0 || published < options.max_frames)) {
    if (paced) {
      std::this_thread::sleep_until(next_time);
      next_time += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
    }
    if (!source.next(image, error)) break;
    if (lcm.publish(options.channel, &image) != 0) {
      *error = "LCM publish failed on " + options.channel;
      break;
    }
    ++published;
  }
  return published;
}

}  // namespace vision
