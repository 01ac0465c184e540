#include "controller/planar_laws.hpp"

#include <stdexcept>

namespace ctrl {

PdRbfLaw::PdRbfLaw(const PdRbfParams& params, bool rbf) : params_(params) {
  params_.use_rbf = rbf;
  w_hat_ = RbfWeights::Zero(1 + params_.centres.size(), 2);
}

Eigen::Vector2d PdRbfLaw::servo(const PlanarSample& s, double dt) {
  const PdRbfOutput o = pd_rbf_law(params_, s.q, s.qdot, s.x, s.error, w_hat_);
  if (params_.use_rbf) w_hat_ += dt * o.weight_rate;
  return o.torque;
}

Eigen::Vector2d PdRbfLaw::hold(const PlanarSample& s) const {
  return pd_rbf_law(params_, s.q, s.qdot, s.x, s.error, w_hat_).torque;
}

std::unique_ptr<PlanarLaw> make_planar_law(PlanarLawKind kind, const PdRbfParams& params) {
  switch (kind) {
    case PlanarLawKind::pd:
      return std::make_unique<PdRbfLaw>(params, false);
    case PlanarLawKind::pd_rbf:
      return std::make_unique<PdRbfLaw>(params, true);
  }
  throw std::invalid_argument("unknown vertical2 law");
}

}  // namespace ctrl
