// The controller process logic on message structs (no LCM transport).
#include <gtest/gtest.h>

#include <limits>

#include "controller/controller_core.hpp"
#include "controller/planar_dynamics.hpp"
#include "controller/training.hpp"

namespace ctrl {
namespace {

rig::joint_status_t arm_status(std::int64_t utime, const Eigen::VectorXd& q, int n, std::int64_t session = 42) {
  rig::joint_status_t s{};
  s.utime = utime;
  s.seq = utime / 1000;
  s.session = session;
  s.bridge_state = rig::joint_status_t::OK;
  s.n = static_cast<int8_t>(n);
  s.position.assign(n, 0.0);
  for (int i = 0; i < std::min<int>(n, q.size()); ++i) s.position[i] = q[i];
  s.velocity.assign(n, 0.0);
  s.current.assign(n, 0.0);
  s.torque.assign(n, 0.0);
  s.module_state.assign(n, 0);
  s.command_received.assign(n, 0.0);
  s.command_applied.assign(n, 0.0);
  s.last_command_seq = -1;
  return s;
}

rig::vision_features_t features(std::int64_t utime, std::int64_t seq, const Eigen::VectorXd& ee,
                                const Eigen::VectorXd& target) {
  const int cams = static_cast<int>(ee.size() / 2);
  rig::vision_features_t f{};
  f.utime = utime;
  f.seq = seq;
  f.n_cameras = static_cast<int8_t>(cams);
  f.source_utime.assign(cams, utime - 5000);
  f.source_seq.assign(cams, seq);
  f.paired = true;
  f.n = static_cast<int8_t>(ee.size());
  f.ee.assign(ee.data(), ee.data() + ee.size());
  f.target.assign(target.data(), target.data() + target.size());
  f.ee_valid.assign(cams, true);
  f.target_valid.assign(cams, true);
  f.ee_area.assign(cams, 20.f);
  f.target_area.assign(cams, 20.f);
  return f;
}

struct Arm {
  rig::Rig rig = rig::load_rig("powercube7");
  ArmSettings settings = load_arm_settings(rig, rig::process_config("controller", "powercube7"));
  StereoForwardMap forward{rig.powercube7, rig.cameras};
  Vec6 home = rig.powercube7.home.head<6>();
  // The configured settings with another law and gain.
  ArmSettings with(ArmLawKind law, double kp) const {
    ArmSettings s = settings;
    s.law = law;
    s.kp = kp;
    return s;
  }
  std::unique_ptr<KsomModel> small_model() {
    TrainingSettings t = settings.training;
    t.lattice = {4, 4, 4};
    t.patterns = 20000;
    return std::make_unique<KsomModel>(train_ksom(forward, rig.workspace, t));
  }
};

TEST(ArmController, WaitsForTheBridgeThenAnswersEveryFeatureMessage) {
  Arm a;
  ArmController c(a.rig, a.with(ArmLawKind::ibvs_global, 1.0));
  Vec6 dq;
  dq << 0.02, -0.01, 0.01, 0.02, -0.02, 0.01;
  const Vec4 ee = a.forward(a.home), target = ee + a.forward.image_jacobian(a.home) * dq;  // reachable error
  ControllerOutput o = c.on_features(features(1000000, 1, ee, target));
  EXPECT_FALSE(o.has_command);
  EXPECT_EQ(o.status.state, +rig::controller_status_t::WAITING);

  c.on_status(arm_status(1000000, a.home, 7));
  o = c.on_features(features(1033000, 2, ee, target));
  ASSERT_TRUE(o.has_command);
  EXPECT_EQ(o.command.session, 42);
  EXPECT_EQ(o.command.features_seq, 2);
  EXPECT_EQ(o.command.utime, 1033000);
  EXPECT_EQ(o.command.mode, +rig::joint_command_t::VELOCITY);
  ASSERT_EQ(o.command.n, 7);
  EXPECT_EQ(o.command.value[6], 0.0);
  Vec6 qdot;
  for (int i = 0; i < 6; ++i) qdot[i] = o.command.value[i];
  // The commanded motion reduces the image error (LJ θ̇ = kp e).
  EXPECT_LT((a.forward.image_jacobian(a.home) * qdot - (target - ee)).norm(), 1e-6);
  EXPECT_EQ(o.status.state, +rig::controller_status_t::SERVOING);
  EXPECT_NEAR(o.status.error_norm_px, (target - ee).norm(), 1e-12);
  EXPECT_NEAR(o.status.lyapunov, (target - ee).squaredNorm(), 1e-9);
}

TEST(ArmController, InvalidOrStaleFeaturesCommandZeroVelocity) {
  Arm a;
  ArmController c(a.rig, a.with(ArmLawKind::ksom, 1.0), a.small_model());
  c.on_status(arm_status(990000, a.home, 7));
  const Vec4 ee = a.forward(a.home), target = ee + Vec4(20, 0, 20, 0);
  ControllerOutput o = c.on_features(features(1000000, 1, ee, target));
  EXPECT_GT(Eigen::Map<const Eigen::VectorXd>(o.command.value.data(), 7).norm(), 0.0);
  EXPECT_GE(o.status.winner[0], 0);

  auto f = features(1033000, 2, ee, target);
  f.ee_valid[1] = false;
  o = c.on_features(f);
  EXPECT_EQ(o.status.state, +rig::controller_status_t::HOLDING);
  EXPECT_EQ(Eigen::Map<const Eigen::VectorXd>(o.command.value.data(), 7).norm(), 0.0);

  f = features(1066000, 3, ee, target);
  const auto old = static_cast<std::int64_t>((a.settings.stale_after_s + 0.1) * 1e6);
  f.source_utime = {1066000 - old, 1066000 - old};  // images older than stale_after_s
  o = c.on_features(f);
  EXPECT_EQ(o.status.state, +rig::controller_status_t::HOLDING);
  EXPECT_EQ(Eigen::Map<const Eigen::VectorXd>(o.command.value.data(), 7).norm(), 0.0);

  f = features(1100000, 4, ee, target);
  f.paired = false;
  EXPECT_EQ(c.on_features(f).status.state, +rig::controller_status_t::HOLDING);
  EXPECT_EQ(c.counters().invalid, 3);
}

// Issue 13: the target LED hidden from one camera by the arm. The last sighting
// in that camera stands in for target_memory_s (the command equals the one the
// visible target gave); older than that, or hidden from both cameras, or the
// end effector hidden: hold, as before.
TEST(ArmController, TargetHiddenInOneCameraServoesOnItsLastSightingForABoundedTime) {
  Arm a;
  ASSERT_GT(a.settings.target_memory_s, 0.0);
  ArmController c(a.rig, a.with(ArmLawKind::ibvs_global, 1.0));
  c.on_status(arm_status(990000, a.home, 7));
  const Vec4 ee = a.forward(a.home), target = ee + Vec4(20, -5, 18, -4);
  const ControllerOutput seen = c.on_features(features(1000000, 1, ee, target));
  ASSERT_EQ(seen.status.state, +rig::controller_status_t::SERVOING);

  auto hidden = [&](std::int64_t utime, std::int64_t seq) {
    auto f = features(utime, seq, ee, target);
    f.target_valid[1] = false;
    f.target[2] = f.target[3] = std::numeric_limits<double>::quiet_NaN();
    return f;
  };
  ControllerOutput o = c.on_features(hidden(1033000, 2));
  EXPECT_EQ(o.status.state, +rig::controller_status_t::SERVOING);
  for (int i = 0; i < 7; ++i) EXPECT_DOUBLE_EQ(o.command.value[i], seen.command.value[i]) << i;
  EXPECT_NEAR(o.status.error_norm_px, (target - ee).norm(), 1e-9);
  EXPECT_EQ(c.counters().target_remembered, 1);

  // the sighting is from t = 0.995 s (the image's time): past the memory, hold
  const auto late = 995000 + static_cast<std::int64_t>((a.settings.target_memory_s + 0.05) * 1e6) + 5000;
  o = c.on_features(hidden(late, 3));
  EXPECT_EQ(o.status.state, +rig::controller_status_t::HOLDING);
  EXPECT_EQ(Eigen::Map<const Eigen::VectorXd>(o.command.value.data(), 7).norm(), 0.0);

  // a fresh sighting, then the target hidden from both cameras, or the end effector hidden: hold
  c.on_features(features(late + 33000, 4, ee, target));
  auto both = hidden(late + 66000, 5);
  both.target_valid[0] = false;
  EXPECT_EQ(c.on_features(both).status.state, +rig::controller_status_t::HOLDING);
  auto ee_hidden = hidden(late + 99000, 6);
  ee_hidden.ee_valid[0] = false;
  EXPECT_EQ(c.on_features(ee_hidden).status.state, +rig::controller_status_t::HOLDING);
  EXPECT_EQ(c.counters().target_remembered, 1);
}

// A new set point that one camera cannot see (the arm hides it): the other
// camera's target jumped, so the hidden camera's last sighting is the old goal
// and must not be mixed with the new one (make reproduce's rpos3 drove the tip
// out of the workspace on such a mix). A move within target_memory_max_shift_px
// still recalls it.
TEST(ArmController, TargetMemoryIsNotRecalledAfterTheVisibleTargetJumped) {
  Arm a;
  const double shift = a.settings.target_memory_max_shift_px;
  ASSERT_GT(shift, 0.0);
  ArmController c(a.rig, a.with(ArmLawKind::ibvs_global, 1.0));
  c.on_status(arm_status(990000, a.home, 7));
  const Vec4 ee = a.forward(a.home), target = ee + Vec4(20, -5, 18, -4);
  ASSERT_EQ(c.on_features(features(1000000, 1, ee, target)).status.state, +rig::controller_status_t::SERVOING);

  auto left_hidden = [&](std::int64_t utime, std::int64_t seq, const Vec4& t) {
    auto f = features(utime, seq, ee, t);
    f.target_valid[0] = false;
    f.target[0] = f.target[1] = std::numeric_limits<double>::quiet_NaN();
    return f;
  };
  // the right camera's target moved by less than the bound: recalled
  ControllerOutput o = c.on_features(left_hidden(1033000, 2, target + Vec4(0, 0, 0.8 * shift, 0)));
  EXPECT_EQ(o.status.state, +rig::controller_status_t::SERVOING);
  EXPECT_EQ(c.counters().target_remembered, 1);
  // ... by more: a new goal, the left sighting is the old one's: hold
  o = c.on_features(left_hidden(1066000, 3, target + Vec4(0, 0, 1.2 * shift, 0)));
  EXPECT_EQ(o.status.state, +rig::controller_status_t::HOLDING);
  EXPECT_EQ(Eigen::Map<const Eigen::VectorXd>(o.command.value.data(), 7).norm(), 0.0);
  EXPECT_EQ(c.counters().target_remembered, 1);
  // both cameras see the new goal again, then the left loses it: its new sighting is recalled
  const Vec4 moved = target + Vec4(60, 10, 90, 8);
  c.on_features(features(1100000, 4, ee, moved));
  EXPECT_EQ(c.on_features(left_hidden(1133000, 5, moved)).status.state, +rig::controller_status_t::SERVOING);
  EXPECT_EQ(c.counters().target_remembered, 2);
}

// Issue 14: the null-space pull uses the measured joints, so the ksom law
// with the pull holds on stale ARM_STATUS; the paper-literal law does not need them.
TEST(ArmController, KsomPullNeedsFreshJointsThePaperLawDoesNot) {
  Arm a;
  const Vec4 ee = a.forward(a.home), target = ee + Vec4(20, 0, 20, 0);
  for (bool pull : {true, false}) {
    ArmSettings s = a.with(ArmLawKind::ksom, 1.0);
    s.servo = KsomServoOptions{};
    if (pull) {
      s.servo.continuous = true;
      s.servo.null_gain = 3;
    }
    ArmController c(a.rig, s, a.small_model());
    c.on_status(arm_status(0, a.home, 7));  // 1 s before the features: stale
    ControllerOutput o = c.on_features(features(1000000, 1, ee, target));
    const double speed = Eigen::Map<const Eigen::VectorXd>(o.command.value.data(), 7).norm();
    if (pull) {
      EXPECT_EQ(o.status.state, +rig::controller_status_t::HOLDING);
      EXPECT_EQ(speed, 0.0);
    } else {
      EXPECT_EQ(o.status.state, +rig::controller_status_t::SERVOING);
      EXPECT_GT(speed, 0.0);
    }
    c.on_status(arm_status(1010000, a.home, 7));
    o = c.on_features(features(1033000, 2, ee, target));
    EXPECT_EQ(o.status.state, +rig::controller_status_t::SERVOING);
    EXPECT_GT(Eigen::Map<const Eigen::VectorXd>(o.command.value.data(), 7).norm(), 0.0);
  }
}

TEST(ArmController, SameInputsGiveBitIdenticalOutputs) {
  Arm a;
  auto run = [&](std::unique_ptr<KsomModel> model) {
    ArmController c(a.rig, a.with(ArmLawKind::ksom, 1.0), std::move(model));
    std::vector<std::uint8_t> bytes;
    Prng prng(3);
    Vec6 q = a.home;
    for (int k = 0; k < 50; ++k) {
      c.on_status(arm_status(k * 33000, q, 7));
      const Vec4 ee = a.forward(q);
      ControllerOutput o = c.on_features(features(k * 33000 + 1000, k, ee, ee + Vec4(5, 3, 5, 2)));
      o.status.step_ns = 0;  // the one wall-clock field
      std::vector<std::uint8_t> buf(o.command.getEncodedSize() + o.status.getEncodedSize());
      o.command.encode(buf.data(), 0, o.command.getEncodedSize());
      o.status.encode(buf.data(), o.command.getEncodedSize(), o.status.getEncodedSize());
      bytes.insert(bytes.end(), buf.begin(), buf.end());
      for (int i = 0; i < 6; ++i) q[i] += 0.033 * o.command.value[i] + 1e-4 * prng.normal();
    }
    return bytes;
  };
  EXPECT_EQ(run(a.small_model()), run(a.small_model()));
}

TEST(ArmController, FeedForwardUsesTheTargetImageVelocity) {
  Arm a;
  ArmSettings s = a.with(ArmLawKind::ibvs_global, 1.0);
  s.feed_forward = true;
  s.feed_forward_smoothing = 1.0;
  ArmController c(a.rig, s);
  c.on_status(arm_status(1000000, a.home, 7));
  const Vec4 ee = a.forward(a.home);
  const Vec4 vel = a.forward.image_jacobian(a.home) * Vec6::Constant(0.05);  // px/s
  c.on_features(features(1000000, 1, ee, ee));
  ControllerOutput o = c.on_features(features(1100000, 2, ee, ee + 0.1 * vel));
  Vec6 qdot;
  for (int i = 0; i < 6; ++i) qdot[i] = o.command.value[i];
  // θ̇ = (LJ)⁺ (u̇_t + kp e): the image velocity of the command is u̇_t + e.
  EXPECT_LT((a.forward.image_jacobian(a.home) * qdot - (vel + 0.1 * vel)).norm(), 1e-6 * vel.norm());
}

TEST(ArmController, ATargetJumpIsANewSetPointNotAVelocity) {
  Arm a;
  ArmSettings s = a.with(ArmLawKind::ibvs_global, 1.0);
  s.feed_forward = true;
  s.feed_forward_smoothing = 1.0;
  s.set_point_jump_px_s = 100;
  ArmController c(a.rig, s);
  c.on_status(arm_status(1000000, a.home, 7));
  const Vec4 ee = a.forward(a.home);
  const Mat46 lj = a.forward.image_jacobian(a.home);
  const Vec4 jump = lj * Vec6::Constant(0.1);     // inside LJ's range (rank 3 of 4); tens of px in 33 ms
  ASSERT_GT(jump.norm() / 0.033, 10 * s.set_point_jump_px_s);
  c.on_features(features(1000000, 1, ee, ee));
  ControllerOutput o = c.on_features(features(1033000, 2, ee, ee + jump));
  Vec6 qdot;
  for (int i = 0; i < 6; ++i) qdot[i] = o.command.value[i];
  // θ̇ = (LJ)⁺ kp e alone (kp 1): the jump is not fed forward.
  EXPECT_LT((lj * qdot - jump).norm(), 1e-6 * jump.norm());
  // and the next, slower step is fed forward again
  const Vec4 step = lj * Vec6::Constant(0.001);   // a few px/s
  o = c.on_features(features(1066000, 3, ee, ee + jump + step));
  for (int i = 0; i < 6; ++i) qdot[i] = o.command.value[i];
  const Vec4 v = step / 0.033;
  ASSERT_LT(v.norm(), s.set_point_jump_px_s);
  EXPECT_LT((lj * qdot - (v + jump + step)).norm(), 1e-6 * v.norm());
}

// ------------------------------------------------------------------ 2-DOF

struct Planar {
  rig::Rig rig = rig::load_rig("vertical2");
  PlanarSettings settings = load_planar_settings(rig, rig::process_config("controller", "vertical2"));
  Eigen::Vector2d pixels(const Eigen::Vector2d& q) const {
    return rig::image_features(rig.vertical2, rig.cameras, q).head<2>();
  }
  PlanarSettings with(PlanarLawKind law) const {
    PlanarSettings s = settings;
    s.law = law;
    return s;
  }
};

const RbfWeights& weights(const PlanarController& c) { return dynamic_cast<const PdRbfLaw&>(c.law()).weights(); }

rig::target_t image_target(const Eigen::Vector2d& px) {
  rig::target_t t{};
  t.kind = rig::target_t::IMAGE;
  t.n = 2;
  t.value = {px[0], px[1]};
  t.velocity = {0, 0};
  return t;
}

TEST(PlanarController, ServosTheRigDynamicsThroughMessages) {
  Planar p;
  PlanarController c(p.rig, p.with(PlanarLawKind::pd_rbf));
  PlanarArmState s;
  s.q = p.rig.vertical2.inverse(80 / 300.0, 15 / 300.0);
  EXPECT_FALSE(c.on_status(arm_status(0, s.q, 2)).has_value());  // no features yet
  c.on_target(image_target({95, 15}));
  const Eigen::Vector2d origin = p.rig.image_origin;
  double final_error = 0;
  for (int k = 1; k <= 15000; ++k) {
    const std::int64_t t = k * 1000;
    if (k % 20 == 1) {
      const Eigen::Vector2d px = p.pixels(s.q);
      c.on_features(features(t, k / 20, px, Eigen::Vector2d::Zero()));
    }
    auto st = arm_status(t, s.q, 2);
    st.velocity = {s.qdot[0], s.qdot[1]};
    const auto o = c.on_status(st);
    ASSERT_TRUE(o.has_value());
    ASSERT_EQ(o->command.mode, +rig::joint_command_t::TORQUE);
    ASSERT_EQ(o->command.n, 2);
    EXPECT_EQ(o->command.features_seq, st.seq);
    planar_step(p.rig.vertical2, s, {o->command.value[0], o->command.value[1]}, 1e-3);
    final_error = (Eigen::Vector2d(95, 15) - (p.pixels(s.q) - origin)).norm();
  }
  EXPECT_LT(final_error, 2.0);
  EXPECT_GT(weights(c).norm(), 0.0);
}

TEST(PlanarController, StaleFeaturesHoldWithTheFrozenGravityEstimate) {
  Planar p;
  PlanarController c(p.rig, p.with(PlanarLawKind::pd_rbf));
  const Eigen::Vector2d q = p.rig.vertical2.inverse(80 / 300.0, 15 / 300.0);
  c.on_features(features(0, 0, p.pixels(q), Eigen::Vector2d::Zero()));
  c.on_target(image_target({95, 15}));
  auto fresh = c.on_status(arm_status(1000, q, 2));
  ASSERT_TRUE(fresh.has_value());
  EXPECT_EQ(fresh->status.state, +rig::controller_status_t::SERVOING);
  const RbfWeights w = weights(c);
  auto held = c.on_status(arm_status(2000000, q, 2));  // 2 s without features
  ASSERT_TRUE(held.has_value());
  EXPECT_EQ(held->status.state, +rig::controller_status_t::HOLDING);
  EXPECT_EQ(weights(c), w);  // no adaptation without vision
  // P term decayed by exp(-2 / 0.5): close to the RBF term (zero here) alone.
  EXPECT_LT(std::abs(held->command.value[0]), 0.05 * std::abs(fresh->command.value[0]));
}

}  // namespace
}  // namespace ctrl
