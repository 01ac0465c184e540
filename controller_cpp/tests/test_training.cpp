// Proofs of seed 1's claims on the rig's own kinematics and cameras (no LCM):
// the KSOM learns (LJ)⁺, closes the loop of Table 3, and the weighted map
// restrains joint 3.
#include <gtest/gtest.h>

#include "controller/analysis.hpp"
#include "controller/laws.hpp"
#include "controller/settings.hpp"
#include "controller/training.hpp"

namespace ctrl {
namespace {

struct Rig7 {
  rig::Rig rig = rig::load_rig("powercube7");
  ArmSettings settings = load_arm_settings(rig, rig::process_config("controller", "powercube7"));
  StereoForwardMap forward{rig.powercube7, rig.cameras};
};

bool interior(const Lattice& l, int idx) {
  const auto c = l.coords(idx);
  return c[0] > 0 && c[1] > 0 && c[2] > 0 && c[0] < l.nx - 1 && c[1] < l.ny - 1 && c[2] < l.nz - 1;
}

// The arm placed by the map itself at p (coarse move, then fine moves): the
// configuration the KSOM associates with that point.
Vec6 map_joints(const KsomModel& m, const KsomServoMap& map, const StereoForwardMap& fwd, const Eigen::Vector3d& p) {
  const Vec4 u = fwd.project(p);
  const int win = nearest_node(m.w, u);
  Vec6 q = m.theta[win] + map.inverse_jacobian(win) * (u - m.w[win]);
  for (int it = 0; it < 5; ++it) q += map.inverse_jacobian(win) * (u - fwd(q));
  return q;
}

VelocityLaw ksom_velocity(const KsomServoMap& map, double kp, bool feed_forward, int* winner) {
  return [&map, kp, feed_forward, winner](const Vec6&, const Vec4& uc, const Vec4& ut, const Vec4& udot) {
    const KsomLawOutput o = ksom_law(map, uc, ut, feed_forward ? udot : Vec4::Zero(), kp, *winner);
    *winner = o.winner;
    return o.qdot;
  };
}

TEST(KsomTraining, DeterministicForASeed) {
  Rig7 r;
  TrainingSettings s = r.settings.training;
  s.lattice = {3, 3, 3};
  s.patterns = 2000;
  const KsomModel a = train_ksom(r.forward, r.rig.workspace, s);
  const KsomModel b = train_ksom(r.forward, r.rig.workspace, s);
  for (int i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a.w[i], b.w[i]);
    EXPECT_EQ(a.theta[i], b.theta[i]);
    EXPECT_EQ(a.A[i], b.A[i]);
  }
  s.seed += 1;
  const KsomModel c = train_ksom(r.forward, r.rig.workspace, s);
  EXPECT_NE(a.w[0], c.w[0]);
}

TEST(KsomTraining, SmallLatticeLearnsThePseudoInverseAtInteriorNodes) {
  // 5×5×5, 50k patterns. LJ is 4×6 of rank 3 (a 3-D point seen twice), so
  // J·ΣhA is a projection: three eigenvalues → 1, one → 0 (seed 1 Eq. 17).
  Rig7 r;
  TrainingSettings s = r.settings.training;
  s.lattice = {5, 5, 5};
  s.patterns = 50000;
  s.seed = 2;  // quality varies with the seed: see README (5 of 8 seeds reach >= 23/27)
  const KsomModel m = train_ksom(r.forward, r.rig.workspace, s);
  int nodes = 0, good = 0;
  for (int idx = 0; idx < m.size(); ++idx) {
    if (!interior(m.lattice, idx)) continue;
    ++nodes;
    const Eigen::Vector4cd ev = node_eigenvalues(m, r.forward, idx, r.settings.servo_sigma);
    bool ok = std::abs(ev[0]) < 0.2;
    for (int k = 1; k < 4; ++k) ok &= std::abs(ev[k] - 1.0) < 0.2;
    good += ok;
  }
  EXPECT_EQ(nodes, 27);
  EXPECT_GE(good, 23) << good << " of " << nodes << " interior nodes have eigenvalues within 0.2 of 1";
}

TEST(KsomTraining, PolishGivesEveryNodeTheWMetricPseudoInverseAtItsJoints) {
  // A short run leaves poor nodes; the exploration must give every node the rank-3 W-metric
  // pseudo-inverse of the image Jacobian at its joints, and leave θ_γ and w_γ as trained.
  // The model's LJ is used here to check, never by polish_model.
  Rig7 r;
  TrainingSettings s = r.settings.training;
  s.lattice = {3, 3, 3};
  s.patterns = 3000;
  s.weights[2] = 100;
  s.polish = false;
  const KsomModel trained = train_ksom(r.forward, r.rig.workspace, s);
  KsomModel m = trained;
  const PolishStats stats = polish_model(m, r.forward);
  EXPECT_EQ(stats.nodes, 27);
  EXPECT_EQ(stats.skipped, 0);
  const Vec6 w_inv_sqrt = m.w_inv_sqrt();
  double worst_before = 0, worst_after = 0;
  for (int idx = 0; idx < m.size(); ++idx) {
    EXPECT_EQ(m.theta[idx], trained.theta[idx]);
    EXPECT_EQ(m.w[idx], trained.w[idx]);
    const Eigen::Matrix<double, 4, 6> scaled = r.forward.image_jacobian(m.theta[idx]) * w_inv_sqrt.asDiagonal();
    const Eigen::JacobiSVD<Eigen::Matrix<double, 4, 6>> svd(scaled, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Mat64 exact = Mat64::Zero();
    for (int k = 0; k < 3; ++k)
      exact += svd.matrixV().col(k) * (svd.matrixU().col(k).transpose() / svd.singularValues()[k]);
    worst_before = std::max(worst_before, (trained.A[idx] - exact).norm() / exact.norm());
    worst_after = std::max(worst_after, (m.A[idx] - exact).norm() / exact.norm());
  }
  std::printf("worst relative error of A_gamma: %.3g trained (3000 patterns), %.3g polished\n", worst_before,
              worst_after);
  EXPECT_GT(worst_before, 0.1) << "3000 patterns should leave the map poor";
  // central differences at 2 mrad, O(step²): measured 1.2e-6; the bound leaves 100× for other rigs
  EXPECT_LT(worst_after, 1e-4);
  // train_ksom applies it when asked (without the null-space smoothing, which moves θ_γ)
  s.polish = true;
  s.polish_null_sweeps = 0;
  const KsomModel polished = train_ksom(r.forward, r.rig.workspace, s);
  for (int idx = 0; idx < m.size(); ++idx) EXPECT_EQ(polished.A[idx], m.A[idx]);
  EXPECT_THROW(polish_model(m, r.forward, 0.0), std::invalid_argument);
}

TEST(KsomTraining, NullSpaceSmoothingUntwistsTheMapKeepingEveryNodesFeatures) {
  // A 5×5×5 map from 50k patterns: its neighbouring nodes sit at different places of the arm's
  // self-motion. Smoothing must make them agree, keep each node's features, keep w_γ, and put
  // every node it moved inside the shrunk limits.
  Rig7 r;
  TrainingSettings s = r.settings.training;
  s.lattice = {5, 5, 5};
  s.patterns = 50000;
  s.polish = false;
  const KsomModel trained = train_ksom(r.forward, r.rig.workspace, s);
  const Vec6 lo = joint_min(r.rig.powercube7).array() + 0.1, hi = joint_max(r.rig.powercube7).array() - 0.1;
  KsomModel m = trained;
  const SmoothStats stats = smooth_null_space(m, r.forward, lo, hi, 30);
  const double before = null_space_twist(trained, r.forward), after = null_space_twist(m, r.forward);
  std::printf("null-space twist %.4f -> %.4f; moved %d, jumped %d, refused %d, never moved %d\n", before, after,
              stats.moved, stats.jumped, stats.refused, stats.never_moved);
  // measured 0.351 -> 0.040 (seed 3); half leaves room for other rigs, and a step that does nothing fails it
  EXPECT_LT(after, 0.5 * before);
  EXPECT_EQ(stats.moved + stats.jumped + stats.refused, 30 * m.size());
  for (int idx = 0; idx < m.size(); ++idx) {
    EXPECT_EQ(m.w[idx], trained.w[idx]);
    EXPECT_EQ(m.A[idx], trained.A[idx]);
    // smooth_null_space accepts a node within 0.05 px of the features it was trained to
    EXPECT_LE((r.forward(m.theta[idx]) - r.forward(trained.theta[idx])).norm(), 0.05) << "node " << idx;
    if (m.theta[idx] != trained.theta[idx]) {
      EXPECT_TRUE((m.theta[idx].array() >= lo.array() - 1e-12).all() && (m.theta[idx].array() <= hi.array() + 1e-12).all())
          << "node " << idx << " moved outside the box";
    }
  }
  EXPECT_LT(stats.never_moved, m.size() / 10);
  // train_ksom runs it before the polish, with the config's margin
  s.polish = true;
  s.polish_null_sweeps = 30;
  s.polish_limit_margin_rad = 0.1;
  TrainingStats ts;
  const KsomModel polished = train_ksom(r.forward, r.rig.workspace, s, &ts);
  for (int idx = 0; idx < m.size(); ++idx) EXPECT_EQ(polished.theta[idx], m.theta[idx]);
  EXPECT_DOUBLE_EQ(ts.twist_before, before);
  EXPECT_DOUBLE_EQ(ts.twist_after, after);
  EXPECT_THROW(smooth_null_space(m, r.forward, lo, hi, -1), std::invalid_argument);
  EXPECT_THROW(smooth_null_space(m, r.forward, hi, lo, 1), std::invalid_argument);
  EXPECT_THROW(smooth_null_space(m, r.forward, lo, hi, 1, 0.0), std::invalid_argument);
}

class DefaultModels : public ::testing::Test {
 protected:
  KsomModel train(double w3) {
    TrainingSettings s = r.settings.training;  // 7×7×7, 500k patterns, the seed of config/controller.yaml
    s.weights = Vec6::Ones();
    s.weights[2] = w3;
    return train_ksom(r.forward, r.rig.workspace, s);
  }
  Rig7 r;
};

TEST_F(DefaultModels, KsomServoReachesTable3GoalBelowHalfAPixel) {
  const KsomModel m = train(1);
  const KsomServoMap map(m, r.settings.servo_sigma);
  const Eigen::Vector3d start(-0.1, 0.55, 0.15), goal(0.1, 0.75, 0.35);
  const Vec6 q0 = map_joints(m, map, r.forward, start);
  ASSERT_LT(1000 * (tip_position(r.rig.powercube7, q0) - start).norm(), 5.0);
  int winner = -1;
  const ServoRun run = run_servo(r.forward, q0, [&](double) { return goal; },
                                 ksom_velocity(map, r.settings.kp, false, &winner), 0.1, 300);
  EXPECT_GT(run.error_px.front(), 50);
  EXPECT_LT(run.error_px.back(), 0.5);
  EXPECT_LT(run.error_mm.back(), 2.0);
  // Monotone enough: the error never grows beyond the start.
  EXPECT_LE(*std::max_element(run.error_px.begin(), run.error_px.end()), run.error_px.front() + 1e-9);
}

TEST_F(DefaultModels, WeightedMapRestrainsJointThreeOnTheLine) {
  const Eigen::Vector3d a(0.3, 0.7, 0.05), b(-0.2, 0.6, 0.28);
  const double speed = 0.02, duration = (b - a).norm() / speed;
  auto line = [&](double t) { return Eigen::Vector3d(a + (b - a) * std::clamp(t / duration, 0.0, 1.0)); };
  double travel[2], rms_mm[2];
  const double weights[2] = {1, 100};
  for (int k = 0; k < 2; ++k) {
    const KsomModel m = train(weights[k]);
    const KsomServoMap map(m, r.settings.servo_sigma);
    int winner = -1;
    const ServoRun run = run_servo(r.forward, map_joints(m, map, r.forward, a), line,
                                   ksom_velocity(map, r.settings.kp, true, &winner), 0.1, int(duration / 0.1) + 50);
    travel[k] = run.travel[2];
    double sum = 0;
    for (double e : run.error_mm) sum += e * e;
    rms_mm[k] = std::sqrt(sum / run.error_mm.size());
    EXPECT_LT(run.error_px.back(), 0.5) << "W3 = " << weights[k];
  }
  EXPECT_LT(travel[1], 0.5 * travel[0]) << "joint-3 travel: minimum norm " << travel[0] << " rad, weighted "
                                         << travel[1] << " rad";
  EXPECT_LT(rms_mm[0], 10.0);
  EXPECT_LT(rms_mm[1], 10.0);
}

// Issue 14, closed loop with the configured ksom law (continuous map, pull,
// integral) on the rig's trained weighted map: from home, through the rig's
// measurement path (30 Hz, 40 ms late, 0.03 px), the paper's line with
// feed-forward. Modest bounds; the study's numbers are in bench/RESULTS.md.
// The law of issue 14: the config's ksom.servo with the continuous map and the
// null-space pull (K_n = 3 s⁻¹) switched on (both off by default, see config/controller.yaml).
TEST_F(DefaultModels, KsomPullLawTracksTheLineFromHome) {
  const KsomModel m = train(100);
  const Eigen::Vector3d a(0.3, 0.7, 0.05), b(-0.2, 0.6, 0.28);
  const double T = (b - a).norm() / 0.02, dt = 1.0 / 30;
  auto line = [&](double t) { return Eigen::Vector3d(a + (b - a) * std::clamp(t / T, 0.0, 1.0)); };
  const PlantOptions plant{0.04, 0.03, 7};
  double rms[2];
  for (int k = 0; k < 2; ++k) {
    KsomServoOptions o = k == 0 ? r.settings.servo : KsomServoOptions{};
    if (k == 0) o.continuous = true, o.null_gain = 3.0;
    const KsomServoMap map(m, r.settings.servo_sigma, o.null_rank);
    int winner = -1;
    Vec4 integral = Vec4::Zero();
    auto law = [&](bool ff) {
      return [&, ff](const Vec6& q, const Vec4& uc, const Vec4& ut, const Vec4& ud) {
        const KsomLawOutput out = ksom_law(map, o, uc, ut, ff ? ud : Vec4::Zero(), r.settings.kp, winner, &q, &integral, dt);
        winner = out.winner;
        return out.qdot;
      };
    };
    const ServoRun approach = run_servo(r.forward, r.rig.powercube7.home.head<6>(), [&](double) { return a; },
                                        law(false), dt, 300, plant);
    const ServoRun run = run_servo(r.forward, approach.q_final, line, law(true), dt, int(T / dt), plant);
    double sum = 0;
    const size_t first = run.error_mm.size() / 10;
    for (size_t i = first; i < run.error_mm.size(); ++i) sum += run.error_mm[i] * run.error_mm[i];
    rms[k] = std::sqrt(sum / double(run.error_mm.size() - first));
  }
  EXPECT_LT(rms[0], 1.0) << "pull law, line r.m.s. mm";
  EXPECT_LT(rms[0], 0.5 * rms[1]) << "pull law " << rms[0] << " mm vs paper-literal " << rms[1] << " mm";
}

}  // namespace
}  // namespace ctrl
