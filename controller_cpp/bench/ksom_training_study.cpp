// Training-setup study (was ksom_experiment before issue 14): trains over several seeds and reports quality
// (eigenvalues within 0.2 of 1, centre errors, Table 3 closed loop, joint-3
// travel on the line task). Usage: ksom_training_study N_LATTICE PATTERNS SEEDS [W3] [mid|home]
// Overrides of the schedule for the study, by environment: ANOISE (a_noise),
// SIG0 (initial σ = σ'), EPS0, EPSP0 (initial ε, ε'), MAXCORR, CLAMPN=1,
// IKSTART=1 (start Table 3 from a home-seeded inverse kinematics instead of the
// map's own joints), DIAG=1 (quality every 5 % of the run), TRACE=1 (servo steps).
// The defaults are TrainingSettings' (not config/controller.yaml's): pass
// ANOISE=0.003 and `home` for the configured setup.
#include <chrono>
#include <cstdio>
#include <cstdlib>

#include "controller/analysis.hpp"
#include "controller/laws.hpp"
#include "controller/training.hpp"

using namespace ctrl;

int main(int argc, char** argv) {
  const int n = argc > 1 ? std::atoi(argv[1]) : 5;
  const long patterns = argc > 2 ? std::atol(argv[2]) : 50000;
  const int seeds = argc > 3 ? std::atoi(argv[3]) : 3;
  const double w3 = argc > 4 ? std::atof(argv[4]) : 1.0;
  const std::string init = argc > 5 ? argv[5] : "mid";
  const rig::Rig rig = rig::load_rig("powercube7");
  const StereoForwardMap fwd(rig.powercube7, rig.cameras);
  const Eigen::Vector3d p0(-0.1, 0.55, 0.15), p1(0.1, 0.75, 0.35);
  for (int seed = 1; seed <= seeds; ++seed) {
    TrainingSettings s;
    s.lattice = {n, n, n};
    s.patterns = patterns;
    s.seed = seed;
    s.weights[2] = w3;
    s.theta_init = init;
    if (getenv("ANOISE")) s.init.a_noise = atof(getenv("ANOISE"));
    if (getenv("SIG0")) s.schedule.sigma.initial = s.schedule.sigma_prime.initial = atof(getenv("SIG0"));
    if (getenv("EPSP0")) s.schedule.epsilon_prime.initial = atof(getenv("EPSP0"));
    if (getenv("MAXCORR")) s.schedule.max_correction_rad = atof(getenv("MAXCORR"));
    if (getenv("CLAMPN")) s.schedule.clamp_nodes = true;
    if (getenv("EPS0")) s.schedule.epsilon.initial = atof(getenv("EPS0"));
    TrainingStats st;
    const auto t0 = std::chrono::steady_clock::now();
    auto diag = [&](std::int64_t done, std::int64_t, const KsomModel& mm) {
      std::vector<double> e; int atlim = 0; double anorm = 0;
      const Vec6 lo = joint_min(rig.powercube7), hi = joint_max(rig.powercube7);
      for (int idx = 0; idx < mm.size(); ++idx) { e.push_back(centre_error(mm, fwd, idx, 0.5).fine_px);
        for (int j = 0; j < 6; ++j) atlim += (mm.theta[idx][j] <= lo[j] + 0.01 || mm.theta[idx][j] >= hi[j] - 0.01);
        anorm += mm.A[idx].norm(); }
      std::sort(e.begin(), e.end());
      std::printf("   %7ld med %.1f px max %.1f  at-limit %d  |A| %.4f\n", (long)done, e[e.size()/2], e.back(), atlim, anorm / mm.size());
    };
    const KsomModel m = getenv("DIAG") ? train_ksom(fwd, rig.workspace, s, &st, diag, patterns / 20) : train_ksom(fwd, rig.workspace, s, &st);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    int interior = 0, good = 0;
    std::vector<double> errs;
    for (int idx = 0; idx < m.size(); ++idx) {
      const auto c = m.lattice.coords(idx);
      errs.push_back(centre_error(m, fwd, idx, 0.5).fine_mm);
      if (c[0] == 0 || c[1] == 0 || c[2] == 0 || c[0] == n - 1 || c[1] == n - 1 || c[2] == n - 1) continue;
      ++interior;
      const auto ev = node_eigenvalues(m, fwd, idx, 0.5);
      bool ok = true;
      for (int k = 1; k < 4; ++k) ok &= std::abs(ev[k] - 1.0) < 0.2;
      if (idx == centre_node(m.lattice)) std::printf("centre ev %.3f%+.3fi %.3f%+.3fi %.3f%+.3fi %.3f%+.3fi\n", ev[0].real(), ev[0].imag(), ev[1].real(), ev[1].imag(), ev[2].real(), ev[2].imag(), ev[3].real(), ev[3].imag());
      good += ok;
    }
    std::sort(errs.begin(), errs.end());
    KsomServoMap map(m, 0.5);
    int prev = -1;
    auto map_joints = [&](const Eigen::Vector3d& p) {
      const Vec4 u = fwd.project(p);
      const int win = nearest_node(m.w, u);
      Vec6 q = m.theta[win] + map.inverse_jacobian(win) * (u - m.w[win]);
      for (int it = 0; it < 5; ++it) q += map.inverse_jacobian(win) * (u - fwd(q));
      return q;
    };
    const Vec6 q0 = getenv("IKSTART") ? joints_for_point(fwd, p0, rig.powercube7.home.head<6>()) : map_joints(p0);
    auto law = [&](const Vec6&, const Vec4& uc, const Vec4& ut, const Vec4&) {
      auto o = ksom_law(map, uc, ut, Vec4::Zero(), 1.0, prev);
      prev = o.winner;
      if (getenv("TRACE")) { auto c = m.lattice.coords(o.winner); auto ev = node_eigenvalues(m, fwd, o.winner, 0.5); std::printf("  e %.2f win %d,%d,%d ev %.2f %.2f %.2f %.2f\n", (ut-uc).norm(), c[0],c[1],c[2], ev[0].real(), ev[1].real(), ev[2].real(), ev[3].real()); }
      return o.qdot;
    };
    const ServoRun pos = run_servo(fwd, q0, [&](double) { return p1; }, law, 0.1, 300);
    auto ibvs = [&](const Vec6& q, const Vec4& uc, const Vec4& ut, const Vec4&) {
      return ibvs_global_law(fwd, q, ut - uc, Vec4::Zero(), 1.0, m.w_inv_sqrt());
    };
    const ServoRun posi = run_servo(fwd, q0, [&](double) { return p1; }, ibvs, 0.1, 300);
    std::printf("ibvs final %.3g px start %.1f; ksom err at steps 0,1,2,5,10,20: %.1f %.1f %.1f %.1f %.1f %.1f\n", posi.error_px.back(), posi.error_px[0],
      pos.error_px[0], pos.error_px[1], pos.error_px[2], pos.error_px[5], pos.error_px[10], pos.error_px[20]);
    // line task: start at line start, track at 0.02 m/s
    const Eigen::Vector3d la(0.3, 0.7, 0.05), lb(-0.2, 0.6, 0.28);
    const double len = (lb - la).norm(), T = len / 0.02;
    const Vec6 ql = map_joints(la);
    prev = -1;
    auto lawff = [&](const Vec6&, const Vec4& uc, const Vec4& ut, const Vec4& ud) {
      auto o = ksom_law(map, uc, ut, ud, 1.0, prev);
      prev = o.winner;
      return o.qdot;
    };
    // settle on the start first with the map, then track
    const ServoRun line = run_servo(
        fwd, ql, [&](double t) { return la + (lb - la) * std::clamp(t / T, 0.0, 1.0); }, lawff, 0.1, int(T / 0.1) + 50);
    double rms = 0;
    for (double e : line.error_mm) rms += e * e;
    rms = std::sqrt(rms / line.error_mm.size());
    std::printf("seed %d: %.2fs kept %.3f  interior ev ok %d/%d  centre mm med %.1f max %.1f  pos final %.3f px (max %.1f)  line rms %.2f mm j3 travel %.4f rad tail %.2f\n",
                seed, secs, double(st.patterns) / st.tried, good, interior, errs[errs.size() / 2], errs.back(),
                pos.error_px.back(), *std::max_element(pos.error_px.begin(), pos.error_px.end()), rms, line.travel[2],
                st.mean_error_last_px);
  }
}
