// Seed 1 Section 7 tasks in the kinematic simulation (no LCM): positioning,
// line and ellipse with the minimum-norm and the weighted KSOM, with and
// without target feed-forward, 30 Hz servo. usage: ksom_tasks_bench [--model-w1 F] [--model-w100 F]
#include <cstdio>
#include <string>

#include "controller/analysis.hpp"
#include "controller/cli.hpp"
#include "controller/laws.hpp"
#include "controller/model_file.hpp"
#include "controller/settings.hpp"

using namespace ctrl;

int main(int argc, char** argv) {
  std::string files[2];
  for (int i = 1; i < argc; ++i)
    if (!take_option(argc, argv, i, "--model-w1", &files[0]) && !take_option(argc, argv, i, "--model-w100", &files[1])) {
      std::fprintf(stderr, "usage: ksom_tasks_bench [--model-w1 FILE] [--model-w100 FILE]\n");
      return 2;
    }
  const rig::Rig rig = rig::load_rig("powercube7");
  const ArmSettings s = load_arm_settings(rig, rig::process_config("controller", "powercube7"));
  const StereoForwardMap fwd(rig.powercube7, rig.cameras);
  const YAML::Node tasks = rig.raw["tasks"];
  const double dt = 1.0 / 30;
  std::printf("kp %.2f s^-1, servo at %.0f Hz, config seed %llu\n", s.kp, 1 / dt,
              static_cast<unsigned long long>(s.training.seed));
  std::printf("%-8s %-11s %-4s %10s %10s %10s %12s\n", "W3", "task", "ff", "rms mm", "rms px", "final px", "j3 travel");
  for (int k = 0; k < 2; ++k) {
    const double w3 = k == 0 ? 1 : 100;
    KsomModel m;
    if (!files[k].empty()) {
      m = load_model_for(files[k], rig.name, rig::config_hash(rig.name));
    } else {
      TrainingSettings t = s.training;
      t.weights[2] = w3;
      m = train_ksom(fwd, rig.workspace, t);
    }
    const KsomServoMap map(m, s.servo_sigma);
    auto start_at = [&](const Eigen::Vector3d& p) {
      const Vec4 u = fwd.project(p);
      const int win = nearest_node(m.w, u);
      Vec6 q = m.theta[win] + map.inverse_jacobian(win) * (u - m.w[win]);
      for (int it = 0; it < 5; ++it) q += map.inverse_jacobian(win) * (u - fwd(q));
      return q;
    };
    auto vec3 = [](const YAML::Node& n) { return Eigen::Vector3d(n[0].as<double>(), n[1].as<double>(), n[2].as<double>()); };
    const Eigen::Vector3d p0 = vec3(tasks["positioning"]["start"]), p1 = vec3(tasks["positioning"]["goal"]);
    const Eigen::Vector3d la = vec3(tasks["line"]["from"]), lb = vec3(tasks["line"]["to"]);
    const double line_t = (lb - la).norm() / tasks["line"]["speed_m_s"].as<double>();
    const double ea = tasks["ellipse"]["a"].as<double>(), eb = tasks["ellipse"]["b"].as<double>();
    const double ey0 = tasks["ellipse"]["y0"].as<double>(), ez0 = tasks["ellipse"]["z0"].as<double>();
    const double period = tasks["ellipse"]["period_s"].as<double>();
    struct Task {
      const char* name;
      std::function<Eigen::Vector3d(double)> target;
      double duration;
    };
    const Task list[] = {
        {"positioning", [&](double) { return p1; }, 30},
        {"line", [&](double t) { return Eigen::Vector3d(la + (lb - la) * std::clamp(t / line_t, 0.0, 1.0)); }, line_t},
        {"ellipse", [&](double t) {
           const double a = 2 * M_PI * t / period;
           return Eigen::Vector3d(ea * std::sin(a), ey0 + eb * std::cos(a), ez0);
         }, period}};
    for (const Task& task : list) {
      for (bool ff : {false, true}) {
        if (std::string(task.name) == "positioning" && ff) continue;
        int winner = -1;
        const Eigen::Vector3d first = std::string(task.name) == "positioning" ? p0 : task.target(0);
        const ServoRun run = run_servo(
            fwd, start_at(first), task.target,
            [&](const Vec6&, const Vec4& uc, const Vec4& ut, const Vec4& ud) {
              const KsomLawOutput o = ksom_law(map, uc, ut, ff ? ud : Vec4::Zero(), s.kp, winner);
              winner = o.winner;
              return o.qdot;
            },
            dt, static_cast<int>(task.duration / dt));
        double mm = 0, px = 0;
        const size_t skip = std::string(task.name) == "positioning" ? 0 : run.error_mm.size() / 10;  // settle
        for (size_t i = skip; i < run.error_mm.size(); ++i) {
          mm += run.error_mm[i] * run.error_mm[i];
          px += run.error_px[i] * run.error_px[i];
        }
        const double n = double(run.error_mm.size() - skip);
        std::printf("%-8g %-11s %-4s %10.2f %10.3f %10.3f %12.4f\n", w3, task.name, ff ? "yes" : "no",
                    std::sqrt(mm / n), std::sqrt(px / n), run.error_px.back(), run.travel[2]);
      }
    }
  }
}
