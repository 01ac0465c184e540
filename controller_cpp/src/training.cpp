#include "controller/training.hpp"

#include <stdexcept>

#include "controller/truncated_pinv.hpp"

namespace ctrl {

PolishStats polish_model(KsomModel& model, const ForwardMap& forward, double step_rad) {
  if (!(step_rad > 0)) throw std::invalid_argument("polish: step_rad must be > 0");
  const Vec6 w_inv_sqrt = model.w_inv_sqrt();
  PolishStats stats;
  for (int idx = 0; idx < model.size(); ++idx) {
    ++stats.nodes;
    const Vec6& theta = model.theta[idx];
    Eigen::Matrix<double, 4, 6> m;
    for (int j = 0; j < 6; ++j) {
      Vec6 d = Vec6::Zero();
      d[j] = step_rad * w_inv_sqrt[j];
      m.col(j) = (forward(theta + d) - forward(theta - d)) / (2 * step_rad);
    }
    if (!m.allFinite()) {
      ++stats.skipped;
      continue;
    }
    const Eigen::JacobiSVD<Eigen::Matrix<double, 4, 6>> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
    model.A[idx] = truncated_pseudo_inverse(svd, 3);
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
  if (settings.polish) polish_model(model, forward);
  if (stats) {
    stats->patterns = n;
    stats->tried = targets.tried();
    stats->mean_error_last_px = tail_sum / double(n - tail_start);
  }
  return model;
}

}  // namespace ctrl
