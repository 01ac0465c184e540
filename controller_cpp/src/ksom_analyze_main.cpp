// ksom_analyze: seed 1's checks of a trained KSOM as CSV: eigenvalues of
// LJ·W^{-1/2}·ΣhA at every node (Fig. 4) and the positioning error at every
// node centre (Fig. 5). Fig. 3 (eigenvalues at the centre node during
// training) is written by `ksom_train --snapshots`.
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <functional>
#include <iostream>

#include "controller/analysis.hpp"
#include "controller/cli.hpp"
#include "controller/joint_history.hpp"
#include "controller/laws.hpp"
#include "controller/model_file.hpp"
#include "controller/settings.hpp"

using namespace ctrl;

namespace {

const char* kHelp = R"(usage: ksom_analyze [options]

  --rig NAME          rig the model belongs to (default powercube7)
  --model FILE        model file, as written by ksom_train (required)
  --cameras FILE      camera model to evaluate with (default: the configured one)
  --eigenvalues FILE  CSV: node, eigenvalues (re, im) of LJ(θ_γ)·W^-1/2·ΣhA   [ksom_eigenvalues.csv]
  --errors FILE       CSV: node, coarse/fine positioning error at w_γ (px, mm) [ksom_centre_errors.csv]
  --diagnose DIR      issue 14's diagnosis curves into DIR/ksom_diagnosis_<task>_<law>.csv: the
                      paper's line and ellipse in the kinematic loop (30 Hz, 40 ms late, 0.03 px,
                      from home, feed-forward), the paper-literal law and the configured one; per
                      step |LJ(θ)·Ā − P| at the joints and at θ_γ, drift |θ − θ_map(u)|, jump of Ā
                      at winner changes (the model is used here only, never in the law)
  --help              this text
Prints a summary (share of nodes with the three non-null eigenvalues within
0.2 of 1, error quantiles) on stdout.
)";

Eigen::Vector3d vec3(const YAML::Node& n) { return {n[0].as<double>(), n[1].as<double>(), n[2].as<double>()}; }

void write_diagnosis(const rig::Rig& rig, const ArmSettings& s, const KsomModel& m, const StereoForwardMap& fwd,
                     const std::string& dir) {
  const YAML::Node t = rig.raw["tasks"];
  const Eigen::Vector3d la = vec3(t["line"]["from"]), lb = vec3(t["line"]["to"]);
  const double line_T = (lb - la).norm() / t["line"]["speed_m_s"].as<double>();
  const double ea = t["ellipse"]["a"].as<double>(), eb = t["ellipse"]["b"].as<double>();
  const double ey0 = t["ellipse"]["y0"].as<double>(), ez0 = t["ellipse"]["z0"].as<double>();
  const double period = t["ellipse"]["period_s"].as<double>();
  struct Task {
    std::string name;
    std::function<Eigen::Vector3d(double)> target;
    double duration;
  };
  const Task tasks[] = {
      {"line", [=](double x) { return Eigen::Vector3d(la + (lb - la) * std::clamp(x / line_T, 0.0, 1.0)); }, line_T},
      {"ellipse", [=](double x) {
         const double a = 2 * M_PI * x / period;
         return Eigen::Vector3d(ea * std::sin(a), ey0 + eb * std::cos(a), ez0);
       }, period}};
  struct Law {
    std::string name;
    KsomServoOptions options;
    double kp;
  };
  const Law laws[] = {{"paper", KsomServoOptions{}, s.kp}, {"configured", s.servo, s.ksom_kp}};
  const double dt = 1.0 / 30;
  const PlantOptions plant{0.040, 0.03, 1};
  for (const auto& [law_name, o, kp] : laws) {
    const KsomServoMap map(m, s.servo_sigma, o.null_rank);
    for (const Task& task : tasks) {
      int winner = -1;
      Vec4 integral = Vec4::Zero();
      JointHistory history;   // the joints at the images' time, for the delay compensation
      std::int64_t now_us = 0;
      auto law = [&](bool ff) {
        return [&, ff](const Vec6& q, const Vec4& uc, const Vec4& ut, const Vec4& ud) {
          history.add(now_us, q);
          const auto q_image = history.at(now_us - static_cast<std::int64_t>(plant.delay_s * 1e6));
          now_us += static_cast<std::int64_t>(dt * 1e6);
          const KsomLawOutput out = ksom_law(map, o, uc, ut, ff ? ud : Vec4::Zero(), kp, winner, &q, &integral, dt,
                                             q_image ? &*q_image : nullptr, plant.delay_s);
          winner = out.winner;
          return out.qdot;
        };
      };
      const Eigen::Vector3d start = task.target(0);
      const ServoRun approach = run_servo(fwd, rig.powercube7.home.head<6>(), [start](double) { return start; },
                                          law(false), dt, 300, plant);
      const ServoRun run = run_servo(fwd, approach.q_final, task.target, law(true), dt, int(task.duration / dt), plant);
      const std::string path = dir + "/ksom_diagnosis_" + task.name + "_" + law_name + ".csv";
      std::ofstream f(path);
      if (!f) throw UsageError("cannot write " + path);
      f << "# ksom law: " << describe(o) << "; kp " << kp << " s^-1, feed-forward; kinematic loop, 30 Hz, 40 ms, 0.03 px\n";
      f << "t_s,error_px,error_mm,winner,inverse_error_actual,inverse_error_node,drift_rad,a_jump\n";
      const auto rows = diagnose(fwd, map, o, run);
      for (size_t k = 0; k < rows.size(); ++k) {
        const DiagnosisRow& d = rows[k];
        char line[256];
        std::snprintf(line, sizeof line, "%.4f,%.5f,%.4f,%d,%.5f,%.5f,%.5f,%.5f\n", k * dt, d.error_px, d.error_mm,
                      d.winner, d.inverse_error_actual, d.inverse_error_node, d.drift_rad, d.a_jump);
        f << line;
      }
    }
  }
}

