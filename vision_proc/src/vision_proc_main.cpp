// vision_proc: the LED tracker process. Thin main over vision::Tracker.
#include <lcm/lcm-cpp.hpp>
#include <poll.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "rig_common/config.hpp"
#include "rig_common/netns.hpp"
#include "vision_proc/status_report.hpp"
#include "vision_proc/tracker.hpp"
#include "vision_proc/vision_config.hpp"

namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

const char* kUsage =
    "usage: vision_proc --rig powercube7|vertical2 [--lcm-url URL] [--publish-url URL] [--check]\n"
    "\n"
    "Tracks the end-effector and target LEDs in the rig's camera channels\n"
    "(config/rigs/<rig>.yaml cameras[].channel, settings in config/vision.yaml)\n"
    "and publishes VISION_FEATURES and PROCESS_STATUS (1 Hz).\n"
    "\n"
    "  --rig NAME         rig name or path of a rig file (required)\n"
    "  --lcm-url URL      LCM to read camera frames from (default: LCM_DEFAULT_URL,\n"
    "                     else config/transport.yaml). file:///x.lcmlog?speed=0 replays\n"
    "                     a log; the process exits at its end.\n"
    "  --publish-url URL  publish on another LCM instance (e.g. file:///out.lcmlog?mode=w)\n"
    "  --quiet            no per-image log lines\n"
    "  --check            load and check the configuration, then exit (0: fine)\n";

int64_t wall_utime() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch()).count();
}

bool is_local_url(const std::string& url) {
  return url.rfind("file://", 0) == 0 || url.rfind("memq://", 0) == 0;
}

// image_t from the network, untrusted: the generated decoder sizes `data`
// from the message's own `size` field before checking it against the bytes
// received (a corrupt field would allocate up to 2 GB or throw), and accepts
// bytes left over at the end. Returns false for anything but one exact image_t.
bool decode_image(const lcm::ReceiveBuffer* rbuf, rig::image_t& image) {
  constexpr std::uint32_t kSizeAt = 8 + 8 + 8 + 4 + 4 + 4 + 1;  // hash utime seq width height stride format
  const auto* p = static_cast<const unsigned char*>(rbuf->data);
  const std::uint32_t n = rbuf->data_size;
  if (n < kSizeAt + 4) return false;
  const std::int64_t size = static_cast<std::int32_t>(std::uint32_t(p[kSizeAt]) << 24 | std::uint32_t(p[kSizeAt + 1]) << 16 |
                                                      std::uint32_t(p[kSizeAt + 2]) << 8 | p[kSizeAt + 3]);
  if (size < 0 || size != static_cast<std::int64_t>(n) - (kSizeAt + 4)) return false;
  try {
    return image.decode(rbuf->data, 0, static_cast<int>(n)) == static_cast<int>(n);
  } catch (const std::exception&) {
    return false;
  }
}

struct App {
  vision::Tracker& tracker;
  lcm::LCM& out;
  std::string features_channel, status_channel;
  bool quiet = false;
  rig::image_t image;  // decoded into in place: no allocation after the first frame
  rig::vision_features_t messages[2];
  vision::TimingWindow window;
  std::vector<std::int64_t> undecodable;  // per camera channel
  std::int64_t last_log_us = 0, suppressed = 0;

  void log_bad(const std::string& channel, const std::string& what) {
    const std::int64_t now = wall_utime();
    if (quiet) return;
    if (now - last_log_us < 1000000) { ++suppressed; return; }
    std::fprintf(stderr, "vision_proc: %s: bad image skipped: %s%s\n", channel.c_str(), what.c_str(),
                 suppressed ? (" (" + std::to_string(suppressed) + " more since the last line)").c_str() : "");
    last_log_us = now;
    suppressed = 0;
  }

  void on_frame(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
    const auto received = std::chrono::steady_clock::now();
    const int camera = tracker.camera_index(channel);
    if (camera < 0) return;
    if (!decode_image(rbuf, image)) {
      ++undecodable[camera];
      tracker.count_undecodable(camera);
      log_bad(channel, "undecodable image_t (" + std::to_string(rbuf->data_size) + " bytes)");
      return;
    }
    std::string why;
    const int n = tracker.on_image(camera, image, messages, &why);
    if (!why.empty()) log_bad(channel, "seq " + std::to_string(image.seq) + ": " + why);
    for (int i = 0; i < n; ++i) {
      auto& m = messages[i];
      m.utime = wall_utime();
      m.processing_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                            std::chrono::steady_clock::now() - received).count();
      out.publish(features_channel, &m);
      window.add(m.processing_ns * 1e-3);
    }
  }

  void publish_status(double period_s, std::int8_t state, const std::string& message) {
    auto s = vision::make_status(tracker, window, period_s, state, message);
    for (int i = 0; i < tracker.n_cameras(); ++i) {
      s.counter_name.push_back("undecodable_" + tracker.cameras()[i].channel);
      s.counter_value.push_back(undecodable[i]);
    }
    s.n_counters = static_cast<std::int16_t>(s.counter_name.size());
    s.utime = wall_utime();
    static std::int64_t seq = 0;
    s.seq = seq++;
    out.publish(status_channel, &s);
    window = vision::TimingWindow{};
  }
};

}  // namespace

