// controller: the servo process. Subscribes VISION_FEATURES, ARM_STATUS (and
// TARGET for vertical2), publishes ARM_COMMAND, CONTROLLER_STATUS and a 1 Hz
// PROCESS_STATUS. A thin loop over controller_core.
#include <poll.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <memory>

#include "controller/cli.hpp"
#include "controller/controller_core.hpp"
#include "controller/model_file.hpp"
#include "rig/process_status_t.hpp"
#include "rig_common/netns.hpp"

using namespace ctrl;

namespace {

const char* kHelp = R"(usage: controller --rig powercube7|vertical2 [options]

The visual servo of the rig. powercube7: one ARM_COMMAND (VELOCITY, 7 values,
joint 7 held) per VISION_FEATURES message; vertical2: one ARM_COMMAND (TORQUE)
per ARM_STATUS message with the latest features and the TARGET set point.
Settings: config/controller.yaml (<rig>.*).

  --rig NAME            powercube7 or vertical2 (required)
  --law LAW             ksom | ibvs-global | ibvs-local (powercube7), pd | pd-rbf (vertical2);
                        default from config
  --model FILE          KSOM model file (law ksom; default from config)
  --kp VALUE|paper      proportional gain of the 7-DOF laws, s^-1 ("paper": kp_paper = 0.05)
  --feed-forward        feed the target's image velocity forward (7-DOF)
  --lcm-url URL         LCM URL to subscribe on (default: LCM_DEFAULT_URL or config/transport.yaml)
  --publish-url URL     publish on another LCM instance (e.g. file:///out.lcmlog?mode=w)
  --help                this text

Outputs are a function of the input messages only (utimes come from the
inputs), except CONTROLLER_STATUS.step_ns and PROCESS_STATUS (wall clock).
)";

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

std::int64_t wall_utime() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

bool needs_isolation(const std::string& url) { return url.rfind("udpm://", 0) == 0 || url.find("://") == std::string::npos; }

class Process {
 public:
  Process(lcm::LCM& in, lcm::LCM& out, const std::string& rig_name) : in_(in), out_(out), rig_name_(rig_name) {}

  void publish(const ControllerOutput& o) {
    if (o.has_command) {
      out_.publish(command_channel, &o.command);
      ++tx_;
    }
    out_.publish(status_channel, &o.status);
    ++tx_;
  }
  void heartbeat(int8_t state, const Counters& c, const std::string& message) {
    rig::process_status_t s;
    s.utime = wall_utime();
    s.seq = heartbeat_seq_++;
    s.name = "controller";
    s.pid = getpid();
    s.state = state;
    s.message = message;
    s.rx = c.features + c.statuses + c.targets;
    s.tx = tx_;
    s.dropped = c.features_gaps;
    s.errors = c.rejected;
    s.counter_name = {"features", "statuses", "targets", "commands", "holds"};
    s.counter_value = {c.features, c.statuses, c.targets, c.commands, c.invalid};
    s.n_counters = static_cast<int16_t>(s.counter_name.size());
    const double steps = std::max<std::int64_t>(1, c.commands);
    s.metric_name = {"mean_step_ns"};
    s.metric_value = {c.step_ns_sum / steps};
    s.n_metrics = 1;
    out_.publish(process_channel, &s);
  }

  std::string command_channel, status_channel, process_channel;

