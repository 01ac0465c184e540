#include "controller/arm_laws.hpp"

#include <algorithm>
#include <stdexcept>

namespace ctrl {
namespace {

std::unique_ptr<KsomModel> required(std::unique_ptr<KsomModel> model) {
  if (!model) throw std::invalid_argument("law ksom needs a trained model");
  return model;
}

}  // namespace

KsomLaw::KsomLaw(std::unique_ptr<KsomModel> model, double servo_sigma, const KsomServoOptions& options, double kp,
                 const KsomLearning& learning)
    : model_(required(std::move(model))),
      map_(*model_, servo_sigma, options.null_rank),
      options_(options),
      kp_(kp),
      learning_(learning) {
  if (learning.on && options.null_rank < 1)
    throw std::invalid_argument("ksom --learn needs null_rank >= 1 (the projector that removes self-motion)");
}

void KsomLaw::learn(const ArmSample& x) {
  if (!x.q_image) return;
  const bool fresh = have_anchor_ && x.image_utime > anchor_utime_ &&
                     (x.image_utime - anchor_utime_) * 1e-6 <= learning_.max_span_s;
  if (fresh) {
    const Vec4 du = x.u_c - anchor_u_;
    if (du.norm() < learning_.refine.min_du_px) return;   // keep the anchor until the features moved enough
    const RefineOutcome r = map_.refine(x.u_c, winner_, options_, du, *x.q_image - anchor_q_, learning_.refine);
    if (r == RefineOutcome::accepted) ++refinements_;
    if (r == RefineOutcome::not_positive) ++refusals_;
  }
  have_anchor_ = true;
  anchor_u_ = x.u_c;
  anchor_q_ = *x.q_image;
  anchor_utime_ = x.image_utime;
}

ArmStep KsomLaw::step(const ArmSample& x) {
  if (learning_.on) learn(x);
  const double dt =
      previous_utime_ < 0 ? 0.0 : std::clamp((x.utime - previous_utime_) * 1e-6, 0.0, kMaxIntegralStepS);
  previous_utime_ = x.utime;
  const KsomLawOutput o = ksom_law(map_, options_, x.u_c, x.u_t, x.udot_t, kp_, winner_, x.q, &integral_, dt,
                                   x.q_image, (x.q_utime - x.image_utime) * 1e-6, target_winner_);
  winner_ = o.winner;
  target_winner_ = o.target_winner;
  const auto c = model_->lattice.coords(o.winner);
  return {o.qdot, {std::int16_t(c[0]), std::int16_t(c[1]), std::int16_t(c[2])}};
}

void KsomLaw::hold() {
  have_anchor_ = false;   // the arm stopped: the next pair starts here
  winner_ = -1;
  target_winner_ = -1;
  integral_.setZero();
  previous_utime_ = -1;
}

IbvsLaw::IbvsLaw(const rig::Rig& rig, Interaction interaction, const Vec6& weights, double kp, double relinearize_px)
    : forward_(rig.powercube7, rig.cameras),
      interaction_(interaction),
      w_inv_sqrt_(weights.cwiseSqrt().cwiseInverse()),
      kp_(kp),
      relinearize_px_(relinearize_px) {}

ArmStep IbvsLaw::step(const ArmSample& x) {
  const Vec4 e = x.u_t - x.u_c;
  if (interaction_ == Interaction::current) return {ibvs_global_law(forward_, *x.q, e, x.udot_t, kp_, w_inv_sqrt_)};
  if (!have_desired_ || (x.u_t - desired_u_).norm() > relinearize_px_) {
    const Vec6 q_t = model_inverse(forward_, x.u_t, *x.q);
    desired_pinv_ = weighted_pseudo_inverse(forward_.image_jacobian(q_t), w_inv_sqrt_);
    desired_u_ = x.u_t;
    have_desired_ = true;
  }
  return {ibvs_local_law(desired_pinv_, e, x.udot_t, kp_)};
}

const Vec4& TargetVelocity::update(const Vec4& u_t, std::int64_t utime) {
  jumped_ = false;
  if (have_previous_ && utime > previous_utime_) {
    const Vec4 raw = (u_t - previous_) / ((utime - previous_utime_) * 1e-6);
    jumped_ = raw.norm() > jump_px_s_;
    velocity_ = jumped_ ? Vec4::Zero() : Vec4(smoothing_ * raw + (1 - smoothing_) * velocity_);
  }
  have_previous_ = true;
  previous_ = u_t;
  previous_utime_ = utime;
  return velocity_;
}

void TargetVelocity::reset() {
  have_previous_ = false;
  velocity_.setZero();
}

std::unique_ptr<ArmLaw> make_arm_law(const rig::Rig& rig, const ArmSettings& s, std::unique_ptr<KsomModel> model) {
  switch (s.law) {
    case ArmLawKind::ksom:
      return std::make_unique<KsomLaw>(std::move(model), s.servo_sigma, s.servo, s.kp,
                                       KsomLearning{s.learn, s.refine, s.learn_max_span_s});
    case ArmLawKind::ibvs_global:
      return std::make_unique<IbvsLaw>(rig, IbvsLaw::Interaction::current, s.ibvs_weights, s.kp, s.relinearize_px);
    case ArmLawKind::ibvs_local:
      return std::make_unique<IbvsLaw>(rig, IbvsLaw::Interaction::desired, s.ibvs_weights, s.kp, s.relinearize_px);
  }
  throw std::invalid_argument("unknown powercube7 law");
}

}  // namespace ctrl
