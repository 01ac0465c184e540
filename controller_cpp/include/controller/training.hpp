// A whole KSOM training run: initial lattice, generated targets, the schedule.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "controller/ksom.hpp"
#include "controller/stereo_model.hpp"

namespace ctrl {

struct TrainingSettings {
  Lattice lattice;
  Vec6 weights = Vec6::Ones();
  TrainingSchedule schedule;
  InitSettings init;                 // theta_centre is set from `theta_init`
  std::string theta_init = "mid";    // "mid": middle of the joint ranges; "home": the rig's home pose
  std::int64_t patterns = 500000;
  std::uint64_t seed = 1;            // initial lattice; the targets use seed + 1
  double margin_px = 2;              // target must be this far inside both images
  // After the paper's run: A_γ of every node from exploratory moves (polish_model). false: the
  // paper's map alone.
  bool polish = false;
};

struct PolishStats {
  int nodes = 0, skipped = 0;        // skipped (left as trained): a probe's features were not finite
};

// Training-time exploration at each node, as uncalibrated visual servoing estimates its first
// Jacobian (Jägersand; Hosoda & Asada): observe the features while moving each joint in turn
// by ±step_rad (in W^{-1/2}-scaled joint space) from θ_γ, fit the 4×6 scaled image Jacobian
// from the observed differences, and set A_γ to its rank-3 pseudo-inverse — the W-metric
// minimum-norm inverse the paper's Eq. 27 converges to, at the node's own joints. θ_γ and w_γ
// stay as trained. Only observations of the forward map, as the paper's training uses.
PolishStats polish_model(KsomModel& model, const ForwardMap& forward, double step_rad = 2e-3);

struct TrainingStats {
  std::int64_t patterns = 0, tried = 0;
  double mean_error_last_px = 0;     // mean |u_t − v1| over the last 1 % of the run
};

// progress(done, total) is called every `report_every` patterns (and at the end).
using TrainingProgress = std::function<void(std::int64_t done, std::int64_t total, const KsomModel& model)>;
KsomModel train_ksom(const StereoForwardMap& forward, const rig::Workspace& workspace,
                     const TrainingSettings& settings, TrainingStats* stats = nullptr,
                     const TrainingProgress& progress = {}, std::int64_t report_every = 0);

}  // namespace ctrl
