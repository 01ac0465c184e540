#include "controller/controller_core.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ctrl {
namespace {

// The servoed joints of each rig (their velocities/torques are what the laws compute).
constexpr int kArmServoed = rig::PowerCube7::kActive;  // joint 7, the roll, is held
constexpr int kPlanarServoed = rig::Vertical2::kActive;
static_assert(Vec6::RowsAtCompileTime == kArmServoed, "the 7-DOF laws are written for joints 1-6");
static_assert(Vec4::RowsAtCompileTime == 4, "stereo features: (u, v) in two cameras");
constexpr int kStereoFeatures = 4, kStereoCameras = 2;

std::int64_t elapsed_ns(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0).count();
}

bool state_allows_motion(const rig::joint_status_t& s) {
  return s.bridge_state == rig::joint_status_t::OK || s.bridge_state == rig::joint_status_t::STARTING ||
         s.bridge_state == rig::joint_status_t::WATCHDOG;
}

int command_joints(const rig::Rig& rig, const std::string& kind, int servoed) {
  if (rig.kind != kind) throw std::invalid_argument("rig " + rig.name + " is a " + rig.kind + ", not a " + kind);
  const int n = static_cast<int>(rig.joints().size());
  if (n < servoed)
    throw std::invalid_argument("rig " + rig.name + " has " + std::to_string(n) + " joints; its laws servo " +
                                std::to_string(servoed));
  return n;
}

rig::controller_status_t make_status(std::int64_t utime, std::int64_t seq, const std::string& law, int8_t state,
                                     std::int64_t features_seq, const Eigen::VectorXd& error) {
  rig::controller_status_t s;
  s.utime = utime;
  s.seq = seq;
  s.law = law;
  s.state = state;
  s.features_seq = features_seq;
  s.n = static_cast<int8_t>(error.size());
  s.error.assign(error.data(), error.data() + error.size());
  s.error_norm_px = error.norm();
  s.winner[0] = s.winner[1] = s.winner[2] = -1;
  s.lyapunov = error.squaredNorm();
  s.step_ns = 0;
  s.rbf_weight_norm = 0;
  return s;
}

void count_gaps(std::int64_t seq, std::int64_t& last_seq, Counters& c) {
  if (last_seq >= 0 && seq > last_seq + 1) c.features_gaps += seq - last_seq - 1;
  last_seq = seq;
}

}  // namespace

// ---------------------------------------------------------------- powercube7

ArmController::ArmController(const rig::Rig& rig, const ArmSettings& settings, std::unique_ptr<KsomModel> model)
    : settings_(settings),
      law_name_(name(settings.law)),
      joints_(command_joints(rig, "powercube7", kArmServoed)),
      law_(make_arm_law(rig, settings, std::move(model))),
      target_velocity_(settings.feed_forward_smoothing, settings.set_point_jump_px_s),
      target_memory_(settings.target_memory_s, settings.target_memory_max_shift_px),
      ksom_(dynamic_cast<const KsomLaw*>(law_.get())) {}

void ArmController::on_status(const rig::joint_status_t& status) {
  ++counters_.statuses;
  if (status.n < kArmServoed || static_cast<int>(status.position.size()) < kArmServoed) {
    ++counters_.rejected;
    return;
  }
  status_ = status;
  if (keeps_history()) joint_history_.add(status.utime, Eigen::Map<const Vec6>(status.position.data()));
}

std::optional<KsomModel> ArmController::refined_model() const {
  if (!ksom_ || !settings_.learn) return std::nullopt;
  return ksom_->refined_model();
}

ArmController::Hold ArmController::check(const rig::vision_features_t& f) const {
  bool valid = f.n == kStereoFeatures && f.n_cameras == kStereoCameras && f.paired;
  for (int c = 0; valid && c < kStereoCameras; ++c) valid = f.ee_valid[c] && f.target_valid[c];
  if (!valid) return Hold::invalid;
  std::int64_t newest = f.source_utime[0];
  for (auto t : f.source_utime) newest = std::max(newest, t);
  if (f.utime - newest > static_cast<std::int64_t>(settings_.stale_after_s * 1e6)) return Hold::stale;
  if (law_->needs_joints() &&
      (!status_ || f.utime - status_->utime > static_cast<std::int64_t>(settings_.status_stale_after_s * 1e6)))
    return Hold::no_joints;
  return Hold::none;
}

