#include "controller/training.hpp"

namespace ctrl {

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
  if (stats) {
    stats->patterns = n;
    stats->tried = targets.tried();
    stats->mean_error_last_px = tail_sum / double(n - tail_start);
  }
  return model;
}

}  // namespace ctrl
