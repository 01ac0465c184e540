// Issue 14's kinematic study (no LCM): the ksom servo laws against the exact
// model Jacobian on seed 1's tasks and on random tasks inside Table 2, both
// maps, several training seeds; median and worst over the seeds.
//
// The plant is the rig's measurement path in the kinematic loop: features at
// 30 Hz, 40 ms late, N(0, 0.03²) px noise per coordinate; the law gets the
// current joints. Every task starts at the rig's home pose and first
// approaches its start point for 10 s with the same law (as the rig's
// scenario does: the target steps there), then runs. --approach-speed V
// moves the target there on a straight line at V m/s instead, then holds it
// for 10 s (an ablation: it separates the map's accuracy from the approach). Scores: line/ellipse r.m.s. of |tip − target| (mm)
// over the whole task, as the rig scores it (until 2026-12-16 after its first
// 10 %, which hid the start transient that dominates the rig's figure); positioning r.m.s. of the true pixel
// error (norm over the four stereo coordinates, no noise) over the last 1 s of
// 30 s; joint-3 travel over the task.
//
// usage: ksom_experiment [--seeds N] [--patterns N] [--polish on|off] [--null-sweeps N] [--limit-margin RAD]
//                        [--kp K] [--laws TEXT] [--sweep] [--approach-speed V] [--diagnose DIR] [--json FILE]
//                        [--quiet] [--verbose]
//        ksom_experiment --print-tasks   the random tasks as a task file for `rig run --tasks` (JSON), nothing else
//   --laws TEXT   only the laws whose name contains TEXT (and the model reference)
//   --polish on|off  A_γ of every node from exploratory joint moves after training
//                 (polish_model; default: the config's ksom.training.polish)
//   --null-sweeps N, --limit-margin RAD  the polish's null-space smoothing of θ_γ (smooth_null_space;
//                 default: ksom.training.polish_null_sweeps, polish_limit_margin_rad; 0 sweeps: none)
//   --verbose     one line per law, map, seed and task on stderr (with the approach's final error)
//   --sweep       also the ablations of the continuous map and the null-space pull
//   --json FILE   also every score per law, map, task and seed as JSON (make reproduce's seed table)
//   --diagnose D  write the diagnosis curves of the paper's line and ellipse
//                 (seed 1, each law, both maps) as CSV files into D
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include "controller/analysis.hpp"
#include "controller/arm_laws.hpp"
#include "controller/joint_history.hpp"
#include "controller/cli.hpp"
#include "controller/laws.hpp"
#include "controller/prng.hpp"
#include "controller/settings.hpp"
#include "controller/training.hpp"

using namespace ctrl;

