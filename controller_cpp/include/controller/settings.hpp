// config/controller.yaml, parsed into plain structs (throws rig::ConfigError).
#pragma once

#include <string>

#include "controller/law_names.hpp"
#include "controller/laws.hpp"
#include "controller/training.hpp"
#include "rig_common/config.hpp"

namespace ctrl {

struct ArmSettings {           // powercube7
  ArmLawKind law = ArmLawKind::ksom;
  std::string model_path;      // absolute
  double kp = 1.0, kp_paper = 0.05;
  bool feed_forward = false;
  double feed_forward_smoothing = 0.3;
  double stale_after_s = 0.5, status_stale_after_s = 0.5;
  Vec6 velocity_limit = Vec6::Ones();   // rad/s, joints 1-6
  TrainingSettings training;             // lattice, weights, schedule, seed
  int snapshot_every = 200;
  double servo_sigma = 0.5;
  KsomServoOptions servo;                // issue 14: continuous map, null-space pull (default: paper-literal)
  Vec6 ibvs_weights = Vec6::Ones();
  double relinearize_px = 1.0;
};

struct PlanarSettings {        // vertical2
  PlanarLawKind law = PlanarLawKind::pd_rbf;
  Eigen::Vector2d default_target_px{80, 15};
  double stale_after_s = 0.1, hold_decay_s = 0.5, max_dt_s = 0.01;
  PdRbfParams params;          // torque limits, R and the RBF filled in from the rig
};

ArmSettings load_arm_settings(const rig::Rig& rig, const YAML::Node& section);
PlanarSettings load_planar_settings(const rig::Rig& rig, const YAML::Node& section);
// Paths in config are relative to the repository root.
std::string resolve_path(const std::string& path);
// One line naming the ksom law's options ("paper-literal" or the remedies on).
std::string describe(const KsomServoOptions& options);

}  // namespace ctrl
