#include <gtest/gtest.h>

#include "controller/analysis.hpp"
#include "controller/laws.hpp"
#include "controller/planar_dynamics.hpp"
#include "controller/settings.hpp"

namespace ctrl {
namespace {

TEST(Saturation, UniformScalingKeepsTheDirection) {
  Vec6 v;
  v << 5, -1, 0.5, 0, 0, 2;
  const Vec6 limit = Vec6::Constant(2.5);
  const Vec6 s = saturate_uniform(v, limit);
  EXPECT_NEAR(s[0], 2.5, 1e-12);
  EXPECT_NEAR(s[1] / s[0], v[1] / v[0], 1e-12);
  EXPECT_EQ(saturate_uniform(v / 10, limit), v / 10);
  EXPECT_EQ(saturate_each({3, -3}, {1, 2}), Eigen::Vector2d(1, -2));
}

struct Rig7 {
  rig::Rig rig = rig::load_rig("powercube7");
  StereoForwardMap forward{rig.powercube7, rig.cameras};
  Vec6 home = rig.powercube7.home.head<6>();
};

TEST(Ibvs, GlobalLawProducesTheCommandedImageVelocity) {
  Rig7 r;
  // An image velocity the arm can produce (in the 3-D range of LJ).
  const Mat46 lj = r.forward.image_jacobian(r.home);
  Vec6 dq;
  dq << 0.1, -0.2, 0.05, 0.1, 0.3, -0.1;
  const Vec4 e = lj * dq;
  for (double w3 : {1.0, 100.0}) {
    Vec6 w = Vec6::Ones();
    w[2] = w3;
    const Vec6 qdot = ibvs_global_law(r.forward, r.home, e, Vec4::Zero(), 0.7, w.cwiseSqrt().cwiseInverse());
    EXPECT_LT((lj * qdot - 0.7 * e).norm(), 1e-9 * e.norm());
    if (w3 > 1) {
      EXPECT_LT(std::abs(qdot[2]), 0.05 * qdot.cwiseAbs().maxCoeff());
    }
  }
}

TEST(Ibvs, GlobalAndLocalLawsConvergeOnTable3) {
  Rig7 r;
  const Eigen::Vector3d start(-0.1, 0.55, 0.15), goal(0.1, 0.75, 0.35);
  const Vec6 q0 = joints_for_point(r.forward, start, r.home);
  const Vec4 u_goal = r.forward.project(goal);
  const Vec6 wis = Vec6::Ones();
  const ServoRun global = run_servo(r.forward, q0, [&](double) { return goal; },
      [&](const Vec6& q, const Vec4& uc, const Vec4& ut, const Vec4&) {
        return ibvs_global_law(r.forward, q, ut - uc, Vec4::Zero(), 1.0, wis);
      }, 0.1, 200);
  EXPECT_LT(global.error_px.back(), 1e-3);
  const Vec6 q_goal = model_inverse(r.forward, u_goal, q0);
  EXPECT_LT((r.forward(q_goal) - u_goal).norm(), 1e-6);
  const Mat64 pinv = weighted_pseudo_inverse(r.forward.image_jacobian(q_goal), wis);
  const ServoRun local = run_servo(r.forward, q0, [&](double) { return goal; },
      [&](const Vec6&, const Vec4& uc, const Vec4& ut, const Vec4&) {
        return ibvs_local_law(pinv, ut - uc, Vec4::Zero(), 1.0);
      }, 0.1, 400);
  EXPECT_LT(local.error_px.back(), 0.5);
}

// ------------------------------------------------------------------ 2-DOF

struct Rig2 {
  rig::Rig rig = rig::load_rig("vertical2");
  PlanarSettings settings = load_planar_settings(rig, rig::process_config("controller", "vertical2"));
  Eigen::Vector2d image(const Eigen::Vector2d& q) const {
    return rig::image_features(rig.vertical2, rig.cameras, q).head<2>() - rig.image_origin;
  }
};

TEST(PdRbf, EstimatedJacobianIsEq30InRelativeAngles) {
  Rig2 r;
  const Eigen::Vector2d q(0.4, -1.1);
  const double l1 = 0.105, l2 = 0.105, p1 = q[0], p2 = q[0] + q[1];  // absolute link angles
  Eigen::Matrix2d j_abs;  // d(x, z)/d(φ1, φ2), angles from the x axis
  j_abs << -l1 * std::sin(p1), -l2 * std::sin(p2), l1 * std::cos(p1), l2 * std::cos(p2);
  Eigen::Matrix2d dphi_dq;
  dphi_dq << 1, 0, 1, 1;
  EXPECT_LT((estimated_jacobian(r.settings.params, q) - j_abs * dphi_dq).norm(), 1e-15);
}

TEST(PdRbf, ActivationAndCentres) {
  Rig2 r;
  const PdRbfParams& p = r.settings.params;
  ASSERT_EQ(p.centres.size(), 8u);
  EXPECT_EQ(p.centres.front(), Eigen::Vector2d(100, 60));
  EXPECT_EQ(p.centres.back(), Eigen::Vector2d(-100, -60));
  const Eigen::VectorXd s = rbf_activation(p, p.centres[3]);
  EXPECT_EQ(s.size(), 9);
  EXPECT_EQ(s[0], 1.0);
  EXPECT_EQ(s[4], 1.0);
  EXPECT_NEAR(s[5], std::exp(-std::pow((p.centres[4] - p.centres[3])[0] / 30, 2) -
                             std::pow((p.centres[4] - p.centres[3])[1] / 20, 2)), 1e-15);
}

TEST(PdRbf, WeightRateFollowsEq16) {
  Rig2 r;
  PdRbfParams p = r.settings.params;
  const Eigen::Vector2d q(0.3, -1.0), qdot(0.2, -0.1), x(80, 15), err(10, -5);
  RbfWeights w = RbfWeights::Constant(9, 2, 0.01);
  const PdRbfOutput o = pd_rbf_law(p, q, qdot, x, err, w);
  const Eigen::VectorXd s = rbf_activation(p, x);
  const Eigen::Matrix2d j = estimated_jacobian(p, q);
  const Eigen::Vector2d f = err / (1 + err.norm());
  const RbfWeights expected = -p.kw * s * (qdot - p.mu * j.inverse() * f).transpose() -
                              p.kappa * p.kw * err.norm() * qdot.norm() * w;
  EXPECT_LT((o.weight_rate - expected).norm(), 1e-12);
  const Eigen::Vector2d tau = j.transpose() * p.kp * err - p.kd * qdot + w.transpose() * s;
  EXPECT_LT((o.torque - tau).norm(), 1e-12);
  p.use_rbf = false;
  const PdRbfOutput pd = pd_rbf_law(p, q, qdot, x, err, w);
  EXPECT_EQ(pd.weight_rate.norm(), 0.0);
  EXPECT_LT((pd.torque - (j.transpose() * p.kp * err - p.kd * qdot)).norm(), 1e-12);
  p.torque_limit = {0.01, 0.01};
  EXPECT_LE(pd_rbf_law(p, q, qdot, x, err, w).torque.cwiseAbs().maxCoeff(), 0.01);
}

// Seed 2's experiment on the rig's dynamics: joint loop 1 kHz, camera 50 Hz
// (features held between frames), set point 15 px away from the start.
double steady_state_error(const Rig2& r, bool rbf, double* weight_norm) {
  PdRbfParams p = r.settings.params;
  p.use_rbf = rbf;
  const Eigen::Vector2d start_px(80, 15), target(95, 15);
  const double px_per_m = r.rig.cameras[0].fx / 1.0;  // camera 1 m from the plane
  PlanarArmState s;
  s.q = r.rig.vertical2.inverse(start_px[0] / px_per_m, start_px[1] / px_per_m);
  EXPECT_LT((r.image(s.q) - start_px).norm(), 1e-6);
  RbfWeights w = RbfWeights::Zero(1 + p.centres.size(), 2);
  Eigen::Vector2d x = r.image(s.q);
  const double dt = 1e-3;
  double tail = 0;
  int tail_n = 0;
  for (int k = 0; k < 20000; ++k) {
    if (k % 20 == 0) x = r.image(s.q);
    const Eigen::Vector2d err = target - x;
    const PdRbfOutput o = pd_rbf_law(p, s.q, s.qdot, x, err, w);
    w += dt * o.weight_rate;
    planar_step(r.rig.vertical2, s, o.torque, dt);
    if (k >= 18000) {
      tail += (target - r.image(s.q)).norm();
      ++tail_n;
    }
  }
  *weight_norm = w.norm();
  return tail / tail_n;
}

TEST(PdRbf, RbfCompensationLeavesASmallerSteadyStateErrorThanPd) {
  Rig2 r;
  double w_pd, w_rbf;
  const double pd = steady_state_error(r, false, &w_pd);
  const double pd_rbf = steady_state_error(r, true, &w_rbf);
  EXPECT_GT(pd, 5.0) << "gravity should leave PD a visible error";
  EXPECT_LT(pd_rbf, 0.5 * pd) << "pd " << pd << " px, pd-rbf " << pd_rbf << " px";
  EXPECT_GT(w_rbf, 0.0);
  std::printf("steady-state error: pd %.2f px, pd-rbf %.2f px (|W| %.3f)\n", pd, pd_rbf, w_rbf);
}

}  // namespace
}  // namespace ctrl