namespace {

struct Task {
  std::string name, group;  // group: line, ellipse, positioning (for the score)
  std::function<Eigen::Vector3d(double)> target;
  Eigen::Vector3d start;
  double duration = 0;
};

struct Law {
  std::string name;
  bool model = false;      // ibvs-global: the exact model Jacobian (reference only)
  bool feed_forward = true;
  KsomServoOptions options;
  bool learn = false;      // on-line refinement (controller --learn), over the approach and the task
  double kp = 0;           // > 0: this law's gain (else --kp / config)
};

struct Score {
  double value = 0;        // mm (line, ellipse) or px (positioning)
  double j3_travel = 0;    // rad
};

Eigen::Vector3d vec3(const YAML::Node& n) { return {n[0].as<double>(), n[1].as<double>(), n[2].as<double>()}; }

std::vector<Task> make_tasks(const rig::Rig& rig) {
  const YAML::Node t = rig.raw["tasks"];
  std::vector<Task> out;
  const Eigen::Vector3d p0 = vec3(t["positioning"]["start"]), p1 = vec3(t["positioning"]["goal"]);
  auto line = [](const std::string& name, const Eigen::Vector3d& a, const Eigen::Vector3d& b, double speed) {
    const double T = (b - a).norm() / speed;
    return Task{name, "line", [a, b, T](double s) { return Eigen::Vector3d(a + (b - a) * std::clamp(s / T, 0.0, 1.0)); },
                a, T};
  };
  const double speed = t["line"]["speed_m_s"].as<double>();
  out.push_back(line("line", vec3(t["line"]["from"]), vec3(t["line"]["to"]), speed));
  const double ea = t["ellipse"]["a"].as<double>(), eb = t["ellipse"]["b"].as<double>();
  const double ey0 = t["ellipse"]["y0"].as<double>(), ez0 = t["ellipse"]["z0"].as<double>();
  const double period = t["ellipse"]["period_s"].as<double>();
  auto ellipse = [=](double s) {
    const double a = 2 * M_PI * s / period;
    return Eigen::Vector3d(ea * std::sin(a), ey0 + eb * std::cos(a), ez0);
  };
  out.push_back({"ellipse", "ellipse", ellipse, ellipse(0), period});
  out.push_back({"positioning", "positioning", [p1](double) { return p1; }, p0, 30});
  // Random tasks inside Table 2 (shrunk by 10 % per side), fixed seed 14.
  Prng prng(14);
  const Eigen::Vector3d lo = rig.workspace.min + 0.1 * (rig.workspace.max - rig.workspace.min);
  const Eigen::Vector3d hi = rig.workspace.max - 0.1 * (rig.workspace.max - rig.workspace.min);
  auto point = [&] {
    Eigen::Vector3d p;
    for (int i = 0; i < 3; ++i) p[i] = prng.uniform(lo[i], hi[i]);
    return p;
  };
  for (int n = 1; n <= 3; ++n) {
    Eigen::Vector3d a, b;
    do { a = point(); b = point(); } while ((b - a).norm() < 0.2);
    out.push_back(line("rline" + std::to_string(n), a, b, speed));
  }
  for (int n = 1; n <= 3; ++n) {
    Eigen::Vector3d a, b;
    do { a = point(); b = point(); } while ((b - a).norm() < 0.15);
    out.push_back({"rpos" + std::to_string(n), "positioning", [b](double) { return b; }, a, 30});
  }
  return out;
}

// The random tasks (rline*, rpos*) as a task file of `rig run --tasks`, so that the rig runs
// exactly these (rigtools.scoring.tasks.load_task_file).
void write_task_file(const std::vector<Task>& tasks) {
  auto point = [](const Eigen::Vector3d& p) {
    char b[96];
    std::snprintf(b, sizeof b, "[%.17g, %.17g, %.17g]", p[0], p[1], p[2]);
    return std::string(b);
  };
  std::printf("{\"source\": \"ksom_experiment --print-tasks: inside Table 2 shrunk by 10 %% per side, seed 14\",\n"
              " \"tasks\": [");
  const char* sep = "\n";
  for (const Task& t : tasks) {
    if (t.name.rfind("rline", 0) == 0)
      std::printf("%s  {\"name\": \"%s\", \"task\": \"line\", \"from\": %s, \"to\": %s}", sep, t.name.c_str(),
                  point(t.start).c_str(), point(t.target(t.duration)).c_str());
    else if (t.name.rfind("rpos", 0) == 0)
      std::printf("%s  {\"name\": \"%s\", \"task\": \"positioning\", \"start\": %s, \"goal\": %s}", sep,
                  t.name.c_str(), point(t.start).c_str(), point(t.target(0)).c_str());
    else
      continue;
    sep = ",\n";
  }
  std::printf("\n]}\n");
}

constexpr double kDt = 1.0 / 30, kDelay = 0.040, kNoise = 0.03, kApproach = 10;

struct Runner {
  const rig::Rig& rig;
  const StereoForwardMap& fwd;
  double kp;
  double servo_sigma;
  KsomLearning learning;
  double approach_speed = 0;   // m/s; 0: the target steps to the start (the rig's scenario)

