#include "controller/stereo_model.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <unistd.h>

namespace ctrl {

Vec6 joint_min(const rig::PowerCube7& robot) {
  Vec6 v;
  for (int i = 0; i < 6; ++i) v[i] = robot.joints.at(i).min;
  return v;
}

Vec6 joint_max(const rig::PowerCube7& robot) {
  Vec6 v;
  for (int i = 0; i < 6; ++i) v[i] = robot.joints.at(i).max;
  return v;
}

namespace {

// Standard DH with a = 0 and alpha_i = +90°, -90°, +90°, ... (i = 1..6): frame
// i+1 = frame i · Rz(q) · Tz(d) · Rx(±90°). The joint-7 roll is the identity.
struct Chain {
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  void joint(double q, double d, double sa) {
    p += r.col(2) * d;
    const double ct = std::cos(q), st = std::sin(q);
    const Eigen::Vector3d r0 = r.col(0), r1 = r.col(1);
    r.col(0) = ct * r0 + st * r1;
    r.col(1) = sa * r.col(2);
    r.col(2) = sa * (st * r0 - ct * r1);
  }
};

}  // namespace

Eigen::Vector3d wrist_centre(const rig::PowerCube7& robot, const Vec6& q) {
  Chain c;
  c.joint(q[0], robot.d1, 1);
  c.joint(q[1], 0, -1);
  c.joint(q[2], robot.d3, 1);
  c.joint(q[3], 0, -1);
  return c.p + c.r.col(2) * robot.d5;
}

Eigen::Vector3d tip_position(const rig::PowerCube7& robot, const Vec6& q) {
  Chain c;
  c.joint(q[0], robot.d1, 1);
  c.joint(q[1], 0, -1);
  c.joint(q[2], robot.d3, 1);
  c.joint(q[3], 0, -1);
  c.joint(q[4], robot.d5, 1);
  c.joint(q[5], 0, -1);
  return c.p + c.r.col(2) * robot.d7 + c.r * robot.led_offset;
}

StereoForwardMap::StereoForwardMap(const rig::PowerCube7& robot, const std::vector<rig::Camera>& cameras)
    : robot_(robot), cameras_(cameras) {
  if (cameras_.size() != 2)
    throw rig::ConfigError("the KSOM needs exactly 2 cameras, the configuration has " +
                           std::to_string(cameras_.size()));
}

Vec4 StereoForwardMap::project(const Eigen::Vector3d& p) const {
  Vec4 u;
  u.head<2>() = cameras_[0].project(p);
  u.tail<2>() = cameras_[1].project(p);
  return u;
}

Vec4 StereoForwardMap::operator()(const Vec6& q) const { return project(tip_position(robot_, q)); }

Eigen::Matrix<double, 4, 6> StereoForwardMap::image_jacobian(const Vec6& q) const {
  const Eigen::VectorXd qx = q;
  const Eigen::Vector3d p = robot_.tip(qx);
  const rig::Matrix36d j = robot_.jacobian(qx);
  Eigen::Matrix<double, 4, 6> lj;
  lj.topRows<2>() = cameras_[0].project_jacobian(p) * j;
  lj.bottomRows<2>() = cameras_[1].project_jacobian(p) * j;
  return lj;
}

PatternGenerator::PatternGenerator(const StereoForwardMap& forward, const rig::Workspace& workspace,
                                   std::uint64_t seed, double margin_px)
    : forward_(forward), workspace_(workspace), prng_(seed), margin_px_(margin_px),
      q_min_(joint_min(forward.robot())), q_max_(joint_max(forward.robot())),
      reach_(forward.robot().d7 + forward.robot().led_offset.norm() + 1e-9) {}

double PatternGenerator::box_distance2(const Eigen::Vector3d& p) const {
  return (workspace_.min - p).cwiseMax(p - workspace_.max).cwiseMax(0.0).squaredNorm();
}

Vec4 PatternGenerator::next(Vec6* joints) {
  const auto& robot = forward_.robot();
  const double elbow_reach = robot.d5 + reach_;
  for (;;) {
    ++tried_;
    if (tried_ > 100000 && kept_ * 100000 < tried_)
      throw std::runtime_error("training data: fewer than 1 in 100000 random joint vectors reach the workspace");
    // Joints are drawn lazily along the chain with cheap rejections on the way:
    // the tip is within d5 + reach of the elbow (joints 1-2) and within reach of
    // the wrist centre (joints 1-4). A rejected draw is redrawn whole, so the kept
    // joints are uniform within the limits exactly as with plain rejection.
    Vec6 q;
    Chain c;
    for (int i = 0; i < 2; ++i) q[i] = prng_.uniform(q_min_[i], q_max_[i]);
    c.joint(q[0], robot.d1, 1);
    c.joint(q[1], 0, -1);
    if (box_distance2(c.p + c.r.col(2) * robot.d3) > elbow_reach * elbow_reach) continue;
    for (int i = 2; i < 4; ++i) q[i] = prng_.uniform(q_min_[i], q_max_[i]);
    c.joint(q[2], robot.d3, 1);
    c.joint(q[3], 0, -1);
    if (box_distance2(c.p + c.r.col(2) * robot.d5) > reach_ * reach_) continue;
    for (int i = 4; i < 6; ++i) q[i] = prng_.uniform(q_min_[i], q_max_[i]);
    c.joint(q[4], robot.d5, 1);
    c.joint(q[5], 0, -1);
    const Eigen::Vector3d p = c.p + c.r.col(2) * robot.d7 + c.r * robot.led_offset;
    if (!workspace_.contains(p)) continue;
    const Vec4 u = forward_.project(p);
    if (!forward_.cameras()[0].in_image(u.head<2>(), margin_px_) ||
        !forward_.cameras()[1].in_image(u.tail<2>(), margin_px_))
      continue;
    // Behind a camera the pinhole model still yields pixels; reject those too.
    bool in_front = true;
    for (const auto& cam : forward_.cameras()) in_front &= (cam.rotation * p + cam.translation)[2] > 0;
    if (!in_front) continue;
    ++kept_;
    if (joints) *joints = q;
    return u;
  }
}

Vec4 workspace_grid_features(const StereoForwardMap& forward, const rig::Workspace& ws,
                             const Lattice& lattice, int i, int j, int k) {
  const Eigen::Vector3d frac((i + 0.5) / lattice.nx, (j + 0.5) / lattice.ny, (k + 0.5) / lattice.nz);
  const Eigen::Vector3d p = ws.min + frac.cwiseProduct(ws.max - ws.min);
  return forward.project(p);
}

std::vector<rig::Camera> load_cameras(const std::string& path, const std::string& rig_name) {
  const YAML::Node file = rig::load_yaml(path);
  if (!file["cameras"] || !file["cameras"].IsSequence())
    throw rig::ConfigError(path + ": expected a 'cameras:' list (config/rigs format)");
  // Reuse the rig parser: the rig description with its cameras replaced.
  YAML::Node merged = YAML::Clone(rig::load_rig(rig_name).raw);
  merged["cameras"] = file["cameras"];
  char tmp[] = "/tmp/controller_cameras_XXXXXX.yaml";
  const int fd = mkstemps(tmp, 5);
  if (fd < 0) throw rig::ConfigError(path + ": cannot create a temporary file");
  close(fd);
  {
    std::ofstream out(tmp);
    out << YAML::Dump(merged);
  }
  try {
    rig::Rig r = rig::load_rig(tmp);
    std::remove(tmp);
    return r.cameras;
  } catch (const rig::ConfigError& e) {
    std::remove(tmp);
    throw rig::ConfigError(path + ": " + e.what());
  }
}

}  // namespace ctrl
