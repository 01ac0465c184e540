// ns per servo step, ksom vs ibvs-global (and ibvs-local, brute-force ksom),
// measured side by side on the same recorded closed-loop inputs (Table 3
// move at 30 Hz); the ksom law as configured (issue 14) and paper-literal. usage: controller_bench [--model FILE] [--repeat N]
#include <chrono>
#include <cstdio>
#include <string>

#include "controller/analysis.hpp"
#include "controller/cli.hpp"
#include "controller/laws.hpp"
#include "controller/model_file.hpp"
#include "controller/settings.hpp"

using namespace ctrl;

namespace {

template <typename F>
double ns_per_call(int n, F&& f) {
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < n; ++i) f(i);
  return std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count() / n;
}

}  // namespace

int main(int argc, char** argv) {
  std::string model_path, repeat_opt = "20";
  for (int i = 1; i < argc; ++i)
    if (!take_option(argc, argv, i, "--model", &model_path) && !take_option(argc, argv, i, "--repeat", &repeat_opt)) {
      std::fprintf(stderr, "usage: controller_bench --model FILE [--repeat N]\n");
      return 2;
    }
  if (model_path.empty()) {
    std::fprintf(stderr, "controller_bench: --model FILE is required (a model written by ksom_train)\n");
    return 2;
  }
  const rig::Rig rig = rig::load_rig("powercube7");
  const ArmSettings s = load_arm_settings(rig, rig::process_config("controller", "powercube7"));
  const StereoForwardMap fwd(rig.powercube7, rig.cameras);
  const KsomModel model = load_model_for(model_path, rig.name,
                                         rig::config_hash(rig.name));
  const KsomServoMap map(model, s.servo_sigma, s.servo.null_rank);
  // The law `controller` runs with this config (issue 14: continuous map and
  // null-space pull when configured); the paper-literal law beside it.
  const KsomServoOptions configured = s.servo;

  // Record the inputs of a closed-loop Table 3 move (ibvs-global, 30 Hz, slow gain).
  const Eigen::Vector3d start(-0.1, 0.55, 0.15), goal(0.1, 0.75, 0.35);
  const Vec6 q0 = joints_for_point(fwd, start, rig.powercube7.home.head<6>());
  std::vector<Vec6> qs;
  std::vector<Vec4> ucs;
  const Vec4 ut = fwd.project(goal);
  run_servo(fwd, q0, [&](double) { return goal; },
            [&](const Vec6& q, const Vec4& uc, const Vec4& t, const Vec4&) {
              qs.push_back(q);
              ucs.push_back(uc);
              return ibvs_global_law(fwd, q, t - uc, Vec4::Zero(), 0.5, Vec6::Ones());
            },
            1.0 / 30, 300);
  const int n = static_cast<int>(qs.size()), reps = static_cast<int>(parse_integer(repeat_opt, "--repeat"));
  volatile double sink = 0;
  int winner = -1;
  long examined = 0;
  const Vec6 ones = Vec6::Ones();
  double best[5] = {1e18, 1e18, 1e18, 1e18, 1e18};
  double part[3] = {1e18, 1e18, 1e18};  // breakdown of the configured step: search, Ā only, Ā + Ḡ + θ_map
  std::vector<std::pair<double, int>> near;
  KsomBlend blend_out;
  KsomServoOptions no_pull = configured;
  no_pull.null_gain = 0;
  int winner_c = -1, target_c = -1;
  long examined_c = 0;
  const Mat64 pinv_t = weighted_pseudo_inverse(fwd.image_jacobian(model_inverse(fwd, ut, q0)), ones);
  for (int r = 0; r < reps; ++r) {
    const double ksom_c = ns_per_call(n, [&](int i) {
      const KsomLawOutput o =
          ksom_law(map, configured, ucs[i], ut, Vec4::Zero(), 1.0, winner_c, &qs[i], nullptr, 0, nullptr, 0, target_c);
      winner_c = o.winner;
      target_c = o.target_winner;
      examined_c += map.last_examined();
      sink = sink + o.qdot[0];
    });
    const double ksom = ns_per_call(n, [&](int i) {
      const KsomLawOutput o = ksom_law(map, ucs[i], ut, Vec4::Zero(), 1.0, winner);
      winner = o.winner;
      examined += map.last_examined();
      sink = sink + o.qdot[0];
    });
    const double brute = ns_per_call(n, [&](int i) {
      sink = sink + ksom_law(map, ucs[i], ut, Vec4::Zero(), 1.0, -1).qdot[0];
    });
    const double global = ns_per_call(n, [&](int i) {
      sink = sink + ibvs_global_law(fwd, qs[i], ut - ucs[i], Vec4::Zero(), 1.0, ones)[0];
    });
    const double local = ns_per_call(n, [&](int i) { sink = sink + ibvs_local_law(pinv_t, ut - ucs[i], Vec4::Zero(), 1.0)[0]; });
    best[0] = std::min(best[0], ksom);
    best[1] = std::min(best[1], brute);
    best[2] = std::min(best[2], global);
    best[3] = std::min(best[3], local);
    best[4] = std::min(best[4], ksom_c);
    int w0 = -1, w1 = -1, w2 = -1;
    part[0] = std::min(part[0], ns_per_call(n, [&](int i) {
      map.nearest(ucs[i], w0, configured.neighbours, near);
      w0 = near[0].second;
      sink = sink + near[0].first;
    }));
    part[1] = std::min(part[1], ns_per_call(n, [&](int i) {
      map.blend(ucs[i], w1, no_pull, blend_out);
      w1 = blend_out.winner;
      sink = sink + blend_out.A(0, 0);
    }));
    part[2] = std::min(part[2], ns_per_call(n, [&](int i) {
      map.blend(ucs[i], w2, configured, blend_out);
      w2 = blend_out.winner;
      sink = sink + blend_out.A(0, 0);
    }));
  }
  std::printf("servo step, best of %d runs over %d recorded steps (%dx%dx%d lattice):\n", reps, n, model.lattice.nx,
              model.lattice.ny, model.lattice.nz);
  std::printf("  ksom as configured: %s\n", describe(configured).c_str());
  std::printf("                                          %8.1f ns  (%.1f nodes examined per step)\n", best[4],
              double(examined_c) / (double(n) * reps));
  if (configured.continuous)
    std::printf("    of which: k-nearest search %.1f ns, + kernel and Ā blend %.1f ns, + Ḡ and θ_map %.1f ns\n", part[0],
                part[1], part[2]);
  std::printf("  ksom paper-literal (warm-started exact winner search) %8.1f ns  (%.1f nodes examined per step)\n", best[0],
              double(examined) / (double(n) * reps));
  std::printf("  ksom paper-literal (brute-force winner search)        %8.1f ns\n", best[1]);
  std::printf("  ibvs-global (model LJ + COD pinv)       %8.1f ns\n", best[2]);
  std::printf("  ibvs-local  (fixed pinv)                %8.1f ns\n", best[3]);
  std::printf("  ratio ibvs-global / ksom as configured: %.1f (paper-literal: %.1f)\n", best[2] / best[4], best[2] / best[0]);
  // One machine-readable line for bench/run_all.py (ksom_ns: the configured law).
  std::printf("RESULT {\"ksom_ns\": %.2f, \"ksom_paper_ns\": %.2f, \"ksom_exhaustive_ns\": %.2f, \"ibvs_global_ns\": %.2f, "
              "\"ibvs_local_ns\": %.2f, \"ratio_ibvs_global_over_ksom\": %.2f}\n",
              best[4], best[0], best[1], best[2], best[3], best[2] / best[4]);
  return sink == 12345.678 ? 1 : 0;
}