 private:
  lcm::LCM& in_;
  lcm::LCM& out_;
  std::string rig_name_;
  std::int64_t tx_ = 0, heartbeat_seq_ = 0;
};

int run(int argc, char** argv) {
  std::string rig_name, law, model_path, kp_opt, lcm_url_opt, publish_url;
  bool feed_forward = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kHelp;
      return 0;
    } else if (a == "--feed-forward") {
      feed_forward = true;
    } else if (take_option(argc, argv, i, "--rig", &rig_name) || take_option(argc, argv, i, "--law", &law) ||
               take_option(argc, argv, i, "--model", &model_path) || take_option(argc, argv, i, "--kp", &kp_opt) ||
               take_option(argc, argv, i, "--lcm-url", &lcm_url_opt) ||
               take_option(argc, argv, i, "--publish-url", &publish_url)) {
    } else {
      throw UsageError("unknown argument '" + a + "' (see --help)");
    }
  }
  if (rig_name.empty()) throw UsageError("--rig is required (powercube7 or vertical2)");
  const rig::Rig rig = rig::load_rig(rig_name);
  const YAML::Node section = rig::process_config("controller", rig.name);

  std::unique_ptr<ArmController> arm;
  std::unique_ptr<PlanarController> planar;
  if (rig.kind == "powercube7") {
    ArmSettings s = load_arm_settings(rig, section);
    if (law.empty()) law = s.law;
    double kp = s.kp;
    if (kp_opt == "paper") kp = s.kp_paper;
    else if (!kp_opt.empty()) kp = parse_numbers(kp_opt, "--kp").at(0);
    if (feed_forward) s.feed_forward = true;
    std::unique_ptr<KsomModel> model;
    if (law == "ksom") {
      const std::string path = model_path.empty() ? s.model_path : model_path;
      model = std::make_unique<KsomModel>(load_model_for(path, rig.name, rig::config_hash(rig.name)));
    }
    arm = std::make_unique<ArmController>(rig, s, law, kp, std::move(model));
  } else {
    PlanarSettings s = load_planar_settings(rig, section);
    if (law.empty()) law = s.law;
    planar = std::make_unique<PlanarController>(rig, s, law);
  }

  const std::string url = rig::lcm_url(lcm_url_opt);
  if (needs_isolation(url) || (!publish_url.empty() && needs_isolation(publish_url))) rig::require_isolated("controller");
  lcm::LCM in(url);
  if (!in.good()) throw std::runtime_error("cannot open LCM at " + url);
  std::unique_ptr<lcm::LCM> separate_out;
  if (!publish_url.empty()) {
    separate_out = std::make_unique<lcm::LCM>(publish_url);
    if (!separate_out->good()) throw std::runtime_error("cannot open LCM at " + publish_url);
  }
  lcm::LCM& out = separate_out ? *separate_out : in;
  Process proc(in, out, rig.name);
  proc.command_channel = rig::channel("command");
  proc.status_channel = rig::channel("controller_status");
  proc.process_channel = rig::channel("process_status");

  // LCM drops the newest message when a subscription's queue is full: the
  // queues hold several seconds of input so that bursts (e.g. a log replayed
  // with speed=0) are all handled in order.
  // (LCM decodes with the generated types and skips undecodable messages.)
  lcm::LCM::HandlerFunction<rig::vision_features_t> on_features =
      [&](const lcm::ReceiveBuffer*, const std::string&, const rig::vision_features_t* f) {
        if (arm) proc.publish(arm->on_features(*f));
        else planar->on_features(*f);
      };
  lcm::LCM::HandlerFunction<rig::joint_status_t> on_status =
      [&](const lcm::ReceiveBuffer*, const std::string&, const rig::joint_status_t* s) {
        if (arm) arm->on_status(*s);
        else if (auto o = planar->on_status(*s)) proc.publish(*o);
      };
  lcm::LCM::HandlerFunction<rig::target_t> on_target =
      [&](const lcm::ReceiveBuffer*, const std::string&, const rig::target_t* t) {
        if (planar) planar->on_target(*t);
      };
  in.subscribe(rig::channel("features"), on_features)->setQueueCapacity(200);
  in.subscribe(rig::channel("status"), on_status)->setQueueCapacity(2000);
  if (planar) in.subscribe(rig::channel("target"), on_target)->setQueueCapacity(200);

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  const Counters& counters = arm ? arm->counters() : planar->counters();
  const std::string detail = "rig " + rig.name + ", law " + law;
  proc.heartbeat(rig::process_status_t::STARTING, counters, detail);
  std::fprintf(stderr, "controller: %s on %s\n", detail.c_str(), url.c_str());
  auto next_heartbeat = std::chrono::steady_clock::now();
  const bool from_file = url.rfind("file://", 0) == 0;
  int status = 0;
  while (!g_stop) {
    pollfd pfd{in.getFileno(), POLLIN, 0};
    const int ready = poll(&pfd, 1, 100);
    if (ready < 0 && errno != EINTR) {
      std::perror("controller: poll");
      status = 1;
      break;
    }
    if (ready > 0 && in.handle() != 0) {
      if (from_file) break;  // end of the log
      std::fprintf(stderr, "controller: LCM receive failed\n");
      status = 1;
      break;
    }
    if (std::chrono::steady_clock::now() >= next_heartbeat) {
      proc.heartbeat(rig::process_status_t::RUNNING, counters, detail);
      next_heartbeat += std::chrono::seconds(1);
    }
  }
  proc.heartbeat(rig::process_status_t::STOPPING, counters, detail);
  std::fprintf(stderr, "controller: stopped (%lld commands)\n", static_cast<long long>(counters.commands));
  return status;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const UsageError& e) {
    std::fprintf(stderr, "controller: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "controller: %s\n", e.what());
    return 1;
  }
}
