// config/controller.yaml, parsed into plain structs (throws rig::ConfigError).
#pragma once

#include <string>

#include "controller/law_names.hpp"
#include "controller/laws.hpp"
#include "controller/training.hpp"
#include "rig_common/config.hpp"

namespace ctrl {

// Every number here comes from config/controller.yaml (and config/rigs): the
// loaders require each key the file holds, so nothing below has a default of its own.
struct ArmSettings {           // powercube7
  ArmLawKind law = ArmLawKind::ksom;
  double kp = 0, kp_paper = 0;           // s⁻¹
  double ksom_kp = 0;                    // s⁻¹, the configured ksom law's gain (ksom.servo.kp; kp: --ksom-paper)
  bool feed_forward = false;
  double feed_forward_smoothing = 0;
  double set_point_jump_px_s = 0;        // a target image speed above this is a jump to a new set point
  double stale_after_s = 0, status_stale_after_s = 0;
  double target_memory_s = 0;         // a camera's last target sighting stands in for this long
  double target_memory_max_shift_px = 0;  // ... while the other camera's target moved at most this far
  Vec6 velocity_limit = Vec6::Zero();    // rad/s, joints 1-6
  TrainingSettings training;             // lattice, weights, schedule, seed
  int snapshot_every = 0;
  double servo_sigma = 0;
  KsomServoOptions servo;                // issue 14: continuous map, null-space pull
  // On-line refinement of the map (controller --learn FILE; off otherwise).
  bool learn = false;
  KsomRefineSettings refine;
  double learn_max_span_s = 0;           // a measured pair spans at most this (else re-anchored)
  Vec6 ibvs_weights = Vec6::Zero();
  double relinearize_px = 0;
};

struct PlanarSettings {        // vertical2
  PlanarLawKind law = PlanarLawKind::pd_rbf;
  Eigen::Vector2d default_target_px = Eigen::Vector2d::Zero();
  double stale_after_s = 0, hold_decay_s = 0, max_dt_s = 0;
  PdRbfParams params;          // torque limits and R from the rig, the rest from config
};

ArmSettings load_arm_settings(const rig::Rig& rig, const YAML::Node& section);
PlanarSettings load_planar_settings(const rig::Rig& rig, const YAML::Node& section);
// One line naming the ksom law's options ("paper-literal" or the remedies on).
std::string describe(const KsomServoOptions& options);

}  // namespace ctrl
