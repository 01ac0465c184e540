// The controller process without I/O: message structs in, commands out. Every
// output field is a function of the input sequence alone, except
// controller_status_t.step_ns (measured compute time, wall clock).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "controller/laws.hpp"
#include "controller/settings.hpp"
#include "rig/controller_status_t.hpp"
#include "rig/joint_command_t.hpp"
#include "rig/joint_status_t.hpp"
#include "rig/target_t.hpp"
#include "rig/vision_features_t.hpp"

namespace ctrl {

struct ControllerOutput {
  bool has_command = false;          // false while WAITING for the bridge
  rig::joint_command_t command;
  rig::controller_status_t status;
};

struct Counters {
  std::int64_t features = 0, statuses = 0, targets = 0, commands = 0;
  std::int64_t features_gaps = 0;    // VISION_FEATURES seq gaps (lost messages)
  std::int64_t invalid = 0;          // inputs that led to a hold (invalid or stale)
  std::int64_t rejected = 0;         // malformed inputs (wrong sizes/kinds)
  double step_ns_sum = 0;
};

// powercube7: one command per VISION_FEATURES message.
class ArmController {
 public:
  // `model` is required for law "ksom" (and owned here).
  ArmController(const rig::Rig& rig, const ArmSettings& settings, const std::string& law, double kp,
                std::unique_ptr<KsomModel> model);
  void on_status(const rig::joint_status_t& status);
  ControllerOutput on_features(const rig::vision_features_t& features);
  const Counters& counters() const { return counters_; }

 private:
  enum class Hold { none, invalid, stale, no_joints };
  Hold check(const rig::vision_features_t& f) const;

  ArmSettings settings_;
  std::string law_;
  double kp_;
  StereoForwardMap forward_;
  std::unique_ptr<KsomModel> model_;
  std::unique_ptr<KsomServoMap> map_;
  Vec6 ibvs_w_inv_sqrt_;
  std::optional<rig::joint_status_t> status_;
  int winner_ = -1;
  Vec4 integral_ = Vec4::Zero();          // ksom integral action (reset on a hold)
  std::int64_t previous_features_utime_ = -1;
  // Feed-forward estimate of the target's image velocity.
  bool have_previous_target_ = false;
  Vec4 previous_target_ = Vec4::Zero(), target_velocity_ = Vec4::Zero();
  std::int64_t previous_target_utime_ = 0;
  // ibvs-local: (LJ)⁺ at the target, and the target it belongs to.
  bool have_local_ = false;
  Vec4 local_target_ = Vec4::Zero();
  Mat64 local_pinv_ = Mat64::Zero();
  std::int64_t last_features_seq_ = -1;
  std::int64_t seq_ = 0;
  Counters counters_;
};

// vertical2: one command per ARM_STATUS (1 kHz) with the latest features.
class PlanarController {
 public:
  PlanarController(const rig::Rig& rig, const PlanarSettings& settings, const std::string& law);
  void on_features(const rig::vision_features_t& features);
  void on_target(const rig::target_t& target);
  std::optional<ControllerOutput> on_status(const rig::joint_status_t& status);
  const RbfWeights& weights() const { return w_hat_; }
  const Counters& counters() const { return counters_; }

 private:
  PlanarSettings settings_;
  std::string law_;
  Eigen::Vector2d origin_;
  Eigen::Vector2d target_;
  bool have_features_ = false, features_valid_ = false;
  rig::vision_features_t features_;
  Eigen::Vector2d last_valid_x_ = Eigen::Vector2d::Zero();
  std::int64_t last_valid_utime_ = 0;
  std::int64_t last_features_seq_ = -1;
  std::int64_t previous_status_utime_ = -1;
  RbfWeights w_hat_;
  std::int64_t seq_ = 0;
  Counters counters_;
};

}  // namespace ctrl
