// Issue 14: on-line refinement of the servo map (KsomServoMap::refine,
// KsomLaw with learning on, the refined model file). The plant here is a
// synthetic linear one, u = J θ with J of rank 3 (as LJ is): the exact answer
// is known and appears only in these tests.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "controller/arm_laws.hpp"
#include "controller/joint_history.hpp"
#include "controller/model_file.hpp"
#include "controller/prng.hpp"

namespace ctrl {
namespace {

using Mat46 = Eigen::Matrix<double, 4, 6>;

struct LinearPlant {
  Mat46 J;
  Mat64 J_pinv;
  Eigen::Matrix4d P;   // projector onto the image motions the arm can make (range of J)
  LinearPlant() {
    Prng prng(21);
    Eigen::Matrix<double, 4, 3> c;
    Eigen::Matrix<double, 3, 6> b;
    for (int i = 0; i < 12; ++i) c.data()[i] = prng.normal();
    for (int i = 0; i < 18; ++i) b.data()[i] = 100 * prng.normal();   // ~100 px/rad
    J = c * b;
    J_pinv = J.completeOrthogonalDecomposition().pseudoInverse();
    P = J * J_pinv;
  }
  // ‖J Ā P − P‖ / ‖P‖: how far Ā is from an inverse on the reachable image motions.
  double inverse_error(const Mat64& a) const { return (J * a * P - P).norm() / P.norm(); }
};

// A 5×5×5 map of that plant whose every node holds the same wrong inverse
// J⁺ K (K with positive eigenvalues, far from I): a map to be refined.
KsomModel wrong_map(const LinearPlant& plant, const Eigen::Matrix4d& k) {
  KsomModel m;
  m.lattice = {5, 5, 5};
  for (int idx = 0; idx < m.size(); ++idx) {
    const auto c = m.lattice.coords(idx);
    Vec6 th;
    th << 0.1 * c[0], 0.1 * c[1], 0.1 * c[2], 0, 0, 0;
    m.theta.push_back(th);
    m.w.push_back(plant.J * th);
    m.A.push_back(plant.J_pinv * k);
  }
  return m;
}

Eigen::Matrix4d skewed_gain() {
  Eigen::Matrix4d k = 0.6 * Eigen::Matrix4d::Identity();
  k(0, 1) = 0.25;
  k(1, 0) = -0.25;
  k(2, 3) = 0.2;
  return k;
}

Vec4 random_motion(Prng& prng, double px) {
  Vec4 v;
  for (int i = 0; i < 4; ++i) v[i] = prng.normal();
  return px * v.normalized();
}

// Real parts of the three largest-modulus eigenvalues of J Ā (the task ones; J Ā has rank 3).
std::vector<double> task_eigenvalues(const LinearPlant& plant, const Mat64& a) {
  const Eigen::Vector4cd ev = Eigen::EigenSolver<Eigen::Matrix4d>(plant.J * a, false).eigenvalues();
  std::vector<std::complex<double>> v(ev.data(), ev.data() + 4);
  std::sort(v.begin(), v.end(), [](auto x, auto y) { return std::abs(x) > std::abs(y); });
  return {v[0].real(), v[1].real(), v[2].real()};
}

// Measured pairs as the servo makes them: Δθ = Ā v plus self-motion (the pull's
// N step, correlated with v so that it cannot average out), Δu = J Δθ.
struct Pair {
  Vec4 du;
  Vec6 dtheta;
};
Pair servo_pair(const LinearPlant& plant, const KsomServoMap& map, const KsomServoOptions& o, const Vec4& u,
                Prng& prng, double flip = 1) {
  KsomBlend b;
  map.blend(u, -1, o, b, true);
  const Vec4 v = plant.P * random_motion(prng, 5);
  Vec6 self = Vec6::Zero();
  self[0] = 0.02 * v[0];
  self[5] = -0.02 * v[1];
  const Vec6 dtheta = b.A * v + b.N * self;
  return {flip * plant.J * dtheta, dtheta};
}

KsomServoOptions servo_options(bool continuous) {
  KsomServoOptions o;
  o.continuous = continuous;
  o.neighbours = 8;
  o.null_rank = 3;
  o.null_corrections = 2;   // config/controller.yaml's
  return o;
}

// Stated bound: 1 % (the issue's), from a 40 %-wrong, skewed inverse in 300
// updates of η = 0.25 at one place in the map. Measured: 1e-11 with the winner
// alone; 0.09 % with the continuous blend (its projector's leak, after the
// config's two corrections, sets that floor; 0.9 % with one).
TEST(KsomRefine, ConvergesToTheInverseOfASyntheticLinearPlant) {
  const LinearPlant plant;
  for (bool continuous : {false, true}) {
    const KsomModel m = wrong_map(plant, skewed_gain());
    KsomServoMap map(m, 0.5);
    const KsomServoOptions o = servo_options(continuous);
    const Vec4 u = m.w[m.lattice.index(2, 2, 2)] + Vec4(1.5, -0.7, 0.3, 0.9);
    KsomBlend b;
    map.blend(u, -1, o, b);
    const double before = plant.inverse_error(b.A);
    ASSERT_GT(before, 0.3);
    Prng prng(5);
    int accepted = 0, refused = 0;
    for (int n = 0; n < 300; ++n) {
      const Pair p = servo_pair(plant, map, o, u, prng);
      const RefineOutcome r = map.refine(u, -1, o, p.du, p.dtheta, KsomRefineSettings{});
      accepted += r == RefineOutcome::accepted;
      refused += r == RefineOutcome::not_positive;
    }
    map.blend(u, -1, o, b, true);
    EXPECT_GT(accepted, 250) << "continuous " << continuous;   // the rest: |Δu| < 2 px
    EXPECT_EQ(refused, 0) << "continuous " << continuous;
    EXPECT_LT(plant.inverse_error(b.A), 0.01) << "continuous " << continuous << ", before " << before;
    // The self-motion in Δθ was not learnt: Ā still maps into the row space of J (no null-space part).
    const Mat66 null_j = Mat66::Identity() - plant.J_pinv * plant.J;
    EXPECT_LT((null_j * b.A).norm() / b.A.norm(), 1e-6) << "continuous " << continuous;
  }
}

TEST(KsomRefine, IgnoresMotionsBelowTheThreshold) {
  const LinearPlant plant;
  const KsomModel m = wrong_map(plant, skewed_gain());
  KsomServoMap map(m, 0.5);
  const KsomServoOptions o = servo_options(true);
  const Vec4 u = m.w[62];
  KsomBlend before, after;
  map.blend(u, -1, o, before);
  const Vec6 dtheta = before.A * Vec4(1, 0, 0, 0);
  KsomRefineSettings deaf;
  deaf.min_du_px = 1e3;
  EXPECT_EQ(map.refine(u, -1, o, plant.J * dtheta, dtheta, deaf), RefineOutcome::too_small);
  map.blend(u, -1, o, after);
  EXPECT_EQ(before.A, after.A);
}

// Pairs whose image motion is reversed (features swapped, a wrong camera
// order: a plant the map's sign is wrong for) never flip a task eigenvalue of
// the true J Ā; one large update that would flip it is refused outright and
// leaves the map as it was.
TEST(KsomRefine, NeverFlipsTheSignOfATaskEigenvalue) {
  const LinearPlant plant;
  const KsomModel m = wrong_map(plant, Eigen::Matrix4d::Identity());
  KsomServoMap map(m, 0.5);
  const KsomServoOptions o = servo_options(true);
  const Vec4 u = m.w[62] + Vec4(0.5, 0.5, -0.5, 0.2);
  Prng prng(9);
  KsomBlend b;
  for (int n = 0; n < 500; ++n) {
    const Pair p = servo_pair(plant, map, o, u, prng, -1);
    map.refine(u, -1, o, p.du, p.dtheta, KsomRefineSettings{});
    map.blend(u, -1, o, b);
    for (double re : task_eigenvalues(plant, b.A)) ASSERT_GT(re, 0) << "update " << n;
  }

  KsomServoMap fresh(m, 0.5);
  KsomBlend ideal, kept;
  fresh.blend(u, -1, o, ideal);
  const Vec4 v = plant.P * Vec4(4, -3, 2, 1);
  const Vec6 dtheta = ideal.A * v;
  KsomRefineSettings bold;
  bold.rate = 0.9;
  bold.max_change = 10;
  EXPECT_EQ(fresh.refine(u, -1, o, -plant.J * dtheta, dtheta, bold), RefineOutcome::not_positive);
  fresh.blend(u, -1, o, kept);
  EXPECT_EQ(ideal.A, kept.A);
}

// max_change bounds every node's step, whatever the pair.
TEST(KsomRefine, EachUpdateIsBounded) {
  const LinearPlant plant;
  const KsomModel m = wrong_map(plant, skewed_gain());
  KsomServoMap map(m, 0.5);
  const KsomServoOptions o = servo_options(false);
  const int node = 62;
  const Mat64 before = map.inverse_jacobian(node);
  Vec4 du = plant.P * Vec4(30, 10, -20, 5);
  du *= 0.5 * map.node_spacing() / du.norm();                // within one node spacing: learnt
  KsomRefineSettings small_steps;
  small_steps.max_change = 0.1;
  ASSERT_EQ(map.refine(m.w[node], node, o, du, 50 * plant.J_pinv * du, small_steps), RefineOutcome::accepted);
  EXPECT_LE((map.inverse_jacobian(node) - before).norm(), 0.1 * before.norm() * (1 + 1e-12));
  EXPECT_GT((map.inverse_jacobian(node) - before).norm(), 0.09 * before.norm());
}

// Pairs longer than a node spacing, or far from every node (the approach from
// outside the map), are not learnt, and leave the map as it was.
TEST(KsomRefine, LearnsOnlyInsideTheMap) {
  const LinearPlant plant;
  const KsomModel m = wrong_map(plant, skewed_gain());
  KsomServoMap map(m, 0.5);
  const KsomServoOptions o = servo_options(true);
  const int node = 62;
  const Mat64 before = map.inverse_jacobian(node);
  const Vec4 along = (plant.P * Vec4(3, 1, -2, 1)).normalized();
  const Vec4 long_du = 1.5 * map.node_spacing() * along;
  EXPECT_EQ(map.refine(m.w[node], node, o, long_du, plant.J_pinv * long_du, KsomRefineSettings{}),
            RefineOutcome::outside);
  const Vec4 far = m.w[node] + 50 * map.node_spacing() * along;
  const Vec4 du = 0.5 * map.node_spacing() * along;
  EXPECT_EQ(map.refine(far, node, o, du, 2 * plant.J_pinv * du, KsomRefineSettings{}), RefineOutcome::outside);
  EXPECT_EQ(map.inverse_jacobian(node), before);
}

// The refined model is written to a file of its own, loads with its refined
// map, is refused for another rig, and for another servo_sigma.
TEST(KsomRefine, TheRefinedModelLoadsAndIsRefusedForAnotherRig) {
  const LinearPlant plant;
  const KsomModel m = wrong_map(plant, skewed_gain());
  KsomServoMap map(m, 0.5);
  const KsomServoOptions o = servo_options(true);
  Prng prng(3);
  for (int n = 0; n < 50; ++n) {
    const Vec4 u = m.w[static_cast<int>(prng.uniform(0, m.size()))];
    const Pair p = servo_pair(plant, map, o, u, prng);
    map.refine(u, -1, o, p.du, p.dtheta, KsomRefineSettings{});
  }
  const auto path = std::filesystem::temp_directory_path() / "ksom_refined_test.ksom";
  ModelMetadata meta;
  meta.rig = "powercube7";
  meta.config_hash = "0123456789abcdef";
  meta.cameras = "configured";
  save_model(path.string(), map.refined_model(), meta);

  const KsomModel loaded = load_model_for(path.string(), "powercube7", "0123456789abcdef");
  ASSERT_EQ(loaded.servo_refined.size(), static_cast<size_t>(m.size()));
  const KsomServoMap reloaded(loaded, 0.5);
  for (int idx = 0; idx < m.size(); ++idx) {
    EXPECT_EQ(reloaded.inverse_jacobian(idx), map.inverse_jacobian(idx));
    EXPECT_EQ(reloaded.map_pseudo_inverse(idx), map.map_pseudo_inverse(idx));
  }
  EXPECT_NE(reloaded.inverse_jacobian(62), KsomServoMap(m, 0.5).inverse_jacobian(62));  // it was refined
  try {
    load_model_for(path.string(), "vertical2", "0123456789abcdef");
    ADD_FAILURE() << "a refined powercube7 model was accepted for vertical2";
  } catch (const ModelFileError& e) {
    EXPECT_NE(std::string(e.what()).find("trained for rig 'powercube7', not 'vertical2'"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(KsomServoMap(loaded, 0.7), std::invalid_argument);
  std::filesystem::remove(path);
}

TEST(JointHistory, JointsAtAnImageTimeAreInterpolatedNeverExtrapolated) {
  JointHistory h;
  EXPECT_FALSE(h.at(1000));
  h.add(10'000, Vec6::Constant(1));
  h.add(20'000, Vec6::Constant(3));
  EXPECT_NEAR((*h.at(15'000))[0], 2, 1e-12);
  EXPECT_NEAR((*h.at(20'000))[4], 3, 1e-12);
  EXPECT_FALSE(h.at(25'000));    // newer than the newest status
  EXPECT_FALSE(h.at(5'000));     // older than the oldest
  for (int i = 0; i < JointHistory::kCapacity; ++i) h.add(30'000 + i * 10'000, Vec6::Constant(i));
  EXPECT_FALSE(h.at(15'000));    // fell out of the ring
  EXPECT_NEAR((*h.at(35'000))[2], 0.5, 1e-12);
}

// The law learns from pairs of (tip features, joints at that image's time):
// one update per |Δu| ≥ min_du_px, none from a pair spanning more than
// max_span_s, none without the joints at the image time.
TEST(KsomLaw, LearnsFromMeasuredPairsOnlyWhenTheyQualify) {
  const LinearPlant plant;
  KsomLearning learning;
  learning.on = true;
  learning.max_span_s = 0.5;
  KsomLaw law(std::make_unique<KsomModel>(wrong_map(plant, skewed_gain())), 0.5, servo_options(true), 3.0, learning);
  const Vec4 u0 = plant.J * Vec6(0.2, 0.2, 0.2, 0, 0, 0);
  const auto sample = [&](std::int64_t t, const Vec6& q, bool with_joints) {
    static Vec6 stored;
    stored = q;
    ArmSample x;
    x.utime = t + 40'000;
    x.image_utime = t;
    x.u_c = plant.J * q;
    x.u_t = u0;
    x.q = &stored;
    x.q_image = with_joints ? &stored : nullptr;
    return law.step(x);
  };
  const Vec6 q0(0.2, 0.2, 0.2, 0, 0, 0);
  const Vec6 big = plant.J_pinv * (plant.P * Vec4(3, 1, -2, 1));   // |Δu| of a few px
  sample(0, q0, true);
  sample(33'000, q0 + 0.01 * big, true);                      // |Δu| < 2 px: not yet
  EXPECT_EQ(law.refinements(), 0);
  sample(66'000, q0 + big, true);
  EXPECT_EQ(law.refinements(), 1);
  sample(2'000'000, q0 + 2 * big, true);                      // 1.9 s after its anchor: re-anchored only
  EXPECT_EQ(law.refinements(), 1);
  sample(2'033'000, q0 + 3 * big, false);                     // no joints at the image time
  EXPECT_EQ(law.refinements(), 1);
  sample(2'066'000, q0 + 3 * big, true);
  EXPECT_EQ(law.refinements(), 2);
}

}  // namespace
}  // namespace ctrl
