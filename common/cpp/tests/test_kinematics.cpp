// The C++ kinematics against the shared test vectors (tests/vectors/kinematics.json,
// also checked by common/tests/test_kinematics.py), finite differences and OpenCV.
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "rig_common/config.hpp"

namespace {

const double kTol = 1e-9;

Eigen::MatrixXd matrix(const YAML::Node& rows) {
  Eigen::MatrixXd m(rows.size(), rows[0].size());
  for (size_t r = 0; r < rows.size(); ++r)
    for (size_t c = 0; c < rows[r].size(); ++c) m(r, c) = rows[r][c].as<double>();
  return m;
}

Eigen::VectorXd vector(const YAML::Node& items) {
  Eigen::VectorXd v(items.size());
  for (size_t i = 0; i < items.size(); ++i) v[i] = items[i].as<double>();
  return v;
}

const YAML::Node& vectors() {
  static const YAML::Node node = rig::load_yaml(std::string(RIG_SOURCE_DIR) + "/tests/vectors/kinematics.json");
  return node;
}

TEST(Kinematics, PowerCube7MatchesSharedVectors) {
  const rig::Rig pc = rig::load_rig("powercube7");
  ASSERT_EQ(vectors()["config_hash"]["powercube7"].as<std::string>(), rig::config_hash("powercube7"))
      << "config changed: re-run tools/gen_kinematics_vectors.py";
  for (const auto& c : vectors()["powercube7"]) {
    const Eigen::VectorXd q = vector(c["q"]);
    EXPECT_LT((pc.powercube7.tip(q) - vector(c["tip"])).norm(), kTol);
    EXPECT_LT((pc.powercube7.jacobian(q) - matrix(c["jacobian"])).norm(), kTol);
    const Eigen::Vector3d tip = vector(c["tip"]);
    for (size_t i = 0; i < pc.cameras.size(); ++i) {
      EXPECT_LT((pc.cameras[i].project(tip) - vector(c["cameras"][i]["pixel"])).norm(), kTol);
      EXPECT_LT((pc.cameras[i].project_jacobian(tip) - matrix(c["cameras"][i]["project_jacobian"])).norm(), kTol);
    }
    EXPECT_LT((rig::image_jacobian(pc.powercube7, pc.cameras, q) - matrix(c["image_jacobian"])).norm(), 1e-6);
  }
}

TEST(Kinematics, Vertical2MatchesSharedVectors) {
  const rig::Rig v2 = rig::load_rig("vertical2");
  ASSERT_EQ(vectors()["config_hash"]["vertical2"].as<std::string>(), rig::config_hash("vertical2"));
  for (const auto& c : vectors()["vertical2"]) {
    const Eigen::Vector2d q = vector(c["q"]);
    EXPECT_LT((v2.vertical2.tip_plane(q) - vector(c["tip_plane"])).norm(), kTol);
    EXPECT_LT((v2.vertical2.jacobian(q) - matrix(c["jacobian"])).norm(), kTol);
    EXPECT_LT((rig::Vertical2::jacobian_with_lengths(q, 0.105, 0.105) - matrix(c["jacobian_estimated"])).norm(), kTol);
    EXPECT_LT((v2.vertical2.gravity_torque(q) - vector(c["gravity_torque"])).norm(), kTol);
    EXPECT_LT((v2.cameras[0].project(v2.vertical2.tip(q)) - vector(c["pixel"])).norm(), kTol);
  }
}

rig::Camera distorted_camera() {
  const YAML::Node cfg = vectors()["distorted_camera"]["config"];
  rig::Camera cam;
  cam.width = cfg["width"].as<int>();
  cam.height = cfg["height"].as<int>();
  cam.fx = cfg["fx"].as<double>();
  cam.fy = cfg["fy"].as<double>();
  cam.cx = cfg["cx"].as<double>();
  cam.cy = cfg["cy"].as<double>();
  for (int i = 0; i < 5; ++i) cam.distortion[i] = cfg["distortion"][i].as<double>();
  cam.rotation = rig::rotation_from_rvec(vector(cfg["extrinsics"]["rvec"]));
  cam.translation = vector(cfg["extrinsics"]["tvec"]);
  return cam;
}

TEST(Kinematics, DistortedCameraMatchesVectorsAndOpenCV) {
  const rig::Camera cam = distorted_camera();
  const YAML::Node cfg = vectors()["distorted_camera"]["config"];
  cv::Mat k = (cv::Mat_<double>(3, 3) << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  cv::Mat dist(1, 5, CV_64F);
  for (int i = 0; i < 5; ++i) dist.at<double>(i) = cam.distortion[i];
  cv::Mat rvec(3, 1, CV_64F), tvec(3, 1, CV_64F);
  for (int i = 0; i < 3; ++i) {
    rvec.at<double>(i) = cfg["extrinsics"]["rvec"][i].as<double>();
    tvec.at<double>(i) = cfg["extrinsics"]["tvec"][i].as<double>();
  }
  for (const auto& c : vectors()["distorted_camera"]["cases"]) {
    const Eigen::Vector3d p = vector(c["point"]);
    EXPECT_LT((cam.project(p) - vector(c["pixel"])).norm(), kTol);
    EXPECT_LT((cam.project_jacobian(p) - matrix(c["project_jacobian"])).norm(), 1e-6);
    std::vector<cv::Point3d> in{{p[0], p[1], p[2]}};
    std::vector<cv::Point2d> out;
    cv::projectPoints(in, rvec, tvec, k, dist, out);
    EXPECT_NEAR(cam.project(p)[0], out[0].x, 1e-7);
    EXPECT_NEAR(cam.project(p)[1], out[0].y, 1e-7);
  }
}

TEST(Kinematics, AnalyticJacobiansMatchFiniteDifferences) {
  const rig::Rig pc = rig::load_rig("powercube7");
  const double h = 1e-6;
  for (const auto& c : vectors()["powercube7"]) {
    const Eigen::VectorXd q = vector(c["q"]);
    const Eigen::MatrixXd lj = rig::image_jacobian(pc.powercube7, pc.cameras, q);
    for (int j = 0; j < 6; ++j) {
      Eigen::VectorXd qp = q, qm = q;
      qp[j] += h;
      qm[j] -= h;
      const Eigen::Vector3d dtip = (pc.powercube7.tip(qp) - pc.powercube7.tip(qm)) / (2 * h);
      EXPECT_LT((pc.powercube7.jacobian(q).col(j) - dtip).norm(), 1e-7);
      const Eigen::VectorXd dfeat = (rig::image_features(pc.powercube7, pc.cameras, qp) -
                                     rig::image_features(pc.powercube7, pc.cameras, qm)) / (2 * h);
      EXPECT_LT((lj.col(j) - dfeat).norm(), 1e-4 * (1 + dfeat.norm()));
    }
  }
  const rig::Camera cam = distorted_camera();
  for (const auto& c : vectors()["distorted_camera"]["cases"]) {
    const Eigen::Vector3d p = vector(c["point"]);
    for (int a = 0; a < 3; ++a) {
      Eigen::Vector3d pp = p, pm = p;
      pp[a] += h;
      pm[a] -= h;
      const Eigen::Vector2d d = (cam.project(pp) - cam.project(pm)) / (2 * h);
      EXPECT_LT((cam.project_jacobian(p).col(a) - d).norm(), 1e-4 * (1 + d.norm()));
    }
  }
}

TEST(Kinematics, Joint7DoesNotMoveTheTip) {
  const rig::Rig pc = rig::load_rig("powercube7");
  rig::Vector7d q = pc.powercube7.home;
  const Eigen::Vector3d before = pc.powercube7.tip(q);
  q[6] += 1.3;
  EXPECT_LT((pc.powercube7.tip(q) - before).norm(), 1e-12);
}

TEST(Kinematics, Vertical2InverseRoundTrips) {
  const rig::Rig v2 = rig::load_rig("vertical2");
  const Eigen::Vector2d q = v2.vertical2.inverse(0.25, 0.07);
  EXPECT_LT((v2.vertical2.tip_plane(q) - Eigen::Vector2d(0.25, 0.07)).norm(), 1e-12);
  EXPECT_LT(q[1], 0.0);  // elbow up
  EXPECT_THROW(v2.vertical2.inverse(0.5, 0.0), std::domain_error);
}

}  // namespace
