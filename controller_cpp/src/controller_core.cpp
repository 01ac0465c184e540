#include "controller/controller_core.hpp"

#include <chrono>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ctrl {
namespace {

std::int64_t elapsed_ns(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0).count();
}

bool state_allows_motion(const rig::joint_status_t& s) {
  return s.bridge_state == rig::joint_status_t::OK || s.bridge_state == rig::joint_status_t::STARTING ||
         s.bridge_state == rig::joint_status_t::WATCHDOG;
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

}  // namespace

// ---------------------------------------------------------------- powercube7

ArmController::ArmController(const rig::Rig& rig, const ArmSettings& settings, const std::string& law, double kp,
                             std::unique_ptr<KsomModel> model)
    : settings_(settings), law_(law), kp_(kp), forward_(rig.powercube7, rig.cameras), model_(std::move(model)),
      ibvs_w_inv_sqrt_(settings.ibvs_weights.cwiseSqrt().cwiseInverse()) {
  if (law_ == "ksom") {
    if (!model_) throw std::invalid_argument("law ksom needs a trained model");
    map_ = std::make_unique<KsomServoMap>(*model_, settings_.servo_sigma, settings_.servo.null_rank);
  } else if (law_ != "ibvs-global" && law_ != "ibvs-local") {
    throw std::invalid_argument("powercube7 laws are ksom, ibvs-global, ibvs-local; not '" + law_ + "'");
  }
}

void ArmController::on_status(const rig::joint_status_t& status) {
  ++counters_.statuses;
  if (status.n < 6 || static_cast<int>(status.position.size()) < 6) {
    ++counters_.rejected;
    return;
  }
  status_ = status;
}

ArmController::Hold ArmController::check(const rig::vision_features_t& f) const {
  bool valid = f.n == 4 && f.n_cameras == 2 && f.paired;
  for (int c = 0; valid && c < 2; ++c) valid = f.ee_valid[c] && f.target_valid[c];
  if (!valid) return Hold::invalid;
  std::int64_t newest = f.source_utime[0];
  for (auto t : f.source_utime) newest = std::max(newest, t);
  if (f.utime - newest > static_cast<std::int64_t>(settings_.stale_after_s * 1e6)) return Hold::stale;
  // ibvs needs the joints, and so does the ksom law's null-space pull.
  const bool needs_joints = law_ != "ksom" || settings_.servo.null_gain > 0;
  if (needs_joints &&
      (!status_ || f.utime - status_->utime > static_cast<std::int64_t>(settings_.status_stale_after_s * 1e6)))
    return Hold::no_joints;
  return Hold::none;
}

ControllerOutput ArmController::on_features(const rig::vision_features_t& f) {
  const auto t0 = std::chrono::steady_clock::now();
  ++counters_.features;
  if (last_features_seq_ >= 0 && f.seq > last_features_seq_ + 1) counters_.features_gaps += f.seq - last_features_seq_ - 1;
  last_features_seq_ = f.seq;

  Vec4 u_c = Vec4::Zero(), u_t = Vec4::Zero();
  if (f.n == 4 && f.ee.size() == 4 && f.target.size() == 4)
    for (int i = 0; i < 4; ++i) {
      u_c[i] = f.ee[i];
      u_t[i] = f.target[i];
    }
  const Hold hold = check(f);
  Vec6 qdot = Vec6::Zero();
  ControllerOutput out;
  int8_t state = rig::controller_status_t::SERVOING;
  std::array<int16_t, 3> winner{-1, -1, -1};

  if (hold != Hold::none) {
    ++counters_.invalid;
    state = rig::controller_status_t::HOLDING;
    winner_ = -1;
    integral_.setZero();
    previous_features_utime_ = -1;
    have_previous_target_ = false;
    target_velocity_.setZero();
  } else {
    // Target image velocity for the feed-forward, from successive target features.
    if (have_previous_target_ && f.utime > previous_target_utime_) {
      const Vec4 raw = (u_t - previous_target_) / ((f.utime - previous_target_utime_) * 1e-6);
      const double a = settings_.feed_forward_smoothing;
      target_velocity_ = a * raw + (1 - a) * target_velocity_;
    }
    have_previous_target_ = true;
    previous_target_ = u_t;
    previous_target_utime_ = f.utime;
    const Vec4 udot = settings_.feed_forward ? target_velocity_ : Vec4::Zero();
    const Vec4 e = u_t - u_c;
    if (law_ == "ksom") {
      Vec6 q;
      if (status_)
        for (int i = 0; i < 6; ++i) q[i] = status_->position[i];
      // Integral step: time between feature messages, at most 0.1 s (a gap is not integrated).
      const double dt = previous_features_utime_ < 0 ? 0.0 : std::clamp((f.utime - previous_features_utime_) * 1e-6, 0.0, 0.1);
      previous_features_utime_ = f.utime;
      const KsomLawOutput o =
          ksom_law(*map_, settings_.servo, u_c, u_t, udot, kp_, winner_, status_ ? &q : nullptr, &integral_, dt);
      winner_ = o.winner;
      qdot = o.qdot;
      const auto c = model_->lattice.coords(o.winner);
      winner = {int16_t(c[0]), int16_t(c[1]), int16_t(c[2])};
    } else {
      Vec6 q;
      for (int i = 0; i < 6; ++i) q[i] = status_->position[i];
      if (law_ == "ibvs-global") {
        qdot = ibvs_global_law(forward_, q, e, udot, kp_, ibvs_w_inv_sqrt_);
      } else {
        if (!have_local_ || (u_t - local_target_).norm() > settings_.relinearize_px) {
          const Vec6 q_t = model_inverse(forward_, u_t, q);
          local_pinv_ = weighted_pseudo_inverse(forward_.image_jacobian(q_t), ibvs_w_inv_sqrt_);
          local_target_ = u_t;
          have_local_ = true;
        }
        qdot = ibvs_local_law(local_pinv_, e, udot, kp_);
      }
    }
    if (!qdot.allFinite()) qdot.setZero();
    qdot = saturate_uniform(qdot, settings_.velocity_limit);
  }
  if (status_ && !state_allows_motion(*status_)) {
    qdot.setZero();
    state = rig::controller_status_t::HOLDING;
  }

  out.status = make_status(f.utime, seq_, law_, state, f.seq, u_t - u_c);
  if (status_) {
    out.has_command = true;
    rig::joint_command_t& c = out.command;
    c.utime = f.utime;
    c.seq = seq_;
    c.session = status_->session;
    c.features_seq = f.seq;
    c.mode = rig::joint_command_t::VELOCITY;
    c.n = 7;
    c.value.assign(7, 0.0);  // joint 7 (roll) held
    for (int i = 0; i < 6; ++i) c.value[i] = qdot[i];
    ++counters_.commands;
  } else {
    out.status.state = rig::controller_status_t::WAITING;
  }
  ++seq_;
  for (int i = 0; i < 3; ++i) out.status.winner[i] = winner[i];
  out.status.step_ns = elapsed_ns(t0);
  counters_.step_ns_sum += out.status.step_ns;
  return out;
}

