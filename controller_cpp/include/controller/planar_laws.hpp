// The 2-DOF servo laws as objects that own their state (the adaptive RBF
// weights); the formulas are in laws.hpp. pd and pd-rbf are one PdRbfLaw with
// and without the RBF term. Adding a law: a kind and its name (law_names), a
// type here, a case in make_planar_law.
#pragma once

#include <memory>

#include "controller/law_names.hpp"
#include "controller/laws.hpp"

namespace ctrl {

// What a 2-DOF law sees at one ARM_STATUS (centred image frame x_s, px).
struct PlanarSample {
  Eigen::Vector2d q = Eigen::Vector2d::Zero(), qdot = Eigen::Vector2d::Zero();  // rad, rad/s
  Eigen::Vector2d x = Eigen::Vector2d::Zero();      // the last valid tip features, px
  Eigen::Vector2d error = Eigen::Vector2d::Zero();  // set point − x, px (decayed while holding)
};

class PlanarLaw {
 public:
  virtual ~PlanarLaw() = default;
  // Joint torques from fresh features; adapts over the step `dt` s.
  virtual Eigen::Vector2d servo(const PlanarSample& s, double dt) = 0;
  // Joint torques without vision: nothing adapts.
  virtual Eigen::Vector2d hold(const PlanarSample& s) const = 0;
  // |Ŵ| of the adaptive part for CONTROLLER_STATUS (0: none).
  virtual double adaptation_norm() const { return 0; }
};

// seed 2 Eqs. (15)-(17): τ = Ĵᵀ Rᵀ Kp x̃ − Kd q̇ (+ Ŵᵀσ(x_s), Ŵ integrated by Euler).
class PdRbfLaw final : public PlanarLaw {
 public:
  PdRbfLaw(const PdRbfParams& params, bool rbf);
  Eigen::Vector2d servo(const PlanarSample& s, double dt) override;
  Eigen::Vector2d hold(const PlanarSample& s) const override;
  double adaptation_norm() const override { return w_hat_.norm(); }
  const RbfWeights& weights() const { return w_hat_; }

 private:
  PdRbfParams params_;
  RbfWeights w_hat_;
};

std::unique_ptr<PlanarLaw> make_planar_law(PlanarLawKind kind, const PdRbfParams& params);

}  // namespace ctrl