ControllerOutput ArmController::on_features(const rig::vision_features_t& features) {
  const auto t0 = std::chrono::steady_clock::now();
  ++counters_.features;
  rig::vision_features_t f = features;
  if (target_memory_.fill(f) > 0) ++counters_.target_remembered;
  count_gaps(f.seq, last_features_seq_, counters_);
  Vec4 u_c = Vec4::Zero(), u_t = Vec4::Zero();
  if (f.n == kStereoFeatures && f.ee.size() == kStereoFeatures && f.target.size() == kStereoFeatures) {
    u_c = Eigen::Map<const Vec4>(f.ee.data());
    u_t = Eigen::Map<const Vec4>(f.target.data());
  }
  ArmStep step;
  std::int8_t state = rig::controller_status_t::SERVOING;
  if (check(f) != Hold::none) {
    ++counters_.invalid;
    state = rig::controller_status_t::HOLDING;
    law_->hold();
    target_velocity_.reset();
  } else {
    step = servo(f, u_c, u_t);
    if (!step.qdot.allFinite()) step.qdot.setZero();
    step.qdot = saturate_uniform(step.qdot, settings_.velocity_limit);
  }
  if (status_ && !state_allows_motion(*status_)) {
    step.qdot.setZero();
    state = rig::controller_status_t::HOLDING;
  }
  return output(f, state, u_t - u_c, step, t0);
}

ArmStep ArmController::servo(const rig::vision_features_t& f, const Vec4& u_c, const Vec4& u_t) {
  const Vec4& velocity = target_velocity_.update(u_t, f.utime);
  if (target_velocity_.jumped()) law_->hold();   // a new set point: the integral of the old one is void
  Vec6 q;
  if (status_) q = Eigen::Map<const Vec6>(status_->position.data());
  std::int64_t image_utime = 0;   // the stereo pair's mean source time
  for (auto t : f.source_utime) image_utime += t / kStereoCameras;
  // Only the refinement and the delay compensation need the joints of the images' time.
  const std::optional<Vec6> q_image = keeps_history() ? joint_history_.at(image_utime) : std::nullopt;
  const ArmStep step = law_->step({f.utime, u_c, u_t, settings_.feed_forward ? velocity : Vec4::Zero(),
                                   status_ ? &q : nullptr, status_ ? status_->utime : 0, image_utime,
                                   q_image ? &*q_image : nullptr});
  if (ksom_) {
    counters_.refinements = ksom_->refinements();
    counters_.refinements_refused = ksom_->refusals();
  }
  return step;
}

ControllerOutput ArmController::output(const rig::vision_features_t& f, std::int8_t state, const Vec4& error,
                                       const ArmStep& step, std::chrono::steady_clock::time_point t0) {
  ControllerOutput out;
  out.status = make_status(f.utime, seq_, law_name_, state, f.seq, error);
  if (status_) {
    out.has_command = true;
    rig::joint_command_t& c = out.command;
    c.utime = f.utime;
    c.seq = seq_;
    c.session = status_->session;
    c.features_seq = f.seq;
    c.mode = rig::joint_command_t::VELOCITY;
    c.n = static_cast<std::int8_t>(joints_);
    c.value.assign(joints_, 0.0);  // the joints beyond the servoed ones (joint 7, the roll) held
    for (int i = 0; i < kArmServoed; ++i) c.value[i] = step.qdot[i];
    ++counters_.commands;
  } else {
    out.status.state = rig::controller_status_t::WAITING;
  }
  ++seq_;
  for (int i = 0; i < 3; ++i) out.status.winner[i] = step.winner[i];
  out.status.step_ns = elapsed_ns(t0);
  counters_.step_ns_sum += out.status.step_ns;
  return out;
}

// ----------------------------------------------------------------- vertical2