  // The approach from home, then the task; returns the task's run.
  ServoRun run(const KsomModel& m, const KsomServoMap& map, const Law& law, const Task& task,
               std::uint64_t noise_seed, double* approach_px = nullptr) const {
    int winner = -1, target_winner = -1;
    Vec4 integral = Vec4::Zero();
    const double gain = law.kp > 0 ? law.kp : kp;
    // Learning: the controller's own law object, fed the joints at each image's time.
    std::unique_ptr<KsomLaw> learner;
    if (law.learn) {
      KsomLearning on = learning;
      on.on = true;
      learner = std::make_unique<KsomLaw>(std::make_unique<KsomModel>(m), servo_sigma, law.options, gain, on);
    }
    JointHistory history;
    std::int64_t now_us = 0;
    auto velocity = [&](bool ff) {
      return [&, ff](const Vec6& q, const Vec4& uc, const Vec4& ut, const Vec4& ud) -> Vec6 {
        const Vec4 udot = ff ? ud : Vec4::Zero();
        if (law.model) return ibvs_global_law(fwd, q, ut - uc, udot, gain, m.w_inv_sqrt());
        history.add(now_us, q);                  // q at this step's time, as run_servo records it
        const std::int64_t image_us = now_us - static_cast<std::int64_t>(kDelay * 1e6);
        const std::optional<Vec6> q_image = history.at(image_us);
        const Vec6* q_img = q_image ? &*q_image : nullptr;
        const std::int64_t q_us = now_us;
        now_us += static_cast<std::int64_t>(kDt * 1e6);
        if (learner) return learner->step({q_us, uc, ut, udot, &q, q_us, image_us, q_img}).qdot;
        const KsomLawOutput o =
            ksom_law(map, law.options, uc, ut, udot, gain, winner, &q, &integral, kDt, q_img, kDelay, target_winner);
        winner = o.winner;
        target_winner = o.target_winner;
        return o.qdot;
      };
    };
    PlantOptions plant{kDelay, kNoise, noise_seed};
    const Eigen::Vector3d start = task.start;
    const Vec6 home = rig.powercube7.home.head<6>();
    const Eigen::Vector3d from = tip_position(rig.powercube7, home);
    const double ramp_s = approach_speed > 0 ? (start - from).norm() / approach_speed : 0;
    auto ramp = [start, from, ramp_s](double t) -> Eigen::Vector3d {
      return ramp_s > 0 ? Eigen::Vector3d(from + (start - from) * std::min(1.0, t / ramp_s)) : start;
    };
    const ServoRun approach = run_servo(fwd, home, ramp, velocity(ramp_s > 0 && law.feed_forward), kDt,
                                        int((ramp_s + kApproach) / kDt), plant);
    plant.seed += 1000;
    if (approach_px) *approach_px = approach.error_px.back();
    return run_servo(fwd, approach.q_final, task.target, velocity(law.feed_forward && task.group != "positioning"), kDt,
                     int(task.duration / kDt), plant);
  }

  Score score(const Task& task, const ServoRun& r) const {
    Score s;
    s.j3_travel = r.travel[2];
    double sum = 0;
    const size_t first = task.group == "positioning" ? r.error_px.size() - size_t(1 / kDt) : 0;
    for (size_t i = first; i < r.error_px.size(); ++i) {
      const double e = task.group == "positioning" ? r.error_px[i] : r.error_mm[i];
      sum += e * e;
    }
    s.value = std::sqrt(sum / double(r.error_px.size() - first));
    return s;
  }
};

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string fmt(double v, bool px) {
  char b[32];
  if (!std::isfinite(v) || v > 1e4) return "div.";
  std::snprintf(b, sizeof b, px ? "%.3f" : (v < 10 ? "%.2f" : "%.1f"), v);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  std::string seeds_opt = "5", patterns_opt, kp_opt, diagnose_dir, laws_opt, approach_opt, polish_opt, sweeps_opt, margin_opt, json_path;
  bool sweep = false, quiet = false, verbose = false, print_tasks = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--print-tasks") print_tasks = true;
    else if (a == "--sweep") sweep = true;
    else if (a == "--quiet") quiet = true;
    else if (a == "--verbose") verbose = true;
    else if (!take_option(argc, argv, i, "--seeds", &seeds_opt) && !take_option(argc, argv, i, "--patterns", &patterns_opt) &&
             !take_option(argc, argv, i, "--kp", &kp_opt) && !take_option(argc, argv, i, "--diagnose", &diagnose_dir) &&
             !take_option(argc, argv, i, "--laws", &laws_opt) &&
             !take_option(argc, argv, i, "--approach-speed", &approach_opt) &&
             !take_option(argc, argv, i, "--polish", &polish_opt) &&
             !take_option(argc, argv, i, "--null-sweeps", &sweeps_opt) &&
             !take_option(argc, argv, i, "--limit-margin", &margin_opt) &&
             !take_option(argc, argv, i, "--json", &json_path)) {
      std::fprintf(stderr, "usage: ksom_experiment [--seeds N] [--patterns N] [--polish on|off] [--null-sweeps N] "
                           "[--limit-margin RAD] [--kp K] [--laws TEXT] [--sweep] [--approach-speed V] [--diagnose DIR] "
                           "[--json FILE] [--quiet] [--verbose]\n");
      return 2;
    }
  }
  if (!polish_opt.empty() && polish_opt != "on" && polish_opt != "off") {
    std::fprintf(stderr, "ksom_experiment: --polish takes on or off, not '%s'\n", polish_opt.c_str());
    return 2;
  }
  const rig::Rig rig = rig::load_rig("powercube7");
  const ArmSettings settings = load_arm_settings(rig, rig::process_config("controller", "powercube7"));
  const StereoForwardMap fwd(rig.powercube7, rig.cameras);
  const int seeds = int(parse_integer(seeds_opt, "--seeds"));
  const double kp = kp_opt.empty() ? settings.kp : parse_numbers(kp_opt, "--kp").at(0);
  const std::vector<Task> tasks = make_tasks(rig);
  if (print_tasks) {
    write_task_file(tasks);
    return 0;
  }
  const double approach_speed = approach_opt.empty() ? 0 : parse_numbers(approach_opt, "--approach-speed").at(0);
  if (!(approach_speed >= 0)) {
    std::fprintf(stderr, "ksom_experiment: --approach-speed must be >= 0 m/s (0: the target steps to the start)\n");
    return 2;
  }
  const Runner runner{rig, fwd, kp, settings.servo_sigma,
                      KsomLearning{false, settings.refine, settings.learn_max_span_s}, approach_speed};

