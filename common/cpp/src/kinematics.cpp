#include "rig_common/kinematics.hpp"

#include <cmath>
#include <stdexcept>

namespace rig {
namespace {

constexpr double kHalfPi = M_PI / 2;
constexpr std::array<double, 7> kAlpha{kHalfPi, -kHalfPi, kHalfPi, -kHalfPi, kHalfPi, -kHalfPi, 0.0};

Eigen::Isometry3d dh_transform(double alpha, double d, double theta) {
  const double ct = std::cos(theta), st = std::sin(theta);
  const double ca = std::cos(alpha), sa = std::sin(alpha);
  Eigen::Matrix4d m;
  m << ct, -st * ca, st * sa, 0, st, ct * ca, -ct * sa, 0, 0, sa, ca, d, 0, 0, 0, 1;
  return Eigen::Isometry3d(m);
}

Vector7d pad7(const Eigen::VectorXd& q) {
  if (q.size() != 6 && q.size() != 7) throw std::invalid_argument("powercube7: q needs 6 or 7 joints");
  Vector7d out = Vector7d::Zero();
  out.head(q.size()) = q;
  return out;
}

// Distorted normalised coordinates and their 2×2 Jacobian (OpenCV model).
Eigen::Vector2d distort(const std::array<double, 5>& k, double x, double y, Eigen::Matrix2d* jac) {
  const double k1 = k[0], k2 = k[1], p1 = k[2], p2 = k[3], k3 = k[4];
  const double r2 = x * x + y * y;
  const double radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
  const double xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
  const double yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
  if (jac) {
    const double dradial = k1 + 2 * k2 * r2 + 3 * k3 * r2 * r2;  // d radial / d r2
    (*jac) << radial + x * dradial * 2 * x + 2 * p1 * y + 6 * p2 * x,
        x * dradial * 2 * y + 2 * p1 * x + 2 * p2 * y,
        y * dradial * 2 * x + 2 * p1 * x + 2 * p2 * y,
        radial + y * dradial * 2 * y + 6 * p1 * y + 2 * p2 * x;
  }
  return {xd, yd};
}

}  // namespace

std::array<Eigen::Isometry3d, 8> PowerCube7::frames(const Eigen::VectorXd& q_in) const {
  const Vector7d q = pad7(q_in);
  const std::array<double, 7> d{d1, 0, d3, 0, d5, 0, d7};
  std::array<Eigen::Isometry3d, 8> out;
  out[0] = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 7; ++i) out[i + 1] = out[i] * dh_transform(kAlpha[i], d[i], q[i]);
  return out;
}

Eigen::Vector3d PowerCube7::tip(const Eigen::VectorXd& q) const {
  const Eigen::Isometry3d t = frames(q)[7];
  return t.translation() + t.linear() * led_offset;
}

Matrix36d PowerCube7::jacobian(const Eigen::VectorXd& q) const {
  const auto f = frames(q);
  const Eigen::Vector3d p = f[7].translation() + f[7].linear() * led_offset;
  Matrix36d jac;
  for (int i = 0; i < 6; ++i) {
    const Eigen::Vector3d z = f[i].linear().col(2);
    jac.col(i) = z.cross(p - f[i].translation());
  }
  return jac;
}

Eigen::Vector2d Vertical2::tip_plane(const Eigen::Vector2d& q) const {
  return {l1 * std::cos(q[0]) + l2 * std::cos(q[0] + q[1]),
          l1 * std::sin(q[0]) + l2 * std::sin(q[0] + q[1])};
}

Eigen::Vector3d Vertical2::tip(const Eigen::Vector2d& q) const {
  const Eigen::Vector2d p = tip_plane(q);
  return {p[0], 0.0, p[1]};
}

Eigen::Matrix2d Vertical2::jacobian(const Eigen::Vector2d& q) const {
  return jacobian_with_lengths(q, l1, l2);
}

Eigen::Matrix2d Vertical2::jacobian_with_lengths(const Eigen::Vector2d& q, double a1, double a2) {
  const double s1 = std::sin(q[0]), c1 = std::cos(q[0]);
  const double s12 = std::sin(q[0] + q[1]), c12 = std::cos(q[0] + q[1]);
  Eigen::Matrix2d j;
  j << -a1 * s1 - a2 * s12, -a2 * s12, a1 * c1 + a2 * c12, a2 * c12;
  return j;
}

Eigen::Vector2d Vertical2::gravity_torque(const Eigen::Vector2d& q) const {
  const double c1 = std::cos(q[0]), c12 = std::cos(q[0] + q[1]);
  const double m1 = masses[0], m2 = masses[1], lc1 = coms[0], lc2 = coms[1];
  return {gravity * ((m1 * lc1 + m2 * l1) * c1 + m2 * lc2 * c12), gravity * m2 * lc2 * c12};
}