PlanarController::PlanarController(const rig::Rig& rig, const PlanarSettings& settings)
    : settings_(settings),
      law_name_(name(settings.law)),
      joints_(command_joints(rig, "vertical2", kPlanarServoed)),
      law_(make_planar_law(settings.law, settings.params)),
      origin_(rig.image_origin),
      target_(settings.default_target_px) {}

void PlanarController::on_features(const rig::vision_features_t& f) {
  ++counters_.features;
  count_gaps(f.seq, last_features_seq_, counters_);
  features_valid_ = f.n == 2 && f.ee.size() == 2 && !f.ee_valid.empty() && f.ee_valid[0];
  if (features_valid_) {
    last_valid_x_ = Eigen::Vector2d(f.ee[0], f.ee[1]) - origin_;
    last_valid_utime_ = f.utime;
  } else {
    ++counters_.invalid;
  }
}

void PlanarController::on_target(const rig::target_t& t) {
  ++counters_.targets;
  if (t.kind != rig::target_t::IMAGE || t.n != 2 || t.value.size() != 2) {
    ++counters_.rejected;
    return;
  }
  target_ = {t.value[0], t.value[1]};
}

std::optional<ControllerOutput> PlanarController::on_status(const rig::joint_status_t& s) {
  const auto t0 = std::chrono::steady_clock::now();
  ++counters_.statuses;
  if (s.n < kPlanarServoed || s.position.size() < kPlanarServoed || s.velocity.size() < kPlanarServoed) {
    ++counters_.rejected;
    return std::nullopt;
  }
  const double dt = previous_status_utime_ < 0
                        ? 0.0
                        : std::clamp((s.utime - previous_status_utime_) * 1e-6, 0.0, settings_.max_dt_s);
  previous_status_utime_ = s.utime;
  if (last_valid_utime_ == 0 && !features_valid_) return std::nullopt;  // WAITING: no valid features yet

  const Eigen::Vector2d error = target_ - last_valid_x_;
  std::int8_t state = rig::controller_status_t::SERVOING;
  Eigen::Vector2d tau = torque(s, error, dt, state);
  if (!tau.allFinite()) tau.setZero();
  if (!state_allows_motion(s)) state = rig::controller_status_t::HOLDING;
  return output(s, state, error, tau, t0);
}

Eigen::Vector2d PlanarController::torque(const rig::joint_status_t& s, const Eigen::Vector2d& error, double dt,
                                         std::int8_t& state) {
  PlanarSample x{{s.position[0], s.position[1]}, {s.velocity[0], s.velocity[1]}, last_valid_x_, error};
  const double age = (s.utime - last_valid_utime_) * 1e-6;
  if (features_valid_ && age <= settings_.stale_after_s) return law_->servo(x, dt);
  // Hold: PD on the last valid error, decaying, plus the frozen RBF gravity estimate.
  ++counters_.invalid;
  state = rig::controller_status_t::HOLDING;
  x.error = error * std::exp(-std::max(0.0, age) / settings_.hold_decay_s);
  return law_->hold(x);
}

ControllerOutput PlanarController::output(const rig::joint_status_t& s, std::int8_t state,
                                          const Eigen::Vector2d& error, const Eigen::Vector2d& tau,
                                          std::chrono::steady_clock::time_point t0) {
  ControllerOutput out;
  out.has_command = true;
  rig::joint_command_t& c = out.command;
  c.utime = s.utime;
  c.seq = seq_;
  c.session = s.session;
  c.features_seq = s.seq;  // the 2-DOF loop answers ARM_STATUS; the features used are in the status
  c.mode = rig::joint_command_t::TORQUE;
  c.n = static_cast<std::int8_t>(joints_);
  c.value.assign(joints_, 0.0);
  for (int i = 0; i < kPlanarServoed; ++i) c.value[i] = tau[i];
  out.status = make_status(s.utime, seq_, law_name_, state, last_features_seq_, error);
  out.status.rbf_weight_norm = law_->adaptation_norm();
  ++seq_;
  ++counters_.commands;
  out.status.step_ns = elapsed_ns(t0);
  counters_.step_ns_sum += out.status.step_ns;
  return out;
}

}  // namespace ctrl