// ----------------------------------------------------------------- vertical2

PlanarController::PlanarController(const rig::Rig& rig, const PlanarSettings& settings, const std::string& law)
    : settings_(settings), law_(law), origin_(rig.image_origin), target_(settings.default_target_px) {
  if (law_ != "pd" && law_ != "pd-rbf")
    throw std::invalid_argument("vertical2 laws are pd, pd-rbf; not '" + law_ + "'");
  settings_.params.use_rbf = law_ == "pd-rbf";
  w_hat_ = RbfWeights::Zero(1 + settings_.params.centres.size(), 2);
}

void PlanarController::on_features(const rig::vision_features_t& f) {
  ++counters_.features;
  if (last_features_seq_ >= 0 && f.seq > last_features_seq_ + 1) counters_.features_gaps += f.seq - last_features_seq_ - 1;
  last_features_seq_ = f.seq;
  have_features_ = true;
  features_ = f;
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
  if (s.n < 2 || s.position.size() < 2 || s.velocity.size() < 2) {
    ++counters_.rejected;
    return std::nullopt;
  }
  const double dt = previous_status_utime_ < 0
                        ? 0.0
                        : std::clamp((s.utime - previous_status_utime_) * 1e-6, 0.0, settings_.max_dt_s);
  previous_status_utime_ = s.utime;
  if (last_valid_utime_ == 0 && !features_valid_) return std::nullopt;  // WAITING: no valid features yet

  const Eigen::Vector2d q(s.position[0], s.position[1]), qdot(s.velocity[0], s.velocity[1]);
  const PdRbfParams& p = settings_.params;
  const double age = (s.utime - last_valid_utime_) * 1e-6;
  const bool fresh = features_valid_ && age <= settings_.stale_after_s;
  Eigen::Vector2d tau;
  Eigen::Vector2d error = target_ - last_valid_x_;
  int8_t state = rig::controller_status_t::SERVOING;
  if (fresh) {
    const PdRbfOutput o = pd_rbf_law(p, q, qdot, last_valid_x_, error, w_hat_);
    tau = o.torque;
    if (p.use_rbf) w_hat_ += dt * o.weight_rate;
  } else {
    // Hold: PD on the last valid error, decaying, plus the frozen RBF gravity estimate.
    ++counters_.invalid;
    state = rig::controller_status_t::HOLDING;
    const Eigen::Vector2d decayed = error * std::exp(-std::max(0.0, age) / settings_.hold_decay_s);
    tau = pd_rbf_law(p, q, qdot, last_valid_x_, decayed, w_hat_).torque;
  }
  if (!tau.allFinite()) tau.setZero();
  if (!state_allows_motion(s)) state = rig::controller_status_t::HOLDING;

  ControllerOutput out;
  out.has_command = true;
  rig::joint_command_t& c = out.command;
  c.utime = s.utime;
  c.seq = seq_;
  c.session = s.session;
  c.features_seq = s.seq;  // the 2-DOF loop answers ARM_STATUS; the features used are in the status
  c.mode = rig::joint_command_t::TORQUE;
  c.n = 2;
  c.value = {tau[0], tau[1]};
  out.status = make_status(s.utime, seq_, law_, state, last_features_seq_, error);
  out.status.rbf_weight_norm = w_hat_.norm();
  ++seq_;
  ++counters_.commands;
  out.status.step_ns = elapsed_ns(t0);
  counters_.step_ns_sum += out.status.step_ns;
  return out;
}

}  // namespace ctrl