  // The laws. Continuous map and pull settings: DESIGN.md §5's prototype, then the sweep.
  KsomServoOptions cont;
  cont.continuous = true;
  KsomServoOptions lat_pull;
  lat_pull.null_gain = 3;
  KsomServoOptions cont_pull = cont;
  cont_pull.null_gain = 3;
  KsomServoOptions cont_pull_plain = cont_pull;
  cont_pull_plain.null_corrections = 0;
  lat_pull.null_corrections = 0;
  const KsomServoOptions configured = settings.servo;
  // The remedies of the issue-14 study together (continuous k-nearest map, pull K_n 3 with the config's
  // leak corrections, integral 1 s^-2): what `make run` uses when config turns them on. Without the
  // delay compensation, which the config turns on: the "+ delay" rows are that remedy's ablation
  // (with it inherited, "remedies + ff" and "remedies + ff + delay" were the same law).
  KsomServoOptions remedies = settings.servo;
  remedies.continuous = true;
  remedies.null_gain = 3;
  remedies.integral_gain = 1;
  remedies.delay_compensation = false;
  KsomServoOptions paper_delay;
  paper_delay.delay_compensation = true;
  KsomServoOptions remedies_delay = remedies;
  remedies_delay.delay_compensation = true;
  std::vector<Law> laws = {
      {"paper (P, winner's ΣhA)", false, false, {}},
      {"paper + ff", false, true, {}},
      {"continuous + ff", false, true, cont},
      {"winner + pull + ff", false, true, lat_pull},
      {"continuous + pull (plain blend) + ff", false, true, cont_pull_plain},
      {"continuous + pull + ff", false, true, cont_pull},
      {"configured (controller.yaml ksom.servo) + ff", false, true, configured, false, settings.ksom_kp},
      {"remedies (continuous, pull 3, integral 1) + ff", false, true, remedies},
      {"paper + ff + learn (ksom.learn)", false, true, {}, true},
      {"remedies + ff + learn (ksom.learn)", false, true, remedies, true},
      {"paper + ff + delay", false, true, paper_delay},
      {"paper + ff + delay, kp 6", false, true, paper_delay, false, 6},
      {"remedies + ff + delay", false, true, remedies_delay},
      {"remedies + ff + delay, kp 6", false, true, remedies_delay, false, 6},
      {"remedies + ff + delay, kp 10", false, true, remedies_delay, false, 10},
      {"remedies + ff, kp 6", false, true, remedies, false, 6},
      {"ibvs-global-ff (model, reference)", true, true, {}},
  };
  if (sweep) {  // one change at a time from the configured law (its options and its gain)
    const KsomServoOptions base = settings.servo;
    auto add = [&](const std::string& what, const std::function<void(KsomServoOptions&)>& change) {
      KsomServoOptions o = base;
      change(o);
      laws.push_back({"sweep: " + what, false, true, o, false, settings.ksom_kp});
    };
    for (double kn : {1.0, 10.0}) add("K_n = " + fmt(kn, false), [kn](KsomServoOptions& o) { o.null_gain = kn; });
    for (int k : {8, 32}) add("k = " + std::to_string(k), [k](KsomServoOptions& o) { o.neighbours = k; });
    for (double r : {0.25, 1.0}) add("rho = " + fmt(r, false), [r](KsomServoOptions& o) { o.rho = r; });
    add("null_rank = 4", [](KsomServoOptions& o) { o.null_rank = 4; });
    for (int c : {0, 2}) add(std::to_string(c) + " leak corrections", [c](KsomServoOptions& o) { o.null_corrections = c; });
    for (double ki : {0.3, 3.0, 6.0, 9.0}) add("K_i = " + fmt(ki, false), [ki](KsomServoOptions& o) { o.integral_gain = ki; });
    add("integral without leak", [](KsomServoOptions& o) { o.integral_leak_s = 0; });
    add("pull gated by |u̇_t + kp e| (pull_full_error_px 0)", [](KsomServoOptions& o) { o.pull_full_error_px = 0; });
    for (double px : {40.0, 80.0, 160.0})
      add("coarse approach from " + fmt(px, false) + " px", [px](KsomServoOptions& o) { o.coarse_approach_px = px; });
    for (double px : {1.0, 3.0, 10.0})
      add("pull fades with the error, full at " + fmt(px, false) + " px",
          [px](KsomServoOptions& o) { o.pull_full_error_px = px; });
  }

