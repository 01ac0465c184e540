// Rigid-body dynamics of the 2-link vertical rig (relative joint angles, gravity
// along -z), for in-process closed-loop tests and benchmarks:
// M(q) q̈ + C(q, q̇) q̇ + G(q) + B q̇ = τ.
#pragma once

#include <Eigen/Dense>

#include "rig_common/kinematics.hpp"

namespace ctrl {

struct PlanarArmState {
  Eigen::Vector2d q = Eigen::Vector2d::Zero(), qdot = Eigen::Vector2d::Zero();
};

inline Eigen::Vector2d planar_acceleration(const rig::Vertical2& r, const PlanarArmState& s,
                                           const Eigen::Vector2d& tau) {
  const double m1 = r.masses[0], m2 = r.masses[1], lc1 = r.coms[0], lc2 = r.coms[1];
  const double i1 = r.inertias[0], i2 = r.inertias[1], l1 = r.l1;
  const double c2 = std::cos(s.q[1]), s2 = std::sin(s.q[1]);
  Eigen::Matrix2d m;
  m(0, 0) = i1 + i2 + m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2 * l1 * lc2 * c2);
  m(0, 1) = m(1, 0) = i2 + m2 * (lc2 * lc2 + l1 * lc2 * c2);
  m(1, 1) = i2 + m2 * lc2 * lc2;
  const double h = m2 * l1 * lc2 * s2;
  const Eigen::Vector2d coriolis(-h * (2 * s.qdot[0] * s.qdot[1] + s.qdot[1] * s.qdot[1]), h * s.qdot[0] * s.qdot[0]);
  const Eigen::Vector2d friction(r.joints.at(0).viscous_friction * s.qdot[0], r.joints.at(1).viscous_friction * s.qdot[1]);
  return m.ldlt().solve(tau - coriolis - r.gravity_torque(s.q) - friction);
}

// One step of semi-implicit Euler (velocity first), dt in s.
inline void planar_step(const rig::Vertical2& r, PlanarArmState& s, const Eigen::Vector2d& tau, double dt) {
  s.qdot += dt * planar_acceleration(r, s, tau);
  s.q += dt * s.qdot;
}

}  // namespace ctrl