int run(int argc, char** argv) {
  std::string rig_name = "powercube7", model_path, cameras_file, eig_file = "ksom_eigenvalues.csv",
              err_file = "ksom_centre_errors.csv", diagnose_dir;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kHelp;
      return 0;
    } else if (take_option(argc, argv, i, "--rig", &rig_name) || take_option(argc, argv, i, "--model", &model_path) ||
               take_option(argc, argv, i, "--cameras", &cameras_file) ||
               take_option(argc, argv, i, "--eigenvalues", &eig_file) ||
               take_option(argc, argv, i, "--errors", &err_file) ||
               take_option(argc, argv, i, "--diagnose", &diagnose_dir)) {
    } else {
      throw UsageError("unknown argument '" + a + "' (see --help)");
    }
  }
  const rig::Rig rig = rig::load_rig(rig_name);
  const ArmSettings s = load_arm_settings(rig, rig::process_config("controller", rig.name));
  if (model_path.empty()) throw UsageError("--model FILE is required (a model written by ksom_train)");
  ModelMetadata meta;
  const KsomModel m = load_model_for(model_path, rig.name, rig::config_hash(rig.name), &meta);
  const StereoForwardMap forward(rig.powercube7, cameras_file.empty() ? rig.cameras : load_cameras(cameras_file, rig.name));

  std::ofstream eig(eig_file), err(err_file);
  if (!eig) throw UsageError("cannot write " + eig_file);
  if (!err) throw UsageError("cannot write " + err_file);
  eig << "node_i,node_j,node_k,interior,ev0_re,ev0_im,ev1_re,ev1_im,ev2_re,ev2_im,ev3_re,ev3_im\n";
  err << "node_i,node_j,node_k,interior,coarse_px,fine_px,fine_mm\n";
  int good = 0, good_interior = 0, interior_nodes = 0;
  std::vector<double> fine_mm;
  for (int idx = 0; idx < m.size(); ++idx) {
    const auto c = m.lattice.coords(idx);
    const bool interior = c[0] > 0 && c[1] > 0 && c[2] > 0 && c[0] < m.lattice.nx - 1 && c[1] < m.lattice.ny - 1 &&
                          c[2] < m.lattice.nz - 1;
    const Eigen::Vector4cd ev = node_eigenvalues(m, forward, idx, s.servo_sigma);
    eig << c[0] << ',' << c[1] << ',' << c[2] << ',' << interior;
    for (int k = 0; k < 4; ++k) eig << ',' << ev[k].real() << ',' << ev[k].imag();
    eig << '\n';
    bool ok = std::abs(ev[0]) < 0.2;
    for (int k = 1; k < 4; ++k) ok &= std::abs(ev[k] - 1.0) < 0.2;
    good += ok;
    interior_nodes += interior;
    good_interior += ok && interior;
    const CentreError e = centre_error(m, forward, idx, s.servo_sigma);
    err << c[0] << ',' << c[1] << ',' << c[2] << ',' << interior << ',' << e.coarse_px << ',' << e.fine_px << ','
        << e.fine_mm << '\n';
    fine_mm.push_back(e.fine_mm);
  }
  std::sort(fine_mm.begin(), fine_mm.end());
  if (!diagnose_dir.empty()) write_diagnosis(rig, s, m, forward, diagnose_dir);
  std::printf("model %s: %dx%dx%d, W = diag(%g,%g,%g,%g,%g,%g), %lld patterns, seed %llu, cameras %s\n",
              model_path.c_str(), m.lattice.nx, m.lattice.ny, m.lattice.nz, m.weights[0], m.weights[1], m.weights[2],
              m.weights[3], m.weights[4], m.weights[5], static_cast<long long>(meta.patterns),
              static_cast<unsigned long long>(meta.seed), meta.cameras.c_str());
  std::printf("eigenvalues within 0.2 of 1 (and one within 0.2 of 0): %d/%d nodes, %d/%d interior nodes\n", good,
              m.size(), good_interior, interior_nodes);
  std::printf("positioning error at the node centres (fine move): median %.2f mm, 90%% %.2f mm, max %.2f mm\n",
              fine_mm[fine_mm.size() / 2], fine_mm[fine_mm.size() * 9 / 10], fine_mm.back());
  std::printf("wrote %s, %s\n", eig_file.c_str(), err_file.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return ctrl::run_main("ksom_analyze", run, argc, argv); }