  if (!laws_opt.empty())
    laws.erase(std::remove_if(laws.begin(), laws.end(),
                              [&](const Law& l) { return !l.model && l.name.find(laws_opt) == std::string::npos; }),
               laws.end());

  // Train the maps once (each seed, both W).
  struct Trained {
    double w3;
    int seed;
    KsomModel model;
  };
  std::vector<Trained> maps;
  TrainingSettings training = settings.training;   // the config's, with the options over it
  if (!patterns_opt.empty()) training.patterns = parse_integer(patterns_opt, "--patterns");
  if (!polish_opt.empty()) training.polish = polish_opt == "on";
  if (!sweeps_opt.empty()) training.polish_null_sweeps = int(parse_integer(sweeps_opt, "--null-sweeps"));
  if (!margin_opt.empty()) training.polish_limit_margin_rad = parse_numbers(margin_opt, "--limit-margin").at(0);
  for (double w3 : {1.0, 100.0})
    for (int seed = 1; seed <= seeds; ++seed) {
      TrainingSettings t = training;
      t.weights[2] = w3;
      t.seed = seed;
      const auto t0 = std::chrono::steady_clock::now();
      maps.push_back({w3, seed, train_ksom(fwd, rig.workspace, t)});
      if (!quiet)
        std::fprintf(stderr, "trained W3=%g seed %d in %.1f s, null-space twist %.4f\n", w3, seed,
                     std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
                     null_space_twist(maps.back().model, fwd));
    }

  // results[law][w3][task] = per-seed scores
  std::map<std::string, std::map<double, std::map<std::string, std::vector<Score>>>> res;
  for (const Trained& tm : maps) {
    for (const Law& law : laws) {
      const KsomServoMap map(tm.model, settings.servo_sigma, law.options.null_rank);
      for (const Task& task : tasks) {
        double approach_px = 0;
        const ServoRun r = runner.run(tm.model, map, law, task, 100 * tm.seed + 7, &approach_px);
        res[law.name][tm.w3][task.name].push_back(runner.score(task, r));
        if (verbose)
          std::fprintf(stderr, "%-40s W3 %-4g seed %d %-12s approach %.3f px  score %.3f\n", law.name.c_str(), tm.w3,
                       tm.seed, task.name.c_str(), approach_px, res[law.name][tm.w3][task.name].back().value);
        if (!diagnose_dir.empty() && tm.seed == 1 && (task.name == "line" || task.name == "ellipse") &&
            law.name.rfind("sweep", 0) != 0) {
          std::filesystem::create_directories(diagnose_dir);
          std::string slug;
          for (char c : law.name) slug += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
          const std::string path = diagnose_dir + "/diag_w" + std::to_string(int(tm.w3)) + "_" + task.name + "_" +
                                   slug.substr(0, 24) + ".csv";
          std::ofstream f(path);
          f << "# law: " << law.name << "; W3 " << tm.w3 << "; training seed 1; task " << task.name
            << "; kinematic plant (30 Hz, 40 ms, 0.03 px)\n";
          f << "t_s,error_px,error_mm,winner,inverse_error_actual,inverse_error_node,drift_rad,a_jump\n";
          const auto rows = diagnose(fwd, map, law.options, r);
          for (size_t k = 0; k < rows.size(); ++k) {
            const auto& d = rows[k];
            char line[256];
            std::snprintf(line, sizeof line, "%.4f,%.5f,%.4f,%d,%.5f,%.5f,%.5f,%.5f\n", k * kDt, d.error_px, d.error_mm,
                          d.winner, d.inverse_error_actual, d.inverse_error_node, d.drift_rad, d.a_jump);
            f << line;
          }
        }
      }
    }
  }

