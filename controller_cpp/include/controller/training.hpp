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
  // After the paper's run: θ_γ smoothed along the self-motion (smooth_null_space, inside the
  // limits by polish_limit_margin_rad), then A_γ of every node from exploratory moves
  // (polish_model). false: the paper's map alone.
  bool polish = false;
  int polish_null_sweeps = 0;          // smooth_null_space sweeps (0: none)
  double polish_limit_margin_rad = 0;  // the smoothed θ_γ stay this far inside the joint limits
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

struct SmoothStats {
  // node updates over all sweeps; jumped: onto its features from its neighbours' mean;
  // refused: no way onto its features within the limits; never_moved: nodes refused in every sweep
  int moved = 0, jumped = 0, refused = 0, never_moved = 0;
};

// Mean over lattice edges of |N_γ W^{1/2}(θ_γ' − θ_γ)|: how far neighbouring nodes' joints differ
// along the arm's self-motion (N_γ: the null-space projector of the observed image Jacobian at θ_γ).
double null_space_twist(const KsomModel& model, const ForwardMap& forward, double step_rad = 2e-3);
// A redundancy resolution for the trained map, from observations of the forward map only: each
// sweep moves every θ_γ along its self-motion (the null space of the observed image Jacobian)
// by `rate` of the way towards the mean of its lattice neighbours' θ, then back onto the node's
// own features with Newton steps inside [lo, hi]. A node that cannot get there (on another
// branch of the self-motion than its neighbours, or outside the box) starts from its
// neighbours' mean instead; if that fails too it stays. w_γ is not touched; run polish_model
// after it (A_γ belong to the old θ_γ).
SmoothStats smooth_null_space(KsomModel& model, const ForwardMap& forward, const Vec6& lo, const Vec6& hi,
                              int sweeps, double rate = 0.5, double step_rad = 2e-3);

struct TrainingStats {
  std::int64_t patterns = 0, tried = 0;
  double mean_error_last_px = 0;     // mean |u_t − v1| over the last 1 % of the run
  SmoothStats smoothing;             // the polish's null-space smoothing (zero when it did not run)
  double twist_before = 0, twist_after = 0;  // null_space_twist around it
};

// progress(done, total) is called every `report_every` patterns (and at the end).
using TrainingProgress = std::function<void(std::int64_t done, std::int64_t total, const KsomModel& model)>;
KsomModel train_ksom(const StereoForwardMap& forward, const rig::Workspace& workspace,
                     const TrainingSettings& settings, TrainingStats* stats = nullptr,
                     const TrainingProgress& progress = {}, std::int64_t report_every = 0);

}  // namespace ctrl
