#include "controller/laws.hpp"

#include <algorithm>
#include <cmath>

namespace ctrl {

Vec6 saturate_uniform(const Vec6& v, const Vec6& limit) {
  double scale = 1;
  for (int i = 0; i < 6; ++i)
    if (std::abs(v[i]) > limit[i]) scale = std::min(scale, limit[i] / std::abs(v[i]));
  return v * scale;
}

Eigen::Vector2d saturate_each(const Eigen::Vector2d& v, const Eigen::Vector2d& limit) {
  return v.cwiseMax(-limit).cwiseMin(limit);
}

KsomLawOutput ksom_law(const KsomServoMap& map, const Vec4& u_c, const Vec4& u_t, const Vec4& udot_t,
                       double kp, int previous_winner) {
  KsomLawOutput out;
  out.winner = map.winner(u_c, previous_winner);
  out.qdot.noalias() = map.inverse_jacobian(out.winner) * (udot_t + kp * (u_t - u_c));
  return out;
}

KsomLawOutput ksom_law(const KsomServoMap& map, const KsomServoOptions& options, const Vec4& u_c,
                       const Vec4& u_t, const Vec4& udot_t, double kp, int previous_winner, const Vec6* q,
                       Vec4* integral, double dt, const Vec6* q_image, double image_age_s,
                       int previous_target_winner) {
  KsomBlend b;
  const bool pull = options.null_gain > 0 && q != nullptr;
  KsomServoOptions o = options;
  if (!pull) o.null_gain = 0;
  map.blend(u_c, previous_winner, o, b);
  KsomLawOutput out;
  out.winner = b.winner;
  Vec4 e = u_t - u_c;
  if (options.delay_compensation && q && q_image)
    e.noalias() += udot_t * image_age_s - b.G * (*q - *q_image);
  Vec4 v = udot_t + kp * e;
  // The gates (KsomServoOptions::motion_gate_px_s): the integral by the target's motion, the pull by the
  // image motion the law asks for (the approach to a still target too).
  auto gate = [&](double speed) {
    return options.motion_gate_px_s > 0 ? std::min(1.0, speed / options.motion_gate_px_s) : 1.0;
  };
  const double pull_gate =
      options.pull_full_error_px > 0 && options.motion_gate_px_s > 0
          ? std::min(1.0, udot_t.norm() / options.motion_gate_px_s + e.norm() / options.pull_full_error_px)
          : gate(v.norm());
  if (integral && options.integral_gain > 0) {
    const double g = gate(udot_t.norm());
    if (options.integral_leak_s > 0) *integral *= std::max(0.0, 1 - dt / options.integral_leak_s);
    *integral = (*integral + g * e * dt).cwiseMax(-options.integral_limit).cwiseMin(options.integral_limit);
    v += g * options.integral_gain * *integral;
  }
  out.qdot.noalias() = b.A * v;
  if (pull && pull_gate > 0)
    out.qdot.noalias() += pull_gate * options.null_gain * b.null_step(b.theta_map - *q, options.null_corrections);
  if (q && options.coarse_approach_px > 0) {
    const double c = std::clamp(2 * e.norm() / options.coarse_approach_px - 1, 0.0, 1.0);
    if (c > 0) {
      const Vec6 theta_target = map.coarse_move(
          u_t, previous_target_winner >= 0 ? previous_target_winner : b.winner, o, out.target_winner);
      out.qdot = (1 - c) * out.qdot + c * kp * (theta_target - *q);
    }
  }
  return out;
}

Mat64 weighted_pseudo_inverse(const Mat46& lj, const Vec6& w_inv_sqrt) {
  const Mat46 ljw = lj * w_inv_sqrt.asDiagonal();
  const Eigen::CompleteOrthogonalDecomposition<Mat46> cod(ljw);
  return w_inv_sqrt.asDiagonal() * cod.pseudoInverse();
}

Vec6 ibvs_global_law(const StereoForwardMap& model, const Vec6& q, const Vec4& e, const Vec4& udot_t,
                     double kp, const Vec6& w_inv_sqrt) {
  return weighted_pseudo_inverse(model.image_jacobian(q), w_inv_sqrt) * (udot_t + kp * e);
}

Vec6 model_inverse(const StereoForwardMap& model, const Vec4& u_t, const Vec6& q_start, int iterations) {
  const Vec6 lo = joint_min(model.robot()), hi = joint_max(model.robot());
  Vec6 q = q_start;
  for (int it = 0; it < iterations; ++it) {
    const Vec4 e = u_t - model(q);
    if (e.norm() < ModelInverse::kConvergedPx) break;
    const Mat46 lj = model.image_jacobian(q);
    // Damped least squares keeps steps bounded near singularities.
    const Eigen::Matrix4d a = lj * lj.transpose() + ModelInverse::kDampingPx2 * Eigen::Matrix4d::Identity();
    q = (q + lj.transpose() * a.ldlt().solve(e)).cwiseMax(lo).cwiseMin(hi);
  }
  return q;
}

Vec6 ibvs_local_law(const Mat64& pinv_at_target, const Vec4& e, const Vec4& udot_t, double kp) {
  return pinv_at_target * (udot_t + kp * e);
}

std::vector<Eigen::Vector2d> evenly_spaced(const Eigen::Vector2d& first, const Eigen::Vector2d& last, int n) {
  std::vector<Eigen::Vector2d> out;
  for (int j = 0; j < n; ++j) out.push_back(n == 1 ? first : first + (last - first) * (double(j) / (n - 1)));
  return out;
}

Eigen::VectorXd rbf_activation(const PdRbfParams& p, const Eigen::Vector2d& x_s) {
  Eigen::VectorXd s(1 + p.centres.size());
  s[0] = 1;
  for (size_t j = 0; j < p.centres.size(); ++j)
    s[1 + j] = std::exp(-(x_s - p.centres[j]).cwiseQuotient(p.widths).squaredNorm());
  return s;
}

Eigen::Matrix2d estimated_jacobian(const PdRbfParams& p, const Eigen::Vector2d& q) {
  // Eq. (30) is written for absolute link angles φ1 = q1, φ2 = q1 + q2; by the
  // chain rule dφ/dq = [[1, 0], [1, 1]] this is the relative-angle Jacobian
  // with l̂1, l̂2 in the rig's angle convention (angles from the x axis).
  return rig::Vertical2::jacobian_with_lengths(q, p.estimated_lengths[0], p.estimated_lengths[1]);
}

PdRbfOutput pd_rbf_law(const PdRbfParams& p, const Eigen::Vector2d& q, const Eigen::Vector2d& qdot,
                       const Eigen::Vector2d& x_s, const Eigen::Vector2d& x_err, const RbfWeights& w_hat) {
  const Eigen::Matrix2d j_hat = estimated_jacobian(p, q);
  PdRbfOutput out;
  Eigen::Vector2d tau = j_hat.transpose() * p.rotation.transpose() * p.kp * x_err - p.kd * qdot;
  out.weight_rate = RbfWeights::Zero(w_hat.rows(), 2);
  if (p.use_rbf) {
    const Eigen::VectorXd sigma = rbf_activation(p, x_s);
    tau += w_hat.transpose() * sigma;
    const Eigen::Vector2d f = x_err / (1 + x_err.norm());
    const Eigen::Vector2d jinv_f = std::abs(j_hat.determinant()) > kSingularJacobianDet
                                       ? Eigen::Vector2d(j_hat.inverse() * p.rotation.transpose() * f)
                                       : Eigen::Vector2d(j_hat.completeOrthogonalDecomposition().solve(p.rotation.transpose() * f));
    out.weight_rate = -p.kw * sigma * (qdot - p.mu * jinv_f).transpose() -
                      p.kappa * p.kw * x_err.norm() * qdot.norm() * w_hat;
  }
  out.torque = saturate_each(tau, p.torque_limit);
  return out;
}

}  // namespace ctrl
