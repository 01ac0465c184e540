// Issue 14: the continuous map, the map's own null-space projector and the
// null-space pull. The model (LJ) appears only in these tests, never in the law.
#include <gtest/gtest.h>

#include "controller/analysis.hpp"
#include "controller/joint_history.hpp"
#include "controller/laws.hpp"
#include "controller/prng.hpp"

namespace ctrl {
namespace {

// A lattice with jittered, topology-preserving centres and random A (as a
// badly trained map would be): the worst case for the jump at a winner change.
KsomModel jittered_model(std::uint64_t seed) {
  KsomModel m;
  m.lattice = {7, 7, 7};
  Prng prng(seed);
  for (int idx = 0; idx < m.size(); ++idx) {
    const auto c = m.lattice.coords(idx);
    Vec4 w(20 + 40 * c[0], 20 + 30 * c[1], 40 * c[0] + 10 * c[2], 25 * c[2]);
    for (int i = 0; i < 4; ++i) w[i] += 5 * prng.normal();
    m.w.push_back(w);
    Vec6 th;
    for (int i = 0; i < 6; ++i) th[i] = 0.1 * prng.normal();
    m.theta.push_back(th);
    Mat64 a;
    for (int i = 0; i < 24; ++i) a.data()[i] = 3e-3 * prng.normal();
    m.A.push_back(a);
  }
  return m;
}

// The ideal map of the rig's model on a 5×5×5 lattice over Table 2: θ_γ by
// inverse kinematics, w_γ = f(θ_γ), A_γ = (LJ(θ_γ) W^{-1/2})⁺ (scaled).
struct IdealMap {
  rig::Rig rig = rig::load_rig("powercube7");
  StereoForwardMap fwd{rig.powercube7, rig.cameras};
  KsomModel model;
  explicit IdealMap(double w3) {
    model.lattice = {5, 5, 5};
    model.weights[2] = w3;
    const Vec6 wis = model.w_inv_sqrt();
    const Eigen::Vector3d lo = rig.workspace.min, hi = rig.workspace.max;
    Vec6 seed = rig.powercube7.home.head<6>();
    for (int idx = 0; idx < model.size(); ++idx) {
      const auto c = model.lattice.coords(idx);
      Eigen::Vector3d p;
      for (int i = 0; i < 3; ++i) p[i] = lo[i] + (hi[i] - lo[i]) * (0.1 + 0.8 * c[i] / 4.0);
      const Vec6 q = joints_for_point(fwd, p, seed);
      model.theta.push_back(q);
      model.w.push_back(fwd(q));
      // Scaled A: W^{1/2} · W^{-1/2}(LJ W^{-1/2})⁺.
      model.A.push_back(wis.cwiseInverse().asDiagonal() * weighted_pseudo_inverse(fwd.image_jacobian(q), wis));
    }
  }
};

double rel(const Mat64& a, const Mat64& b) { return (a - b).norm() / b.norm(); }

// The ksom law (with the pull, on the current joints) as run_servo's VelocityLaw; the
// winner the next search starts from is carried from step to step.
VelocityLaw servo_law(const KsomServoMap& map, const KsomServoOptions& o, double kp) {
  return [&map, o, kp, winner = -1](const Vec6& q, const Vec4& uc, const Vec4& ut, const Vec4& ud) mutable {
    const KsomLawOutput out = ksom_law(map, o, uc, ut, ud, kp, winner, &q);
    winner = out.winner;
    return out.qdot;
  };
}

TEST(KsomServoMap, NearestNodesAreExactFromAnyStart) {
  const KsomModel m = jittered_model(3);
  const KsomServoMap map(m, 0.5);
  Prng prng(4);
  std::vector<std::pair<double, int>> warm, brute;
  for (int n = 0; n < 500; ++n) {
    Vec4 u(prng.uniform(0, 260), prng.uniform(0, 200), prng.uniform(0, 300), prng.uniform(0, 150));
    const int start = static_cast<int>(prng.uniform(0, m.size()));
    map.nearest(u, start, 16, warm);
    map.nearest(u, -1, 16, brute);
    ASSERT_EQ(warm.size(), 17u);
    for (size_t i = 0; i < warm.size(); ++i) EXPECT_DOUBLE_EQ(warm[i].first, brute[i].first);
    EXPECT_EQ(warm[0].second, nearest_node(m.w, u));
  }
}

// The continuous blend reads the same nodes and weights whether its search is
// warm-started (the servo) or brute force (no previous winner).
TEST(KsomServoMap, ContinuousBlendIsTheSameFromAnyStart) {
  const KsomModel m = jittered_model(3);
  const KsomServoMap map(m, 0.5);
  KsomServoOptions cont;
  cont.continuous = true;
  cont.neighbours = 8;
  cont.null_gain = 1;
  Prng prng(6);
  KsomBlend warm, brute;
  for (int n = 0; n < 300; ++n) {
    Vec4 u(prng.uniform(0, 260), prng.uniform(0, 200), prng.uniform(0, 300), prng.uniform(0, 150));
    const int start = static_cast<int>(prng.uniform(0, m.size()));
    map.blend(u, start, cont, warm);
    map.blend(u, -1, cont, brute);
    ASSERT_EQ(warm.winner, brute.winner);
    ASSERT_EQ(warm.nodes, brute.nodes);
    EXPECT_LT((warm.A - brute.A).norm(), 1e-12 * brute.A.norm());
    EXPECT_LT((warm.theta_map - brute.theta_map).norm(), 1e-12 * (1 + brute.theta_map.norm()));
  }
}

// Across every winner change on random segments, a 0.01 px step changes the
// continuous Ā by less than 0.5 % (stated bound; the map's spacing is ~40 px),
// while the paper-literal Ā jumps by more than 10 % at most of them.
TEST(KsomServoMap, ContinuousMapChangesLittleAcrossAWinnerChange) {
  const KsomModel m = jittered_model(5);
  const KsomServoMap map(m, 0.5);
  KsomServoOptions cont;
  cont.continuous = true;
  const KsomServoOptions literal;
  Prng prng(6);
  int changes = 0, literal_jumps = 0;
  double worst = 0;
  KsomBlend a, b, la, lb;
  for (int seg = 0; seg < 40; ++seg) {
    Vec4 u(prng.uniform(60, 200), prng.uniform(50, 150), prng.uniform(80, 250), prng.uniform(30, 120));
    Vec4 dir;
    for (int i = 0; i < 4; ++i) dir[i] = prng.normal();
    dir *= 0.01 / dir.norm();
    int prev = -1;
    map.blend(u, prev, cont, a);
    for (int k = 0; k < 3000; ++k) {
      const Vec4 v = u + dir;
      map.blend(v, a.winner, cont, b);
      if (b.winner != a.winner) {
        ++changes;
        worst = std::max(worst, rel(b.A, a.A));
        map.blend(u, -1, literal, la);
        map.blend(v, -1, literal, lb);
        literal_jumps += rel(lb.A, la.A) > 0.1;
      }
      u = v;
      a = b;
    }
  }
  ASSERT_GT(changes, 20);
  EXPECT_LT(worst, 5e-3);
  EXPECT_GT(literal_jumps, changes / 2);
}

// The map's own projector: at a node of the ideal map, LJ·N = 0 (to rounding);
// between nodes, blended, ‖LJ N‖ stays small against ‖LJ‖ — so the pull
// changes the features by O(step²) + O(map error), not O(step).
TEST(KsomServoMap, NullSpaceTermLeavesTheTaskErrorUnchangedToFirstOrder) {
  for (double w3 : {1.0, 100.0}) {
    IdealMap ideal(w3);
    const KsomServoMap map(ideal.model, 0.05);  // σ 0.05: Ā_γ is the node's own A
    for (int idx = 0; idx < ideal.model.size(); ++idx) {
      const Mat46 lj = ideal.fwd.image_jacobian(ideal.model.theta[idx]);
      EXPECT_LT((lj * map.null_projector(idx)).norm(), 1e-9 * lj.norm()) << "node " << idx;
    }
    KsomServoOptions o;
    o.continuous = true;
    o.null_gain = 1;
    Prng prng(7);
    double worst = 0;
    for (int n = 0; n < 200; ++n) {
      const int i = static_cast<int>(prng.uniform(0, ideal.model.size()));
      const int j = ideal.model.lattice.index(std::min(4, ideal.model.lattice.coords(i)[0] + 1),
                                              ideal.model.lattice.coords(i)[1], ideal.model.lattice.coords(i)[2]);
      const Vec4 u = ideal.model.w[i] + prng.uniform() * (ideal.model.w[j] - ideal.model.w[i]);
      KsomBlend b;
      map.blend(u, -1, o, b, true);
      const Mat46 lj = ideal.fwd.image_jacobian(b.theta_map);
      worst = std::max(worst, (lj * b.N).norm() / (lj.norm() * b.N.norm()));
      // First order: a small pull step moves the features by far less than a
      // step of the same length in the worst direction would (‖LJ‖ |N d|).
      Vec6 d;
      for (int k = 0; k < 6; ++k) d[k] = prng.normal();
      d *= 1e-4 / d.norm();
      const Vec6 step = b.null_step(d, o.null_corrections);
      EXPECT_LT((step - b.N * b.N * d).norm(), 1e-9 * d.norm());  // one correction: N² d
      const Vec4 moved = ideal.fwd(b.theta_map + step) - ideal.fwd(b.theta_map);
      EXPECT_LT(moved.norm(), 0.1 * lj.norm() * step.norm() + 1e-9) << "W3 " << w3;
    }
    std::printf("W3 %g: worst |LJ N| / (|LJ| |N|) between nodes %.4f\n", w3, worst);
    EXPECT_LT(worst, 0.1) << "W3 " << w3;
  }
}

TEST(KsomLaw, DefaultOptionsAreThePaperLaw) {
  const KsomModel m = jittered_model(8);
  const KsomServoMap map(m, 0.5);
  Prng prng(9);
  const Vec6 q = Vec6::Constant(0.3);
  for (int n = 0; n < 50; ++n) {
    const Vec4 uc(prng.uniform(20, 260), prng.uniform(20, 200), prng.uniform(0, 300), prng.uniform(0, 150));
    const Vec4 ut = uc + Vec4(1, -2, 0.5, 3);
    const KsomLawOutput a = ksom_law(map, uc, ut, Vec4::Zero(), 2.0, -1);
    const KsomLawOutput b = ksom_law(map, KsomServoOptions{}, uc, ut, Vec4::Zero(), 2.0, -1, &q);
    EXPECT_EQ(a.winner, b.winner);
    EXPECT_EQ(a.qdot, b.qdot);
  }
}

// Closed loop (kinematic plant with the rig's 40 ms, 30 Hz, 0.03 px): the
// continuous map with the pull tracks a line with the ideal 5×5×5 map from
// the home pose within a modest bound and keeps the arm near θ_map.
TEST(KsomLaw, ContinuousMapWithPullTracksALineFromHome) {
  IdealMap ideal(1.0);
  const KsomServoMap map(ideal.model, 0.05);
  KsomServoOptions o;
  o.continuous = true;
  o.null_gain = 3;
  const Eigen::Vector3d a(0.2, 0.6, 0.05), b(-0.15, 0.55, 0.25);
  const double T = (b - a).norm() / 0.02, dt = 1.0 / 30;
  const VelocityLaw law = servo_law(map, o, 3.0);
  const PlantOptions plant{0.04, 0.03, 1};
  const ServoRun approach = run_servo(ideal.fwd, ideal.rig.powercube7.home.head<6>(), [&](double) { return a; }, law,
                                      dt, 300, plant);
  EXPECT_LT(approach.error_px.back(), 0.2);
  const ServoRun line = run_servo(ideal.fwd, approach.q_final,
                                  [&](double t) { return Eigen::Vector3d(a + (b - a) * std::clamp(t / T, 0.0, 1.0)); },
                                  law, dt, static_cast<int>(T / dt), plant);
  double sum = 0;
  const size_t first = line.error_mm.size() / 10;
  for (size_t i = first; i < line.error_mm.size(); ++i) sum += line.error_mm[i] * line.error_mm[i];
  EXPECT_LT(std::sqrt(sum / double(line.error_mm.size() - first)), 3.0);
  const auto rows = diagnose(ideal.fwd, map, o, line);
  EXPECT_LT(rows.back().drift_rad, 0.2);
}

// The delay compensation predicts the tip features to the joints' time with
// the map's own Ḡ: on an ideal map the command from the late image with the
// joints of both times is the command from the features at the current joints,
// to first order in the motion since the image.
TEST(KsomLaw, DelayCompensationPredictsTheTipToTheJointsTime) {
  for (double w3 : {1.0, 100.0}) {
    IdealMap ideal(w3);
    const KsomServoMap map(ideal.model, 0.05);
    KsomServoOptions o;
    o.delay_compensation = true;
    Prng prng(11);
    for (int n = 0; n < 50; ++n) {
      const int idx = static_cast<int>(prng.uniform(0, ideal.model.size()));
      const Vec6 q_image = ideal.model.theta[idx];
      Vec6 dq;
      for (int k = 0; k < 6; ++k) dq[k] = prng.normal();
      const Vec6 q = q_image + 2e-3 * dq / dq.norm();      // ≈ 40 ms at 0.05 rad/s
      const Vec4 u_image = ideal.fwd(q_image), u_now = ideal.fwd(q);
      const Vec4 ut = u_image + Vec4(3, -2, 1, 2), udot(4, 1, -2, 0.5);
      const double age = 0.04;
      const Vec4 ut_now = ut + udot * age;
      // The same winner for all three (the blend at u_image): only the error differs.
      const int w = map.winner(u_image, -1);
      const Mat64& a = map.inverse_jacobian(w);
      const Vec6 exact = a * (udot + 5.0 * (ut_now - u_now));
      const Vec6 late = a * (udot + 5.0 * (ut - u_image));
      const Vec6 compensated = ksom_law(map, o, u_image, ut, udot, 5.0, w, &q, nullptr, 0, &q_image, age).qdot;
      EXPECT_LT((compensated - exact).norm(), 0.05 * (late - exact).norm()) << "W3 " << w3 << " node " << idx;
      // Without the joints of the image there is nothing to predict from: the late error as it is.
      EXPECT_EQ(ksom_law(map, o, u_image, ut, udot, 5.0, w, &q).qdot, late);
    }
  }
}

// The point of the prediction: a gain that the 40 ms, 30 Hz feature loop
// cannot hold uncompensated converges with it (ideal map, kinematic plant).
// Measured on this plant: uncompensated the last second's worst error is
// 1e-4 px at kp 20, 17 px at 28, 58 px at 35; compensated ≤ 2e-13 px up to
// 45. kp 30 sits between, with margin on both sides.
TEST(KsomLaw, DelayCompensationHoldsAGainTheLateLoopCannot) {
  IdealMap ideal(1.0);
  const KsomServoMap map(ideal.model, 0.05);
  const Eigen::Vector3d goal(0.1, 0.6, 0.15);
  const double dt = 1.0 / 30, delay = 0.04, kp = 30;
  auto final_error = [&](bool compensate) {
    KsomServoOptions o;
    o.delay_compensation = compensate;
    JointHistory history;
    std::int64_t now_us = 0;
    int winner = -1;
    auto law = [&](const Vec6& q, const Vec4& uc, const Vec4& ut, const Vec4& ud) {
      history.add(now_us, q);
      const auto q_image = history.at(now_us - static_cast<std::int64_t>(delay * 1e6));
      now_us += static_cast<std::int64_t>(dt * 1e6);
      const KsomLawOutput out =
          ksom_law(map, o, uc, ut, ud, kp, winner, &q, nullptr, 0, q_image ? &*q_image : nullptr, delay);
      winner = out.winner;
      return out.qdot;
    };
    const Vec6 start = joints_for_point(ideal.fwd, Eigen::Vector3d(0.0, 0.55, 0.1), ideal.rig.powercube7.home.head<6>());
    const ServoRun run = run_servo(ideal.fwd, start, [&](double) { return goal; }, law, dt, 150, PlantOptions{delay, 0, 1});
    double worst_tail = 0;
    for (size_t i = run.error_px.size() - 30; i < run.error_px.size(); ++i) worst_tail = std::max(worst_tail, run.error_px[i]);
    return worst_tail;
  };
  const double late = final_error(false), compensated = final_error(true);
  std::printf("kp %g: last second's worst error %.3g px late, %.3g px compensated\n", kp, late, compensated);
  EXPECT_GT(late, 1.0);
  EXPECT_LT(compensated, 0.05);
}

// The still-target equilibrium: with a map whose inverse is off (each Ā_γ 30 % wrong, as
// a poorly trained seed's), the map's projector is not the arm's null space, so the pull
// towards θ_map leaks a task velocity ∝ K_n. Gated by |kp ê| (full from 0.33 px on) it
// holds the P law off a still target; fading with |ê| it cannot (pull_full_error_px).
TEST(KsomLaw, PullFadingWithTheErrorLetsAStillTargetBeReached) {
  IdealMap ideal(1.0);
  Prng prng(5);
  for (Mat64& a : ideal.model.A) {
    Mat64 noise;
    for (int i = 0; i < 24; ++i) noise.data()[i] = prng.normal();
    a += 0.3 * a.norm() / noise.norm() * noise;
  }
  // The coarse move elsewhere than the target's configuration: the pull has work to do.
  for (Vec6& th : ideal.model.theta) th += Vec6(0.15, -0.1, 0.2, 0.1, -0.15, 0.1);
  const KsomServoMap map(ideal.model, 0.05);
  const Eigen::Vector3d goal(0.05, 0.6, 0.15);
  const Vec6 start = joints_for_point(ideal.fwd, Eigen::Vector3d(-0.05, 0.55, 0.1), ideal.rig.powercube7.home.head<6>());
  auto final_error = [&](double pull_full_error_px) {
    KsomServoOptions o;
    o.continuous = true;
    o.neighbours = 8;
    o.null_gain = 3;
    o.null_corrections = 2;
    o.motion_gate_px_s = 2;
    o.pull_full_error_px = pull_full_error_px;
    const VelocityLaw law = servo_law(map, o, 6.0);
    const ServoRun run = run_servo(ideal.fwd, start, [&](double) { return goal; }, law, 1.0 / 30, 600, PlantOptions{});
    return run.error_px.back();
  };
  const double gated = final_error(0), fading = final_error(3);
  std::printf("still target after 20 s: %.4f px gated by |kp e|, %.4f px fading with |e|\n", gated, fading);
  EXPECT_GT(gated, 0.5);   // measured 1.61 px
  EXPECT_LT(fading, 0.01);  // measured 4e-13 px
}

// The coarse approach: far from the target the command is the joint move to the map's
// coarse move for the target, kp (θ_map(u_t) − θ); near it the visual law untouched.
// The continuous map with the pull, and the coarse approach from `coarse_px` on (0: off).
KsomServoOptions pull_options(double coarse_px) {
  KsomServoOptions o;
  o.continuous = true;
  o.null_gain = 3;
  o.coarse_approach_px = coarse_px;
  return o;
}

TEST(KsomLaw, CoarseApproachFarFromTheTargetIsTheMapsCoarseMove) {
  IdealMap ideal(1.0);
  const KsomServoMap map(ideal.model, 0.05);
  const KsomServoOptions visual = pull_options(0), coarse = pull_options(80);
  const Vec6 q = ideal.model.theta[12];
  const Vec4 uc = ideal.fwd(q);
  Prng prng(3);
  for (double distance : {10.0, 39.0, 60.0, 80.0, 200.0}) {
    Vec4 dir;
    for (int i = 0; i < 4; ++i) dir[i] = prng.normal();
    const Vec4 ut = uc + distance * dir / dir.norm();
    const Vec6 law = ksom_law(map, visual, uc, ut, Vec4::Zero(), 6.0, -1, &q).qdot;
    const Vec6 got = ksom_law(map, coarse, uc, ut, Vec4::Zero(), 6.0, -1, &q).qdot;
    KsomBlend at_target;
    map.blend(ut, -1, visual, at_target);
    const Vec6 move = 6.0 * (at_target.theta_map - q);
    const double c = std::clamp(2 * distance / 80 - 1, 0.0, 1.0);
    EXPECT_LT((got - ((1 - c) * law + c * move)).norm(), 1e-12 * (1 + move.norm())) << distance << " px";
    if (distance < 40) {
      EXPECT_EQ(got, law);
    }
  }
}

// The coarse move alone is the blend's θ_map, on the continuous map and at the winner alone.
TEST(KsomServoMap, CoarseMoveIsTheBlendsThetaMap) {
  IdealMap ideal(1.0);
  const KsomServoMap map(ideal.model, 0.05);
  Prng prng(7);
  for (const bool continuous : {true, false}) {
    KsomServoOptions o = pull_options(0);
    o.continuous = continuous;
    for (int trial = 0; trial < 20; ++trial) {
      Vec4 u = ideal.model.w[static_cast<size_t>(trial * 17 % ideal.model.size())];
      for (int i = 0; i < 4; ++i) u[i] += 20 * prng.normal();
      KsomBlend b;
      map.blend(u, -1, o, b, true);
      int winner = -1;
      const Vec6 theta = map.coarse_move(u, trial * 5, o, winner);
      EXPECT_EQ(winner, b.winner);
      EXPECT_LT((theta - b.theta_map).norm(), 1e-12 * (1 + b.theta_map.norm()));
    }
  }
}

// The coarse approach's search at u_t, warm-started from the last step's target node (or from any
// node), finds what a search from scratch finds: the law's output does not depend on the start.
TEST(KsomLaw, CoarseApproachTargetSearchIsExactFromAnyStart) {
  IdealMap ideal(1.0);
  const KsomServoMap map(ideal.model, 0.05);
  const KsomServoOptions o = pull_options(80);
  const Vec6 q = ideal.model.theta[12];
  const Vec4 uc = ideal.fwd(q);
  Prng prng(5);
  for (int trial = 0; trial < 20; ++trial) {
    Vec4 dir;
    for (int i = 0; i < 4; ++i) dir[i] = prng.normal();
    const Vec4 ut = uc + 150 * dir / dir.norm();
    const KsomLawOutput cold = ksom_law(map, o, uc, ut, Vec4::Zero(), 6.0, -1, &q);
    EXPECT_EQ(cold.target_winner, map.winner(ut, -1));
    for (int start : {0, 100, map.model().size() - 1, cold.target_winner}) {
      const KsomLawOutput warm = ksom_law(map, o, uc, ut, Vec4::Zero(), 6.0, -1, &q, nullptr, 0, nullptr, 0, start);
      EXPECT_EQ(warm.target_winner, cold.target_winner);
      EXPECT_EQ(warm.qdot, cold.qdot);
    }
  }
  // Near the target the coarse move is off: no search at u_t.
  EXPECT_EQ(ksom_law(map, o, uc, uc, Vec4::Zero(), 6.0, -1, &q).target_winner, -1);
}

// From home to a far target (145 px; the coarse move alone above 80 px) on the ideal map:
// the hand-over from the coarse move to the visual law does not stall. Measured: 0.0014 px
// after 10 s, the same as the visual law alone on this map (where the two differ is a map
// whose Ā is poor far from the target: bench/RESULTS.md).
TEST(KsomLaw, CoarseApproachHandsOverToTheVisualLaw) {
  IdealMap ideal(1.0);
  const KsomServoMap map(ideal.model, 0.05);
  const KsomServoOptions o = pull_options(80);
  const VelocityLaw law = servo_law(map, o, 6.0);
  const Eigen::Vector3d goal(-0.25, 0.6, 0.0);
  const Vec6 home = ideal.rig.powercube7.home.head<6>();
  const ServoRun run = run_servo(ideal.fwd, home, [&](double) { return goal; }, law, 1.0 / 30, 300, PlantOptions{});
  EXPECT_GT(run.error_px.front(), o.coarse_approach_px);
  EXPECT_LT(run.error_px.back(), 0.01);
}

}  // namespace
}  // namespace ctrl
