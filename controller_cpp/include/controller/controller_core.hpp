// The controller process without I/O: message structs in, commands out. Every
// output field is a function of the input sequence alone, except
// controller_status_t.step_ns (measured compute time, wall clock).
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "controller/arm_laws.hpp"
#include "controller/joint_history.hpp"
#include "controller/law_names.hpp"
#include "controller/planar_laws.hpp"
#include "controller/settings.hpp"
#include "controller/target_memory.hpp"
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
  std::int64_t target_remembered = 0;  // steps servoed on a camera's last target sighting
  std::int64_t rejected = 0;         // malformed inputs (wrong sizes/kinds)
  std::int64_t refinements = 0, refinements_refused = 0;  // ksom --learn: accepted / refused updates
  double step_ns_sum = 0;
};

// powercube7: one command per VISION_FEATURES message.
class ArmController {
 public:
  // The law and its gains are settings.law, settings.kp (after any command-line
  // override); `model` is required for law ksom (and owned by it).
  ArmController(const rig::Rig& rig, const ArmSettings& settings, std::unique_ptr<KsomModel> model = nullptr);
  void on_status(const rig::joint_status_t& status);
  ControllerOutput on_features(const rig::vision_features_t& features);
  const Counters& counters() const { return counters_; }
  // ksom with learning on: the model with its refined servo map (none for another law).
  std::optional<KsomModel> refined_model() const;

 private:
  enum class Hold { none, invalid, stale, no_joints };
  Hold check(const rig::vision_features_t& f) const;
  ArmStep servo(const rig::vision_features_t& f, const Vec4& u_c, const Vec4& u_t);
  ControllerOutput output(const rig::vision_features_t& f, std::int8_t state, const Vec4& error, const ArmStep& step,
                          std::chrono::steady_clock::time_point t0);

  ArmSettings settings_;
  std::string law_name_;
  int joints_;                        // joints in a command (the rig's; the last ones held)
  std::unique_ptr<ArmLaw> law_;
  TargetVelocity target_velocity_;
  TargetMemory target_memory_;
  const KsomLaw* ksom_;               // law_ when it is the ksom law, else nullptr
  std::optional<rig::joint_status_t> status_;
  JointHistory joint_history_;       // ARM_STATUS joints by utime, kept only when keeps_history()
  bool keeps_history() const { return settings_.learn || (ksom_ && settings_.servo.delay_compensation); }
  std::int64_t last_features_seq_ = -1;
  std::int64_t seq_ = 0;
  Counters counters_;
};

// vertical2: one command per ARM_STATUS (1 kHz) with the latest features.
class PlanarController {
 public:
  PlanarController(const rig::Rig& rig, const PlanarSettings& settings);  // the law is settings.law
  void on_features(const rig::vision_features_t& features);
  void on_target(const rig::target_t& target);
  std::optional<ControllerOutput> on_status(const rig::joint_status_t& status);
  const PlanarLaw& law() const { return *law_; }
  const Counters& counters() const { return counters_; }

 private:
  // The law's torque, or the hold's (stale or invalid features; sets `state`).
  Eigen::Vector2d torque(const rig::joint_status_t& s, const Eigen::Vector2d& error, double dt, std::int8_t& state);
  ControllerOutput output(const rig::joint_status_t& s, std::int8_t state, const Eigen::Vector2d& error,
                          const Eigen::Vector2d& tau, std::chrono::steady_clock::time_point t0);

  PlanarSettings settings_;
  std::string law_name_;
  int joints_;
  std::unique_ptr<PlanarLaw> law_;
  Eigen::Vector2d origin_;
  Eigen::Vector2d target_;
  bool features_valid_ = false;
  Eigen::Vector2d last_valid_x_ = Eigen::Vector2d::Zero();
  std::int64_t last_valid_utime_ = 0;
  std::int64_t last_features_seq_ = -1;
  std::int64_t previous_status_utime_ = -1;
  std::int64_t seq_ = 0;
  Counters counters_;
};

}  // namespace ctrl
