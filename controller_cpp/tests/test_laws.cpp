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

// The 2-DOF law against expectations derived without its formulas: the
// estimated model's image Jacobian R·∂tip/∂q by central differences of the
// forward kinematics with the estimated lengths, and properties of Eqs. (15)-(16).
// R is a 35° rotation and Kp anisotropic, so R, Rᵀ and Kp cannot be confused.
struct PdRbfCase {
  Rig2 r;
  PdRbfParams p = r.settings.params;
  rig::Vertical2 estimated = r.rig.vertical2;  // the model the law assumes: l̂1, l̂2
  const Eigen::Vector2d q{0.3, -1.0}, x{80, 15}, err{10, -5};

  PdRbfCase() {
    p.rotation = Eigen::Rotation2Dd(35 * M_PI / 180).toRotationMatrix();
    p.kp = Eigen::Vector2d(0.2, 0.35).asDiagonal();
    estimated.l1 = p.estimated_lengths[0];
    estimated.l2 = p.estimated_lengths[1];
  }
  // Image motion (image axes, m) per joint motion of the estimated model, numerically.
  Eigen::Matrix2d image_jacobian(const Eigen::Vector2d& at) const {
    const double h = 1e-6;
    Eigen::Matrix2d j;
    for (int i = 0; i < 2; ++i) {
      const Eigen::Vector2d d = Eigen::Vector2d::Unit(i) * h;
      j.col(i) = p.rotation * (estimated.tip_plane(at + d) - estimated.tip_plane(at - d)) / (2 * h);
    }
    return j;
  }
  PdRbfOutput law(const Eigen::Vector2d& qdot, const RbfWeights& w, const Eigen::Vector2d& at) const {
    return pd_rbf_law(p, at, qdot, x, err, w);
  }
};

TEST(PdRbf, PdTorqueIsTheImageSpringThroughTheEstimatedModel) {
  PdRbfCase c;
  const RbfWeights zero = RbfWeights::Zero(1 + c.p.centres.size(), 2);
  // Virtual work: the P torque on joint i is the image-space force Kp x̃ times the
  // image motion of the tip per unit motion of joint i.
  const Eigen::Vector2d force = c.p.kp * c.err;
  const Eigen::Matrix2d j = c.image_jacobian(c.q);
  const Eigen::Vector2d tau_p = c.law(Eigen::Vector2d::Zero(), zero, c.q).torque;
  for (int i = 0; i < 2; ++i) EXPECT_NEAR(tau_p[i], force.dot(j.col(i)), 1e-8 * force.norm()) << "joint " << i;
  // The D term: linear in q̇, −Kd q̇.
  const Eigen::Vector2d qdot(0.2, -0.1);
  EXPECT_LT((c.law(qdot, zero, c.q).torque - tau_p + c.p.kd * qdot).norm(), 1e-12);
  // R matters: the same error seen through R = I gives another torque.
  PdRbfCase identity;
  identity.p.rotation.setIdentity();
  EXPECT_GT((identity.law(Eigen::Vector2d::Zero(), zero, c.q).torque - tau_p).norm(), 0.1 * tau_p.norm());
  // pd (no RBF): the same torque, and nothing adapts.
  c.p.use_rbf = false;
  const PdRbfOutput pd = c.law(qdot, RbfWeights::Constant(zero.rows(), 2, 0.3), c.q);
  EXPECT_LT((pd.torque - (tau_p - c.p.kd * qdot)).norm(), 1e-12);
  EXPECT_EQ(pd.weight_rate.norm(), 0.0);
  c.p.torque_limit = {0.01, 0.01};
  EXPECT_LE(c.law(qdot, zero, c.q).torque.cwiseAbs().maxCoeff(), 0.01);
}