  std::printf("ksom_experiment: %d training seeds per map, %lld patterns, 7x7x7, kp %.2f s^-1, 30 Hz, %.0f ms delay, "
              "%.2f px noise\n", seeds, static_cast<long long>(training.patterns),
              kp, kDelay * 1000, kNoise);
  std::printf("configured ksom law: %s\n", describe(configured).c_str());
  if (!training.polish)
    std::printf("maps: the paper's training alone (no polish)\n");
  else if (training.polish_null_sweeps > 0)
    std::printf("maps: polish after training: theta_gamma smoothed along the self-motion (%d sweeps, %.2f rad inside "
                "the limits), then A_gamma of every node from exploratory moves\n", training.polish_null_sweeps,
                training.polish_limit_margin_rad);
  else
    std::printf("maps: A_gamma of every node from exploratory moves after training (polish; no null-space smoothing)\n");
  if (approach_speed > 0)
    std::printf("approach: the target moves from the home tip to each start at %.3f m/s, then holds it for %.0f s\n",
                approach_speed, kApproach);
  else
    std::printf("approach: the target steps from home to each start and holds it for %.0f s (as the rig's scenario)\n",
                kApproach);
  std::printf("cells: median / worst over the seeds; line, ellipse: r.m.s. mm; positioning: r.m.s. px (norm of the 4 stereo "
              "coordinates, true features) over the last 1 s; * = some seed above 2x the median\n\n");
  std::printf("| law | W | line | ellipse | positioning | rline1 | rline2 | rline3 | rpos1 | rpos2 | rpos3 | j3 travel pos. (rad) |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Law& law : laws)
    for (double w3 : {1.0, 100.0}) {
      std::printf("| %s | %s |", law.name.c_str(), w3 == 1 ? "I" : "W3=100");
      for (const Task& task : tasks) {
        std::vector<double> v;
        for (const Score& s : res[law.name][w3][task.name]) v.push_back(s.value);
        const double med = median(v), worst = *std::max_element(v.begin(), v.end());
        const bool px = task.group == "positioning";
        std::printf(" %s / %s%s |", fmt(med, px).c_str(), fmt(worst, px).c_str(), worst > 2 * med ? "*" : "");
      }
      std::vector<double> j3;
      for (const Score& s : res[law.name][w3]["positioning"]) j3.push_back(s.j3_travel);
      std::printf(" %.4f |\n", median(j3));
    }
  if (!json_path.empty()) {
    std::ofstream f(json_path);
    if (!f) {
      std::fprintf(stderr, "ksom_experiment: cannot write %s\n", json_path.c_str());
      return 1;
    }
    // {"seeds": N, "scores": [{"law", "w3", "task", "group", "unit", "values": [seed 1..N]}]}
    f << "{\"seeds\": " << seeds << ", \"scores\": [";
    const char* sep = "\n";
    for (const Law& law : laws)
      for (double w3 : {1.0, 100.0})
        for (const Task& task : tasks) {
          f << sep << " {\"law\": \"" << law.name << "\", \"w3\": " << w3 << ", \"task\": \"" << task.name
            << "\", \"group\": \"" << task.group << "\", \"unit\": \"" << (task.group == "positioning" ? "px" : "mm")
            << "\", \"values\": [";
          const char* vsep = "";
          for (const Score& sc : res[law.name][w3][task.name]) {
            char b[32];
            std::snprintf(b, sizeof b, "%.6g", sc.value);
            f << vsep << (std::isfinite(sc.value) ? b : "null");
            vsep = ", ";
          }
          f << "]}";
          sep = ",\n";
        }
    f << "\n]}\n";
  }
  return 0;
}
