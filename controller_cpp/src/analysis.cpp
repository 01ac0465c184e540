#include "controller/analysis.hpp"

#include <algorithm>

#include "controller/laws.hpp"
#include "controller/prng.hpp"

namespace ctrl {

int centre_node(const Lattice& l) { return l.index(l.nx / 2, l.ny / 2, l.nz / 2); }

Eigen::Vector4cd node_eigenvalues(const KsomModel& model, const StereoForwardMap& forward, int node,
                                  double sigma) {
  const Mat64 inv = model.w_inv_sqrt().asDiagonal() * blended_a(model, node, sigma);
  const Eigen::Matrix4d m = forward.image_jacobian(model.theta[node]) * inv;
  Eigen::Vector4cd ev = Eigen::EigenSolver<Eigen::Matrix4d>(m, false).eigenvalues();
  std::sort(ev.data(), ev.data() + 4, [](const auto& a, const auto& b) {
    return a.real() < b.real() || (a.real() == b.real() && a.imag() < b.imag());
  });
  return ev;
}

Eigen::Vector3d triangulate(const StereoForwardMap& forward, const Vec4& u, const Eigen::Vector3d& start) {
  Eigen::Vector3d p = start;
  for (int it = 0; it < 20; ++it) {
    const Vec4 e = u - forward.project(p);
    Eigen::Matrix<double, 4, 3> j;
    j.topRows<2>() = forward.cameras()[0].project_jacobian(p);
    j.bottomRows<2>() = forward.cameras()[1].project_jacobian(p);
    const Eigen::Vector3d step = (j.transpose() * j).ldlt().solve(j.transpose() * e);
    p += step;
    if (step.norm() < 1e-12) break;
  }
  return p;
}

CentreError centre_error(const KsomModel& model, const StereoForwardMap& forward, int node, double sigma) {
  const Vec6 wis = model.w_inv_sqrt();
  const Vec6 lo = joint_min(forward.robot()), hi = joint_max(forward.robot());
  const Vec4& u = model.w[node];
  const auto c = model.lattice.coords(node);
  double s = 0;
  Vec6 theta0 = Vec6::Zero();
  for (int idx = 0; idx < model.size(); ++idx) {
    const auto g = model.lattice.coords(idx);
    const double d2 = (g[0] - c[0]) * (g[0] - c[0]) + (g[1] - c[1]) * (g[1] - c[1]) + (g[2] - c[2]) * (g[2] - c[2]);
    const double h = std::exp(-d2 / (2 * sigma * sigma));
    if (h < 1e-6) continue;
    s += h;
    theta0 += h * (model.theta[idx] + wis.cwiseProduct(model.A[idx] * (u - model.w[idx])));
  }
  theta0 = (theta0 / s).cwiseMax(lo).cwiseMin(hi);
  const Vec4 v0 = forward(theta0);
  const Vec6 theta1 = (theta0 + wis.asDiagonal() * blended_a(model, node, sigma) * (u - v0)).cwiseMax(lo).cwiseMin(hi);
  CentreError out;
  out.coarse_px = (u - v0).norm();
  out.fine_px = (u - forward(theta1)).norm();
  const Eigen::Vector3d target = triangulate(forward, u, tip_position(forward.robot(), theta1));
  out.fine_mm = 1000 * (tip_position(forward.robot(), theta1) - target).norm();
  return out;
}

Vec6 joints_for_point(const StereoForwardMap& forward, const Eigen::Vector3d& p, const Vec6& seed) {
  const auto& robot = forward.robot();
  const Vec6 lo = joint_min(robot), hi = joint_max(robot);
  Vec6 q = seed;
  for (int it = 0; it < 200; ++it) {
    const Eigen::Vector3d e = p - tip_position(robot, q);
    if (e.norm() < 1e-12) break;
    const Eigen::VectorXd qx = q;
    const rig::Matrix36d j = robot.jacobian(qx);
    const Eigen::Matrix3d a = j * j.transpose() + 1e-4 * Eigen::Matrix3d::Identity();
    q = (q + j.transpose() * a.ldlt().solve(e)).cwiseMax(lo).cwiseMin(hi);
  }
  return q;
}

ServoRun run_servo(const StereoForwardMap& forward, const Vec6& q0,
                   const std::function<Eigen::Vector3d(double t)>& target_point, const VelocityLaw& law,
                   double dt, int steps, const PlantOptions& plant) {
  const auto& robot = forward.robot();
  const Vec6 lo = joint_min(robot), hi = joint_max(robot);
  Vec6 vmax;
  for (int i = 0; i < 6; ++i) vmax[i] = robot.joints[i].max_velocity;
  Prng noise(plant.seed);
  ServoRun run;
  run.q.reserve(steps);
  Vec6 q = q0;
  for (int k = 0; k < steps; ++k) {
    const double t = k * dt;
    const Eigen::Vector3d pt = target_point(t);
    // The target LED is in the same (late) image as the tip.
    const double t_image = std::max(0.0, t - plant.delay_s);
    Vec4 u_t = forward.project(target_point(t_image));
    const Vec4 udot_t = (forward.project(target_point(t_image + dt)) - u_t) / dt;
    run.q.push_back(q);
    // Joints of the image: q(t − delay), linear between the steps (constant velocity per step).
    const double back = plant.delay_s / dt;
    const int whole = static_cast<int>(std::floor(back));
    const double frac = back - whole;
    auto q_at = [&](int i) { return run.q[std::clamp(i, 0, k)]; };
    const Vec6 q_seen = (1 - frac) * q_at(k - whole) + frac * q_at(k - whole - 1);
    Vec4 u_c = forward(q_seen);
    if (plant.noise_px > 0)
      for (int i = 0; i < 4; ++i) {
        u_c[i] += plant.noise_px * noise.normal();
        u_t[i] += plant.noise_px * noise.normal();
      }
    run.u_seen.push_back(u_c);
    run.error_px.push_back((forward.project(pt) - forward(q)).norm());
    run.error_mm.push_back(1000 * (pt - tip_position(robot, q)).norm());
    const Vec6 qdot = saturate_uniform(law(q, u_c, u_t, udot_t), vmax);
    const Vec6 q_next = (q + qdot * dt).cwiseMax(lo).cwiseMin(hi);
    run.travel += (q_next - q).cwiseAbs();
    q = q_next;
  }
  run.q_final = q;
  return run;
}

std::vector<DiagnosisRow> diagnose(const StereoForwardMap& forward, const KsomServoMap& map,
                                   const KsomServoOptions& options, const ServoRun& run) {
  std::vector<DiagnosisRow> rows;
  const Vec6 wis = map.model().w_inv_sqrt();
  auto inverse_error = [&](const Vec6& q, const Mat64& a) {
    const Mat46 lj = forward.image_jacobian(q);
    const Eigen::Matrix4d p = lj * weighted_pseudo_inverse(lj, wis);
    // On the image motions the arm can make (range of LJ): (LJ·Ā − I)·P = LJ·Ā·P − P.
    return Eigen::JacobiSVD<Eigen::Matrix4d>(lj * a * p - p).singularValues()[0];
  };
  int previous = -1;
  Mat64 a_previous = Mat64::Zero();
  KsomBlend b;
  for (size_t k = 0; k < run.q.size(); ++k) {
    DiagnosisRow r;
    r.error_px = run.error_px[k];
    r.error_mm = run.error_mm[k];
    map.blend(run.u_seen[k], previous, options, b, true);
    r.winner = b.winner;
    r.inverse_error_actual = inverse_error(run.q[k], b.A);
    r.inverse_error_node = inverse_error(map.model().theta[b.winner], b.A);
    r.drift_rad = (run.q[k] - b.theta_map).norm();
    if (previous >= 0 && b.winner != previous) r.a_jump = (b.A - a_previous).norm() / std::max(1e-300, a_previous.norm());
    previous = b.winner;
    a_previous = b.A;
    rows.push_back(r);
  }
  return rows;
}

}  // namespace ctrl