TEST(PdRbf, RbfTermAddsTheNetworkOutput) {
  PdRbfCase c;
  const int rows = 1 + static_cast<int>(c.p.centres.size());
  const Eigen::Vector2d qdot(0.2, -0.1);
  const Eigen::Vector2d base = c.law(qdot, RbfWeights::Zero(rows, 2), c.q).torque;
  // The bias neuron (row 0) adds its weights as a constant torque.
  RbfWeights bias = RbfWeights::Zero(rows, 2);
  bias.row(0) << 0.05, -0.02;
  EXPECT_LT((c.law(qdot, bias, c.q).torque - base - Eigen::Vector2d(0.05, -0.02)).norm(), 1e-12);
  // A neuron centred on x_s is fully active.
  RbfWeights at_x = RbfWeights::Zero(rows, 2);
  c.p.centres[3] = c.x;
  at_x.row(4) << -0.04, 0.03;
  EXPECT_LT((c.law(qdot, at_x, c.q).torque - base - Eigen::Vector2d(-0.04, 0.03)).norm(), 1e-12);
}

TEST(PdRbf, WeightRateVanishesWhenTheJointsMoveAsTheModelPredicts) {
  PdRbfCase c;
  const int rows = 1 + static_cast<int>(c.p.centres.size());
  const RbfWeights zero = RbfWeights::Zero(rows, 2);
  // Eq. (16): Ŵ stops changing when q̇ is the joint velocity that, through the
  // estimated model and R, moves the image point by μ f(x̃), f(x̃) = x̃ / (1 + |x̃|).
  const Eigen::Vector2d f = c.err / (1 + c.err.norm());
  const Eigen::Vector2d qdot_star = c.image_jacobian(c.q).inverse() * (c.p.mu * f);
  const RbfWeights at_star = c.law(qdot_star, zero, c.q).weight_rate;
  EXPECT_LT(at_star.norm(), 1e-7 * c.p.kw * qdot_star.norm()) << at_star;
  // Away from it the rate is −Kw σ(x_s) (q̇ − q̇*)ᵀ: the bias row is −Kw (q̇ − q̇*)ᵀ, and
  // every neuron's row is that times its activation, exp(−Σ((x − c)/p)²).
  const Eigen::Vector2d dq(0.3, -0.2);
  const RbfWeights rate = c.law(qdot_star + dq, zero, c.q).weight_rate - at_star;
  EXPECT_LT((rate.row(0).transpose() + c.p.kw * dq).norm(), 1e-9);
  for (int j = 1; j < rows; ++j) {
    const Eigen::Vector2d d = (c.x - c.p.centres[j - 1]).cwiseQuotient(c.p.widths);
    EXPECT_LT((rate.row(j) - std::exp(-d.squaredNorm()) * rate.row(0)).norm(), 1e-12) << "neuron " << j;
  }
  // With R = I the stationary velocity is another one: R enters the update.
  PdRbfCase identity;
  identity.p.rotation.setIdentity();
  EXPECT_GT(identity.law(qdot_star, zero, c.q).weight_rate.norm(), 1e3 * at_star.norm() + 1e-9);
  // Stretched arm (q2 = 0, Ĵ singular): still a finite update.
  EXPECT_TRUE(c.law(dq, zero, Eigen::Vector2d(0.3, 0.0)).weight_rate.allFinite());
}

TEST(PdRbf, WeightsLeakInProportionToErrorAndSpeed) {
  PdRbfCase c;
  const int rows = 1 + static_cast<int>(c.p.centres.size());
  const RbfWeights zero = RbfWeights::Zero(rows, 2), w = RbfWeights::Constant(rows, 2, 0.01);
  const Eigen::Vector2d qdot(0.2, -0.1);
  // The σ-modification −κ Kw |x̃| |q̇| Ŵ: linear in Ŵ, zero at rest.
  const RbfWeights leak = c.law(qdot, w, c.q).weight_rate - c.law(qdot, zero, c.q).weight_rate;
  EXPECT_LT((leak + c.p.kappa * c.p.kw * c.err.norm() * qdot.norm() * w).norm(), 1e-15);
  const RbfWeights leak2 = c.law(qdot, 2 * w, c.q).weight_rate - c.law(qdot, zero, c.q).weight_rate;
  EXPECT_LT((leak2 - 2 * leak).norm(), 1e-15);
  const Eigen::Vector2d rest = Eigen::Vector2d::Zero();
  EXPECT_EQ((c.law(rest, w, c.q).weight_rate - c.law(rest, zero, c.q).weight_rate).norm(), 0.0);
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
