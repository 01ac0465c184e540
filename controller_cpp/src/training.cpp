#include "controller/training.hpp"

#include <algorithm>
#include <stdexcept>
#include <vector>

#include "controller/truncated_pinv.hpp"

namespace ctrl {

namespace {

// The observed 4×6 image Jacobian in W^{-1/2}-scaled joint space at θ (central differences).
Eigen::Matrix<double, 4, 6> observed_scaled_jacobian(const ForwardMap& forward, const Vec6& theta,
                                                      const Vec6& w_inv_sqrt, double step_rad) {
  Eigen::Matrix<double, 4, 6> m;
  for (int j = 0; j < 6; ++j) {
    Vec6 d = Vec6::Zero();
    d[j] = step_rad * w_inv_sqrt[j];
    m.col(j) = (forward(theta + d) - forward(theta - d)) / (2 * step_rad);
  }
  return m;
}

Mat64 rank3_pseudo_inverse(const Eigen::Matrix<double, 4, 6>& m) {
  const Eigen::JacobiSVD<Eigen::Matrix<double, 4, 6>> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return truncated_pseudo_inverse(svd, 3);
}

std::vector<int> lattice_neighbours(const Lattice& l, int idx) {
  const auto c = l.coords(idx);
  std::vector<int> out;
  const int n[3] = {l.nx, l.ny, l.nz};
  for (int axis = 0; axis < 3; ++axis)
    for (int s : {-1, 1}) {
      auto d = c;
      d[axis] += s;
      if (d[axis] >= 0 && d[axis] < n[axis]) out.push_back(l.index(d[0], d[1], d[2]));
    }
  return out;
}

// Newton steps from `theta` onto `features` (rank-3 W-metric steps, clamped to [lo, hi]); false when
// it does not get within tol_px. The first steps use `chord` (a pseudo-inverse taken nearby) when
// given, the rest the observed Jacobian where they are.
bool onto_features(const ForwardMap& forward, const Vec4& features, const Vec6& lo, const Vec6& hi,
                   const Vec6& w_inv_sqrt, double step_rad, int iterations, double tol_px, Vec6& theta,
                   const Mat64* chord = nullptr, int chord_iterations = 0) {
  for (int it = 0; it <= iterations; ++it) {
    theta = theta.cwiseMax(lo).cwiseMin(hi);
    const Vec4 f = forward(theta);
    if (!f.allFinite()) return false;
    if ((f - features).norm() <= tol_px) return true;
    if (it == iterations) break;
    if (chord && it < chord_iterations) {
      theta += w_inv_sqrt.cwiseProduct(*chord * (features - f));
      continue;
    }
    const auto m = observed_scaled_jacobian(forward, theta, w_inv_sqrt, step_rad);
    if (!m.allFinite()) return false;
    theta += w_inv_sqrt.cwiseProduct(rank3_pseudo_inverse(m) * (features - f));
  }
  return false;
}

}  // namespace

double null_space_twist(const KsomModel& model, const ForwardMap& forward, double step_rad) {
  const Vec6 w_inv_sqrt = model.w_inv_sqrt(), w_sqrt = model.weights.cwiseSqrt();
  double sum = 0;
  int edges = 0;
  for (int idx = 0; idx < model.size(); ++idx) {
    const auto m = observed_scaled_jacobian(forward, model.theta[idx], w_inv_sqrt, step_rad);
    if (!m.allFinite()) continue;
    const Mat66 null = Mat66::Identity() - rank3_pseudo_inverse(m) * m;
    for (int nb : lattice_neighbours(model.lattice, idx)) {
      sum += (null * w_sqrt.cwiseProduct(model.theta[nb] - model.theta[idx])).norm();
      ++edges;
    }
  }
  return edges ? sum / edges : 0;
}

SmoothStats smooth_null_space(KsomModel& model, const ForwardMap& forward, const Vec6& lo, const Vec6& hi,
                              int sweeps, double rate, double step_rad) {
  if (sweeps < 0) throw std::invalid_argument("null-space smoothing: sweeps must be >= 0");
  if (!(rate > 0 && rate <= 1)) throw std::invalid_argument("null-space smoothing: rate must be in (0, 1]");
  if (!(step_rad > 0)) throw std::invalid_argument("null-space smoothing: step_rad must be > 0");
  if ((lo.array() >= hi.array()).any()) throw std::invalid_argument("null-space smoothing: empty joint box");
  const Vec6 w_inv_sqrt = model.w_inv_sqrt(), w_sqrt = model.weights.cwiseSqrt();
  constexpr double tol_px = 0.05;
  SmoothStats stats;
  std::vector<bool> moved(model.size(), false);
  // Each node keeps the features it was trained to: tolerances must not add up over the sweeps.
  std::vector<Vec4> features(model.size());
  for (int idx = 0; idx < model.size(); ++idx) features[idx] = forward(model.theta[idx]);
  for (int sweep = 0; sweep < sweeps; ++sweep) {
    const std::vector<Vec6> before = model.theta;
    for (int idx = 0; idx < model.size(); ++idx) {
      const Vec6& theta = before[idx];
      const auto m = observed_scaled_jacobian(forward, theta, w_inv_sqrt, step_rad);
      if (!m.allFinite() || !features[idx].allFinite()) {
        ++stats.refused;
        continue;
      }
      const Mat64 pinv = rank3_pseudo_inverse(m);
      const Mat66 null = Mat66::Identity() - pinv * m;
      Vec6 mean = Vec6::Zero();
      const auto nbs = lattice_neighbours(model.lattice, idx);
      for (int nb : nbs) mean += before[nb];
      mean /= double(nbs.size());
      Vec6 next = theta + w_inv_sqrt.cwiseProduct(rate * null * w_sqrt.cwiseProduct(mean - theta));
      if (onto_features(forward, features[idx], lo, hi, w_inv_sqrt, step_rad, 4, tol_px, next, &pinv, 2)) {
        model.theta[idx] = next;
        moved[idx] = true;
        ++stats.moved;
        continue;
      }
      // A node on another branch of the self-motion than its neighbours (or outside the limits):
      // start from the neighbours' mean instead.
      next = mean;
      if (onto_features(forward, features[idx], lo, hi, w_inv_sqrt, step_rad, 8, tol_px, next)) {
        model.theta[idx] = next;
        moved[idx] = true;
        ++stats.jumped;
        continue;
      }
      ++stats.refused;
    }
  }
  stats.never_moved = int(std::count(moved.begin(), moved.end(), false));
  return stats;
}

PolishStats polish_model(KsomModel& model, const ForwardMap& forward, double step_rad) {
  if (!(step_rad > 0)) throw std::invalid_argument("polish: step_rad must be > 0");
  const Vec6 w_inv_sqrt = model.w_inv_sqrt();
  PolishStats stats;
  for (int idx = 0; idx < model.size(); ++idx) {
    ++stats.nodes;
    const auto m = observed_scaled_jacobian(forward, model.theta[idx], w_inv_sqrt, step_rad);
    if (!m.allFinite()) {
      ++stats.skipped;
      continue;
    }
    model.A[idx] = rank3_pseudo_inverse(m);
  }
  return stats;
}

KsomModel train_ksom(const StereoForwardMap& forward, const rig::Workspace& workspace,
                     const TrainingSettings& settings, TrainingStats* stats,
                     const TrainingProgress& progress, std::int64_t report_every) {
  const rig::PowerCube7& robot = forward.robot();
  const Vec6 lo = joint_min(robot), hi = joint_max(robot);
  InitSettings init = settings.init;
  if (settings.theta_init == "mid")
    init.theta_centre = (lo + hi) / 2;
  else if (settings.theta_init == "home")
    init.theta_centre = robot.home.head<6>();
  else
    throw std::invalid_argument("theta_init must be 'mid' or 'home', not '" + settings.theta_init + "'");

  Prng prng(settings.seed);
  KsomModel model = initial_model(
      settings.lattice, settings.weights, init,
      [&](int i, int j, int k) { return workspace_grid_features(forward, workspace, settings.lattice, i, j, k); },
      prng);
  PatternGenerator targets(forward, workspace, settings.seed + 1, settings.margin_px);
  KsomTrainer trainer(model, forward, lo, hi, settings.schedule);

  const std::int64_t n = settings.patterns;
  const std::int64_t tail_start = n - std::max<std::int64_t>(1, n / 100);
  double tail_sum = 0;
  for (std::int64_t t = 0; t < n; ++t) {
    const StepResult r = trainer.step(targets.next(), n > 1 ? double(t) / double(n - 1) : 1.0);
    if (t >= tail_start) tail_sum += r.error_px;
    if (progress && report_every > 0 && ((t + 1) % report_every == 0 || t + 1 == n)) progress(t + 1, n, model);
  }
  SmoothStats smoothing;
  double twist_before = 0, twist_after = 0;
  if (settings.polish && settings.polish_null_sweeps > 0) {
    const double margin = settings.polish_limit_margin_rad;
    twist_before = null_space_twist(model, forward);
    smoothing = smooth_null_space(model, forward, lo.array() + margin, hi.array() - margin, settings.polish_null_sweeps);
    twist_after = null_space_twist(model, forward);
  }
  if (settings.polish) polish_model(model, forward);
  if (stats) {
    stats->smoothing = smoothing;
    stats->twist_before = twist_before;
    stats->twist_after = twist_after;
    stats->patterns = n;
    stats->tried = targets.tried();
    stats->mean_error_last_px = tail_sum / double(n - tail_start);
  }
  return model;
}

}  // namespace ctrl