Eigen::Vector2d Vertical2::inverse(double x, double z) const {
  const double c2 = (x * x + z * z - l1 * l1 - l2 * l2) / (2 * l1 * l2);
  if (c2 < -1.0 || c2 > 1.0) throw std::domain_error("vertical2: point out of reach");
  const double q2 = std::acos(c2) * (elbow_up ? -1.0 : 1.0);
  const double q1 = std::atan2(z, x) - std::atan2(l2 * std::sin(q2), l1 + l2 * std::cos(q2));
  return {q1, q2};
}

Eigen::Vector2d Camera::project(const Eigen::Vector3d& p_world) const {
  const Eigen::Vector3d pc = rotation * p_world + translation;
  const Eigen::Vector2d d = distort(distortion, pc[0] / pc[2], pc[1] / pc[2], nullptr);
  return {fx * d[0] + cx, fy * d[1] + cy};
}

Matrix23d Camera::project_jacobian(const Eigen::Vector3d& p_world) const {
  const Eigen::Vector3d pc = rotation * p_world + translation;
  const double x = pc[0], y = pc[1], z = pc[2];
  Eigen::Matrix2d jd;
  distort(distortion, x / z, y / z, &jd);
  Matrix23d dn;
  dn << 1 / z, 0, -x / (z * z), 0, 1 / z, -y / (z * z);
  return Eigen::Vector2d(fx, fy).asDiagonal() * jd * dn * rotation;
}

bool Camera::in_image(const Eigen::Vector2d& px, double margin) const {
  return px[0] >= margin - 0.5 && px[0] <= width - 0.5 - margin && px[1] >= margin - 0.5 &&
         px[1] <= height - 0.5 - margin;
}

Eigen::Matrix3d rotation_from_rvec(const Eigen::Vector3d& rvec) {
  const double theta = rvec.norm();
  if (theta < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(theta, rvec / theta).toRotationMatrix();
}

void look_at(const Eigen::Vector3d& position, const Eigen::Vector3d& target, const Eigen::Vector3d& up,
             Eigen::Matrix3d* rotation, Eigen::Vector3d* translation) {
  const Eigen::Vector3d z = (target - position).normalized();
  Eigen::Vector3d x = z.cross(up);
  if (x.norm() < 1e-9) throw std::invalid_argument("camera 'up' is parallel to the optical axis");
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  rotation->row(0) = x.transpose();
  rotation->row(1) = y.transpose();
  rotation->row(2) = z.transpose();
  *translation = -(*rotation) * position;
}

Eigen::VectorXd image_features(const PowerCube7& robot, const std::vector<Camera>& cams,
                               const Eigen::VectorXd& q) {
  const Eigen::Vector3d p = robot.tip(q);
  Eigen::VectorXd out(2 * cams.size());
  for (size_t i = 0; i < cams.size(); ++i) out.segment<2>(2 * i) = cams[i].project(p);
  return out;
}

Eigen::MatrixXd image_jacobian(const PowerCube7& robot, const std::vector<Camera>& cams,
                               const Eigen::VectorXd& q) {
  const Eigen::Vector3d p = robot.tip(q);
  const Matrix36d j = robot.jacobian(q);
  Eigen::MatrixXd out(2 * cams.size(), 6);
  for (size_t i = 0; i < cams.size(); ++i) out.block<2, 6>(2 * i, 0) = cams[i].project_jacobian(p) * j;
  return out;
}

Eigen::VectorXd image_features(const Vertical2& robot, const std::vector<Camera>& cams,
                               const Eigen::Vector2d& q) {
  const Eigen::Vector3d p = robot.tip(q);
  Eigen::VectorXd out(2 * cams.size());
  for (size_t i = 0; i < cams.size(); ++i) out.segment<2>(2 * i) = cams[i].project(p);
  return out;
}

Eigen::MatrixXd image_jacobian(const Vertical2& robot, const std::vector<Camera>& cams,
                               const Eigen::Vector2d& q) {
  const Eigen::Vector3d p = robot.tip(q);
  Eigen::Matrix<double, 3, 2> j = Eigen::Matrix<double, 3, 2>::Zero();
  const Eigen::Matrix2d jp = robot.jacobian(q);
  j.row(0) = jp.row(0);
  j.row(2) = jp.row(1);
  Eigen::MatrixXd out(2 * cams.size(), 2);
  for (size_t i = 0; i < cams.size(); ++i) out.block<2, 2>(2 * i, 0) = cams[i].project_jacobian(p) * j;
  return out;
}

}  // namespace rig
