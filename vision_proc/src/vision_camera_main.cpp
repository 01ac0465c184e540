// vision_camera: publishes a cv::VideoCapture source (V4L2 camera, video file)
// as image_t on a rig camera's channel, so the tracker runs unchanged on real cameras.
#include <csignal>
#include <cstdio>
#include <string>

#include "rig_common/config.hpp"
#include "rig_common/netns.hpp"
#include "vision_proc/video_source.hpp"

namespace {
volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }
const char* kUsage =
    "usage: vision_camera --rig RIG --camera NAME --source SRC [options]\n"
    "\n"
    "Publishes frames of SRC as image_t on the camera's channel (config cameras[].channel).\n"
    "  --rig NAME        rig name or rig file (camera size, channel, format, rate)\n"
    "  --camera NAME     camera name in the rig file (e.g. left, right, camera)\n"
    "  --source SRC      V4L2 index (0), device path (/dev/video2) or a video file/URL\n"
    "  --channel CH      override the channel\n"
    "  --format F        RGB8 or GRAY8 (default: the camera's pixel_format)\n"
    "  --rate HZ         pace playback (default: the camera's rate_hz for files, 0 = as delivered)\n"
    "  --loop            restart a video file at its end\n"
    "  --resize          scale frames of another size to the configured size\n"
    "  --frames N        stop after N frames\n"
    "  --lcm-url URL     LCM URL (default: LCM_DEFAULT_URL, else config/transport.yaml)\n";
}  // namespace

int main(int argc, char** argv) {
  std::string rig_name, camera_name, url_arg, format, channel;
  vision::CameraOptions o;
  double rate = -1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) { std::fprintf(stderr, "vision_camera: %s needs a value\n", a.c_str()); std::exit(2); }
      return argv[++i];
    };
    try {
      if (a == "--help" || a == "-h") { std::printf("%s", kUsage); return 0; }
      else if (a == "--rig") rig_name = value();
      else if (a == "--camera") camera_name = value();
      else if (a == "--source") o.source = value();
      else if (a == "--channel") channel = value();
      else if (a == "--format") format = value();
      else if (a == "--rate") rate = std::stod(value());
      else if (a == "--loop") o.loop = true;
      else if (a == "--resize") o.resize = true;
      else if (a == "--frames") o.max_frames = std::stoll(value());
      else if (a == "--lcm-url") url_arg = value();
      else { std::fprintf(stderr, "vision_camera: unknown argument %s\n%s", a.c_str(), kUsage); return 2; }
    } catch (const std::exception&) {
      std::fprintf(stderr, "vision_camera: bad value for %s\n", a.c_str());
      return 2;
    }
  }
  if (rig_name.empty() || camera_name.empty() || o.source.empty()) {
    std::fprintf(stderr, "vision_camera: --rig, --camera and --source are required\n%s", kUsage);
    return 2;
  }
  std::string url;
  double camera_rate = 0;
  try {
    const rig::Rig rig = rig::load_rig(rig_name);
    const rig::Camera& cam = rig.camera(camera_name);
    o.channel = channel.empty() ? cam.channel : channel;
    o.width = cam.width;
    o.height = cam.height;
    if (format.empty()) format = cam.pixel_format;
    camera_rate = cam.rate_hz;
    url = rig::lcm_url(url_arg);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vision_camera: configuration error: %s\n", e.what());
    return 2;
  }
  if (format != "RGB8" && format != "GRAY8") {
    std::fprintf(stderr, "vision_camera: --format must be RGB8 or GRAY8\n");
    return 2;
  }
  o.format = format == "RGB8" ? vision::PixelFormat::Rgb8 : vision::PixelFormat::Gray8;
  if (url.rfind("file://", 0) != 0 && url.rfind("memq://", 0) != 0) rig::require_isolated("vision_camera");

  vision::VideoSource source;
  std::string error;
  if (!source.open(o, &error)) { std::fprintf(stderr, "vision_camera: %s\n", error.c_str()); return 1; }
  o.rate_hz = rate >= 0 ? rate : (source.is_file() ? camera_rate : 0.0);
  lcm::LCM lc(url);
  if (!lc.good()) { std::fprintf(stderr, "vision_camera: cannot open LCM at %s\n", url.c_str()); return 1; }
  struct sigaction sa{};
  sa.sa_handler = on_signal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  std::fprintf(stderr, "vision_camera: %s -> %s (%s %dx%d)\n", o.source.c_str(), o.channel.c_str(), format.c_str(),
               o.width, o.height);
  const std::int64_t n = vision::run_camera(source, o, lc, &g_stop, &error);
  std::fprintf(stderr, "vision_camera: %lld frames published\n", static_cast<long long>(n));
  if (!error.empty()) { std::fprintf(stderr, "vision_camera: %s\n", error.c_str()); return 1; }
  return 0;
}
