// Forward kinematics, analytic Jacobians and camera models of both robots;
// mirrors common/rigcommon/kinematics.py (tests/vectors/kinematics.json).
#pragma once

#include <Eigen/Dense>

#include <array>
#include <string>
#include <vector>

namespace rig {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Vector7d = Eigen::Matrix<double, 7, 1>;
using Matrix36d = Eigen::Matrix<double, 3, 6>;
using Matrix46d = Eigen::Matrix<double, 4, 6>;
using Matrix23d = Eigen::Matrix<double, 2, 3>;

struct Joint {
  std::string name;
  int module_id = 0;
  double min = 0, max = 0;          // rad
  double max_velocity = 0;          // rad/s
  double max_acceleration = 0;      // rad/s²
  double max_current = 0;           // A
  double torque_constant = 0;       // N·m/A
  double mass = 0;                  // kg
  double viscous_friction = 0;      // N·m·s/rad
};

struct Workspace {
  Eigen::Vector3d min{0, 0, 0}, max{0, 0, 0};
  bool contains(const Eigen::Vector3d& p) const {
    return (p.array() >= min.array()).all() && (p.array() <= max.array()).all();
  }
};

// Seed 1 Eq. (1) as a standard DH chain: a = 0, alpha = ±90°, d = [d1 0 d3 0 d5 0 d7].
struct PowerCube7 {
  double d1 = 0, d3 = 0, d5 = 0, d7 = 0;
  Eigen::Vector3d led_offset{0, 0, 0};   // in DH frame 7
  std::vector<Joint> joints;
  Vector7d home = Vector7d::Zero();
  static constexpr int kActive = 6;      // joint 7 rolls about the tool axis and is held

  // Base-to-frame transforms T_0..T_7. q may have 6 or 7 entries (joint 7 = 0).
  std::array<Eigen::Isometry3d, 8> frames(const Eigen::VectorXd& q) const;
  Eigen::Vector3d tip(const Eigen::VectorXd& q) const;        // LED centre, m
  Matrix36d jacobian(const Eigen::VectorXd& q) const;         // d tip / d q1..q6
};

// Two links in the world x–z plane, gravity along -z, relative joint angles.
struct Vertical2 {
  double l1 = 0, l2 = 0, gravity = 9.81;
  std::array<double, 2> masses{}, coms{}, inertias{};
  std::vector<Joint> joints;
  bool elbow_up = true;
  static constexpr int kActive = 2;

  Eigen::Vector2d tip_plane(const Eigen::Vector2d& q) const;   // (x, z), m
  Eigen::Vector3d tip(const Eigen::Vector2d& q) const;         // (x, 0, z)
  Eigen::Matrix2d jacobian(const Eigen::Vector2d& q) const;
  static Eigen::Matrix2d jacobian_with_lengths(const Eigen::Vector2d& q, double l1, double l2);
  Eigen::Vector2d gravity_torque(const Eigen::Vector2d& q) const;
  Eigen::Vector2d inverse(double x, double z) const;  // throws std::domain_error out of reach
};

// OpenCV pinhole + distortion (k1 k2 p1 p2 k3); x_cam = R x_world + t.
struct Camera {
  std::string name, channel, pixel_format = "RGB8";
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0, rate_hz = 30;
  std::array<double, 5> distortion{};
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation{0, 0, 0};

  Eigen::Vector3d position() const { return -rotation.transpose() * translation; }
  Eigen::Vector2d project(const Eigen::Vector3d& p_world) const;
  Matrix23d project_jacobian(const Eigen::Vector3d& p_world) const;
  bool in_image(const Eigen::Vector2d& px, double margin = 0) const;
};

Eigen::Matrix3d rotation_from_rvec(const Eigen::Vector3d& rvec);
// World-to-camera (R, t) of a camera at `position` looking at `target`; `up`
// is the world direction that appears towards the top of the image.
void look_at(const Eigen::Vector3d& position, const Eigen::Vector3d& target,
             const Eigen::Vector3d& up, Eigen::Matrix3d* rotation, Eigen::Vector3d* translation);

// Stacked tip pixels in every camera and the stacked image Jacobian L·J
// (4×6 for powercube7 with a stereo pair).
Eigen::VectorXd image_features(const PowerCube7& robot, const std::vector<Camera>& cams,
                               const Eigen::VectorXd& q);
Eigen::MatrixXd image_jacobian(const PowerCube7& robot, const std::vector<Camera>& cams,
                               const Eigen::VectorXd& q);
Eigen::VectorXd image_features(const Vertical2& robot, const std::vector<Camera>& cams,
                               const Eigen::Vector2d& q);
Eigen::MatrixXd image_jacobian(const Vertical2& robot, const std::vector<Camera>& cams,
                               const Eigen::Vector2d& q);

}  // namespace rig