int main(int argc, char** argv) {
  std::string rig_name, url_arg, publish_url;
  bool quiet = false, check = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) { std::fprintf(stderr, "vision_proc: %s needs a value\n%s", a.c_str(), kUsage); std::exit(2); }
      return argv[++i];
    };
    if (a == "--help" || a == "-h") { std::printf("%s", kUsage); return 0; }
    else if (a == "--rig") rig_name = value();
    else if (a == "--lcm-url") url_arg = value();
    else if (a == "--publish-url") publish_url = value();
    else if (a == "--quiet") quiet = true;
    else if (a == "--check") check = true;
    else { std::fprintf(stderr, "vision_proc: unknown argument %s\n%s", a.c_str(), kUsage); return 2; }
  }
  if (rig_name.empty()) { std::fprintf(stderr, "vision_proc: --rig is required\n%s", kUsage); return 2; }

  std::unique_ptr<vision::Tracker> tracker;
  std::string url, features_channel, status_channel;
  try {
    const rig::Rig rig = rig::load_rig(rig_name);
    tracker = std::make_unique<vision::Tracker>(vision::load_tracker_config(rig), rig.cameras);
    url = rig::lcm_url(url_arg);
    features_channel = rig::channel("features");
    status_channel = rig::channel("process_status");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vision_proc: configuration error: %s\n", e.what());
    return 2;
  }
  if (check) {
    std::printf("vision_proc: configuration of rig %s is fine\n", rig_name.c_str());
    return 0;
  }
  if (publish_url.empty()) publish_url = url;
  if (!is_local_url(url) || !is_local_url(publish_url)) rig::require_isolated("vision_proc");

  lcm::LCM in(url);
  if (!in.good()) { std::fprintf(stderr, "vision_proc: cannot open LCM at %s\n", url.c_str()); return 1; }
  std::unique_ptr<lcm::LCM> separate_out;
  if (publish_url != url) {
    separate_out = std::make_unique<lcm::LCM>(publish_url);
    if (!separate_out->good()) {
      std::fprintf(stderr, "vision_proc: cannot open LCM at %s\n", publish_url.c_str());
      return 1;
    }
  }
  App app{*tracker, separate_out ? *separate_out : in, features_channel, status_channel, quiet, {}, {}, {},
          std::vector<std::int64_t>(tracker->n_cameras(), 0), 0, 0};
  for (const auto& cam : tracker->cameras()) in.subscribe(cam.channel, &App::on_frame, &app);

  struct sigaction sa{};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);

  std::fprintf(stderr, "vision_proc: rig %s, %d camera(s), reading %s\n", rig_name.c_str(), tracker->n_cameras(),
               url.c_str());
  const bool replay = url.rfind("file://", 0) == 0;
  auto last_status = std::chrono::steady_clock::now();
  app.publish_status(0, rig::process_status_t::RUNNING, "");
  int rc = 0;
  pollfd pfd{in.getFileno(), POLLIN, 0};
  while (!g_stop) {
    const int ready = poll(&pfd, 1, 100);
    if (ready < 0 && errno != EINTR) { std::perror("vision_proc: poll"); rc = 1; break; }
    if (ready > 0 && (pfd.revents & POLLIN)) {
      if (in.handle() != 0) {
        if (!replay) { std::fprintf(stderr, "vision_proc: LCM receive failed\n"); rc = 1; }
        break;  // a replayed log has ended
      }
    }
    const auto now = std::chrono::steady_clock::now();
    const double since = std::chrono::duration<double>(now - last_status).count();
    if (since >= 1.0) {
      app.publish_status(since, rig::process_status_t::RUNNING, "");
      last_status = now;
    }
  }
  const auto& c = tracker->counters();
  app.publish_status(std::chrono::duration<double>(std::chrono::steady_clock::now() - last_status).count(),
                     rig::process_status_t::STOPPING, "exiting");
  std::fprintf(stderr, "vision_proc: exit: %lld features published, %lld bad images, %lld pairing failures\n",
               static_cast<long long>(c.published), static_cast<long long>(c.bad_images),
               static_cast<long long>(c.unpaired_frames));
  return rc;
}
