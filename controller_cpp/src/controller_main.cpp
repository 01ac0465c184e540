// controller: the servo process. Subscribes VISION_FEATURES, ARM_STATUS (and
// TARGET for vertical2), publishes ARM_COMMAND, CONTROLLER_STATUS and a 1 Hz
// PROCESS_STATUS. A thin loop over controller_core.
#include <poll.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <optional>
#include <string>
#include <system_error>
#include <vector>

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
  --model FILE          KSOM model file written by ksom_train (required for law ksom;
                        `rig run` trains and caches one under build/models/)
  --kp VALUE|paper      proportional gain of the 7-DOF laws, s^-1 ("paper": kp_paper = 0.05)
  --feed-forward        feed the target's image velocity forward (7-DOF; default from config)
  --no-feed-forward     do not (the paper's P law)
  --ksom-paper          the paper-literal ksom law, whatever config's ksom.servo says: winner's
                        precomputed ΣhA, P law without feed-forward (unless --feed-forward),
                        at kp (the other laws' gain; the configured ksom law's is ksom.servo.kp),
                        no pull, integral or delay compensation
  --null-gain K         ksom null-space pull gain K_n, s^-1 (0: off; default from config)
  --learn FILE          ksom: refine the map on-line while servoing (config ksom.learn) and
                        write the refined model to FILE (a new file, not --model) every 10 s
                        and at exit; `--model FILE` later servos with it
  --lcm-url URL         LCM URL to subscribe on (default: LCM_DEFAULT_URL or config/transport.yaml)
  --publish-url URL     publish on another LCM instance (e.g. file:///out.lcmlog?mode=w)
  --check               load and check the configuration and the model, then exit (0: fine)
  --help                this text

Outputs are a function of the input messages only (utimes come from the
inputs), except CONTROLLER_STATUS.step_ns and PROCESS_STATUS (wall clock).
A message that is not exactly one valid encoding of its channel's type is
skipped and counted (PROCESS_STATUS undecodable_<CHANNEL>).
)";

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

std::int64_t wall_utime() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

bool needs_isolation(const std::string& url) { return url.rfind("udpm://", 0) == 0 || url.find("://") == std::string::npos; }

// One subscribed channel, decoded here rather than by LCM's typed
// subscriptions: those drop an undecodable message unseen and let an
// exception of the generated decoder (a corrupt length field) escape. A
// message counts only if it decodes and uses every byte received.
class Input {
 public:
  template <typename Msg>
  static std::unique_ptr<Input> of(const std::string& channel, std::function<void(const Msg&)> handle) {
    auto in = std::make_unique<Input>();
    in->channel = channel;
    in->decode_and_handle_ = [handle](const lcm::ReceiveBuffer* rbuf) {
      Msg msg;  // a fresh message, as LCM's typed subscription gives
      int used = -1;
      try {
        used = msg.decode(rbuf->data, 0, static_cast<int>(rbuf->data_size));
      } catch (const std::exception&) {
      }
      if (used < 0 || static_cast<std::uint32_t>(used) != rbuf->data_size) return false;
      handle(msg);
      return true;
    };
    return in;
  }
  void on_message(const lcm::ReceiveBuffer* rbuf, const std::string&) {
    if (!decode_and_handle_(rbuf)) ++undecodable;
  }
  std::string channel;
  std::int64_t undecodable = 0;

 private:
  std::function<bool(const lcm::ReceiveBuffer*)> decode_and_handle_;
};

class Process {
 public:
  Process(lcm::LCM& in, lcm::LCM& out, const std::string& rig_name) : in_(in), out_(out), rig_name_(rig_name) {}
  bool learning = false;   // --learn: the refinement's counters too

  void publish(const ControllerOutput& o) {
    if (o.has_command) {
      out_.publish(command_channel, &o.command);
      ++tx_;
    }
    out_.publish(status_channel, &o.status);
    ++tx_;
  }
  void heartbeat(int8_t state, const Counters& c, const std::string& message,
                 const std::vector<std::unique_ptr<Input>>& inputs) {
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
    s.counter_name = {"features", "statuses", "targets", "commands", "holds", "target_remembered"};
    s.counter_value = {c.features, c.statuses, c.targets, c.commands, c.invalid, c.target_remembered};
    if (learning) {
      s.counter_name.insert(s.counter_name.end(), {"refinements", "refinements_refused"});
      s.counter_value.insert(s.counter_value.end(), {c.refinements, c.refinements_refused});
    }
    for (const auto& in : inputs) {
      s.counter_name.push_back("undecodable_" + in->channel);
      s.counter_value.push_back(in->undecodable);
      s.errors += in->undecodable;
    }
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

std::string lattice_text(const Lattice& l) {
  return std::to_string(l.nx) + "x" + std::to_string(l.ny) + "x" + std::to_string(l.nz);
}

// --law NAME, parsed once; a law of the other rig is an error naming this rig's laws.
template <typename FromName>
auto law_from_option(const std::string& law, FromName from_name, const std::string& names, const rig::Rig& rig) {
  const auto kind = from_name(law);
  if (!kind) throw std::invalid_argument(rig.name + " laws are " + names + "; not '" + law + "'");
  return *kind;
}

int run(int argc, char** argv) {
  std::string rig_name, law, model_path, kp_opt, lcm_url_opt, publish_url;
  std::string null_gain_opt, learn_path;
  bool check = false, ksom_paper = false;
  std::optional<bool> feed_forward;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kHelp;
      return 0;
    } else if (a == "--feed-forward" || a == "--no-feed-forward") {
      if (feed_forward && *feed_forward != (a == "--feed-forward"))
        throw UsageError("--feed-forward and --no-feed-forward together");
      feed_forward = a == "--feed-forward";
    } else if (a == "--ksom-paper") {
      ksom_paper = true;
    } else if (a == "--check") {
      check = true;
    } else if (take_option(argc, argv, i, "--rig", &rig_name) || take_option(argc, argv, i, "--law", &law) ||
               take_option(argc, argv, i, "--model", &model_path) || take_option(argc, argv, i, "--kp", &kp_opt) ||
               take_option(argc, argv, i, "--lcm-url", &lcm_url_opt) ||
               take_option(argc, argv, i, "--null-gain", &null_gain_opt) ||
               take_option(argc, argv, i, "--learn", &learn_path) ||
               take_option(argc, argv, i, "--publish-url", &publish_url)) {
    } else {
      throw UsageError("unknown argument '" + a + "' (see --help)");
    }
  }
  if (rig_name.empty()) throw UsageError("--rig is required (powercube7 or vertical2)");
  const rig::Rig rig = rig::load_rig(rig_name);
  const YAML::Node section = rig::process_config("controller", rig.name);

  std::string ksom_detail, law_name;
  std::unique_ptr<ArmController> arm;
  std::unique_ptr<PlanarController> planar;
  ModelMetadata model_meta;
  if (rig.kind == "powercube7") {
    ArmSettings s = load_arm_settings(rig, section);
    if (!law.empty()) s.law = law_from_option(law, arm_law_from_name, arm_law_names(), rig);
    if (ksom_paper && s.law != ArmLawKind::ksom)
      throw UsageError("--ksom-paper selects the paper-literal ksom law: it needs law ksom");
    if (ksom_paper) {  // the remedies of issue 14 off; the rest of ksom.servo is unused then
      s.servo.continuous = false;
      s.servo.null_gain = 0;
      s.servo.integral_gain = 0;
      s.servo.delay_compensation = false;
      s.feed_forward = false;
    } else if (s.law == ArmLawKind::ksom) {
      s.kp = s.ksom_kp;
    }
    if (kp_opt == "paper") s.kp = s.kp_paper;
    else if (!kp_opt.empty()) s.kp = parse_numbers(kp_opt, "--kp").at(0);
    if (feed_forward) s.feed_forward = *feed_forward;
    if (!null_gain_opt.empty()) {
      s.servo.null_gain = parse_numbers(null_gain_opt, "--null-gain").at(0);
      if (s.servo.null_gain < 0) throw UsageError("--null-gain must be >= 0");
    }
    std::unique_ptr<KsomModel> model;
    if (s.law == ArmLawKind::ksom) {
      ksom_detail = ", " + describe(s.servo);
      if (model_path.empty())
        throw UsageError("law ksom needs --model FILE (a model written by ksom_train; `rig run` trains and caches one "
                         "under build/models/)");
      const std::string& path = model_path;
      model = std::make_unique<KsomModel>(load_model_for(path, rig.name, rig::config_hash(rig.name), &model_meta));
      const Lattice& want = s.training.lattice;
      if (!(model->lattice == want))
        throw ModelFileError("KSOM model file " + path + ": trained on a " + lattice_text(model->lattice) +
                             " lattice, but config/controller.yaml " + rig.name + ".ksom.lattice is " +
                             lattice_text(want) + " (retrain with ksom_train)");
    }
    if (!learn_path.empty()) {
      if (s.law != ArmLawKind::ksom) throw UsageError("--learn refines a KSOM map: it needs law ksom");
      std::error_code ec;
      if (std::filesystem::equivalent(learn_path, model_path, ec))
        throw UsageError("--learn " + learn_path + " is the --model file: the refined model goes to a new file");
      s.learn = true;
      ksom_detail += ", learning into " + learn_path;
    }
    law_name = name(s.law);
    char gain[96];
    std::snprintf(gain, sizeof gain, " (Kp %g s^-1, %s)", s.kp, s.feed_forward ? "feed-forward" : "no feed-forward");
    law_name += gain;
    arm = std::make_unique<ArmController>(rig, s, std::move(model));
  } else {
    if (!learn_path.empty()) throw UsageError("--learn refines a KSOM map: rig " + rig.name + " has none");
    PlanarSettings s = load_planar_settings(rig, section);
    if (!law.empty()) s.law = law_from_option(law, planar_law_from_name, planar_law_names(), rig);
    law_name = name(s.law);
    planar = std::make_unique<PlanarController>(rig, s);
  }

  const std::string url = rig::lcm_url(lcm_url_opt);
  if (check) {
    std::printf("controller: configuration of rig %s, law %s%s is fine\n", rig.name.c_str(), law_name.c_str(),
                ksom_detail.c_str());
    return 0;
  }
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
  proc.learning = !learn_path.empty();

  // LCM drops the newest message when a subscription's queue is full: the
  // queues hold several seconds of input so that bursts (e.g. a log replayed
  // with speed=0) are all handled in order.
  std::vector<std::unique_ptr<Input>> inputs;
  inputs.push_back(Input::of<rig::vision_features_t>(rig::channel("features"), [&](const rig::vision_features_t& f) {
    if (arm) proc.publish(arm->on_features(f));
    else planar->on_features(f);
  }));
  inputs.push_back(Input::of<rig::joint_status_t>(rig::channel("status"), [&](const rig::joint_status_t& s) {
    if (arm) arm->on_status(s);
    else if (auto o = planar->on_status(s)) proc.publish(*o);
  }));
  if (planar)
    inputs.push_back(Input::of<rig::target_t>(rig::channel("target"), [&](const rig::target_t& t) {
      planar->on_target(t);
    }));
  const int capacity[] = {200, 2000, 200};
  for (size_t k = 0; k < inputs.size(); ++k)
    in.subscribe(inputs[k]->channel, &Input::on_message, inputs[k].get())->setQueueCapacity(capacity[k]);

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  const Counters& counters = arm ? arm->counters() : planar->counters();
  const std::string detail = "rig " + rig.name + ", law " + law_name + ksom_detail;
  proc.heartbeat(rig::process_status_t::STARTING, counters, detail, inputs);
  std::fprintf(stderr, "controller: %s on %s\n", detail.c_str(), url.c_str());
  auto next_heartbeat = std::chrono::steady_clock::now();
  auto next_save = next_heartbeat + std::chrono::seconds(10);
  std::int64_t saved_refinements = 0;
  // The refined model, written atomically (save_model: a temporary file moved into place).
  // At exit it is written even unchanged, so that FILE always names the model this run servoed with.
  const auto save_refined = [&](bool at_exit) {
    if (learn_path.empty() || (!at_exit && counters.refinements == saved_refinements)) return;
    ModelMetadata meta = model_meta;
    meta.settings += "refined_online: {from: '" + model_path + "', refinements: " +
                     std::to_string(counters.refinements) + ", refused: " +
                     std::to_string(counters.refinements_refused) + "}\n";
    save_model(learn_path, *arm->refined_model(), meta);
    saved_refinements = counters.refinements;
  };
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
      proc.heartbeat(rig::process_status_t::RUNNING, counters, detail, inputs);
      next_heartbeat += std::chrono::seconds(1);
    }
    if (std::chrono::steady_clock::now() >= next_save) {
      save_refined(false);
      next_save += std::chrono::seconds(10);
    }
  }
  save_refined(true);
  if (!learn_path.empty())
    std::fprintf(stderr, "controller: %lld refinements (%lld refused) written to %s\n",
                 static_cast<long long>(counters.refinements), static_cast<long long>(counters.refinements_refused),
                 learn_path.c_str());
  proc.heartbeat(rig::process_status_t::STOPPING, counters, detail, inputs);
  std::fprintf(stderr, "controller: stopped (%lld commands)\n", static_cast<long long>(counters.commands));
  return status;
}

}  // namespace

int main(int argc, char** argv) { return ctrl::run_main("controller", run, argc, argv); }
