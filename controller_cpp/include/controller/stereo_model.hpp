// The PowerCube arm seen by the stereo cameras: the forward map u = f(θ) of the
// KSOM training and the generator of training targets (seed 1 Section 7.1).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "controller/ksom.hpp"
#include "controller/prng.hpp"
#include "rig_common/config.hpp"
#include "rig_common/kinematics.hpp"

namespace ctrl {

Vec6 joint_min(const rig::PowerCube7& robot);
Vec6 joint_max(const rig::PowerCube7& robot);

// Tip position from the DH chain of rig::PowerCube7 with the joint-7 roll held
// at zero, without heap allocation (the training calls it millions of times);
// equal to rig::PowerCube7::tip to rounding (tested).
Eigen::Vector3d tip_position(const rig::PowerCube7& robot, const Vec6& q);
// Origin of DH frame 5 (depends on joints 1-4); the tip is within d7 + |led_offset| of it.
Eigen::Vector3d wrist_centre(const rig::PowerCube7& robot, const Vec6& q);

class StereoForwardMap : public ForwardMap {
 public:
  StereoForwardMap(const rig::PowerCube7& robot, const std::vector<rig::Camera>& cameras);
  Vec4 operator()(const Vec6& q) const override;
  Vec4 project(const Eigen::Vector3d& p) const;
  // Stacked image Jacobian L·J (4×6) from the model.
  Eigen::Matrix<double, 4, 6> image_jacobian(const Vec6& q) const;
  const rig::PowerCube7& robot() const { return robot_; }
  const std::vector<rig::Camera>& cameras() const { return cameras_; }

 private:
  rig::PowerCube7 robot_;
  std::vector<rig::Camera> cameras_;
};

// Random joints within the limits, kept when the tip is inside the workspace and
// inside both images (with a margin in px).
class PatternGenerator {
 public:
  PatternGenerator(const StereoForwardMap& forward, const rig::Workspace& workspace,
                   std::uint64_t seed, double margin_px);
  // The next kept pattern: target features, and the joints that produced them.
  Vec4 next(Vec6* joints = nullptr);
  std::int64_t tried() const { return tried_; }
  std::int64_t kept() const { return kept_; }

 private:
  double box_distance2(const Eigen::Vector3d& p) const;
  const StereoForwardMap& forward_;
  rig::Workspace workspace_;
  Prng prng_;
  double margin_px_;
  Vec6 q_min_, q_max_;
  double reach_;
  std::int64_t tried_ = 0, kept_ = 0;
};

// Features of the grid point (i, j, k) of a lattice spread over the workspace
// box (cell centres), for the initial w_γ.
Vec4 workspace_grid_features(const StereoForwardMap& forward, const rig::Workspace& workspace,
                             const Lattice& lattice, int i, int j, int k);

// Cameras from a YAML file with a `cameras:` list in the config/rigs format
// (e.g. written by the calibration tool); throws rig::ConfigError.
std::vector<rig::Camera> load_cameras(const std::string& path, const std::string& rig_name);

}  // namespace ctrl
