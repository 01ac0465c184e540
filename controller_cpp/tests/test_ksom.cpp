#include <gtest/gtest.h>

#include "controller/ksom.hpp"
#include "controller/stereo_model.hpp"

namespace ctrl {
namespace {

TEST(TipPosition, MatchesRigKinematics) {
  const rig::Rig rig = rig::load_rig("powercube7");
  Prng prng(3);
  const Vec6 lo = joint_min(rig.powercube7), hi = joint_max(rig.powercube7);
  for (int n = 0; n < 200; ++n) {
    Vec6 q;
    for (int i = 0; i < 6; ++i) q[i] = prng.uniform(lo[i], hi[i]);
    const Eigen::VectorXd qx = q;
    EXPECT_LT((tip_position(rig.powercube7, q) - rig.powercube7.tip(qx)).norm(), 1e-12);
  }
}

}  // namespace
}  // namespace ctrl

namespace ctrl {
namespace {

TEST(TipPosition, ElbowFormulaMatchesChain) {
  // The generator's elbow point is DH frame 3's origin: check it with the chain.
  const rig::Rig rig = rig::load_rig("powercube7");
  const auto& r = rig.powercube7;
  Prng prng(5);
  for (int n = 0; n < 50; ++n) {
    Vec6 q = Vec6::Zero();
    q[0] = prng.uniform(-3, 3);
    q[1] = prng.uniform(-1.6, 1.6);
    const Eigen::VectorXd qx = q;
    const Eigen::Vector3d frame3 = r.frames(qx)[3].translation();
    const Eigen::Vector3d elbow(-r.d3 * std::cos(q[0]) * std::sin(q[1]), -r.d3 * std::sin(q[0]) * std::sin(q[1]),
                                r.d1 + r.d3 * std::cos(q[1]));
    EXPECT_LT((frame3 - elbow).norm(), 1e-12);
    EXPECT_LT((wrist_centre(r, q) - r.frames(qx)[5].translation()).norm(), 1e-12);
  }
}

}  // namespace
}  // namespace ctrl

namespace ctrl {
namespace {

TEST(Decay, ExponentialFromInitialToFinal) {
  const Decay d{2.5, 0.1};
  EXPECT_DOUBLE_EQ(d.at(0), 2.5);
  EXPECT_NEAR(d.at(1), 0.1, 1e-15);
  EXPECT_NEAR(d.at(0.5), std::sqrt(2.5 * 0.1), 1e-12);
}

TEST(Lattice, IndexAndCoordinatesAgree) {
  const Lattice l{4, 5, 6};
  for (int idx = 0; idx < l.size(); ++idx) {
    const auto c = l.coords(idx);
    EXPECT_EQ(l.index(c[0], c[1], c[2]), idx);
  }
}

TEST(KsomServoMap, WinnerSearchIsExactFromAnyStart) {
  KsomModel m;
  m.lattice = {7, 7, 7};
  Prng prng(11);
  for (int idx = 0; idx < m.size(); ++idx) {
    const auto c = m.lattice.coords(idx);
    Vec4 w(20 + 40 * c[0], 20 + 30 * c[1], 40 * c[0] + 10 * c[2], 25 * c[2]);
    for (int i = 0; i < 4; ++i) w[i] += 8 * prng.normal();
    m.w.push_back(w);
    m.theta.push_back(Vec6::Zero());
    m.A.push_back(Mat64::Constant(1e-3));
  }
  const KsomServoMap map(m, 0.5);
  int examined = 0, queries = 0;
  for (int n = 0; n < 3000; ++n) {
    const Vec4 u(prng.uniform(-50, 350), prng.uniform(-50, 250), prng.uniform(-50, 350), prng.uniform(-50, 200));
    const int start = static_cast<int>(prng.uniform(0, m.size()));
    EXPECT_EQ(map.winner(u, start), nearest_node(m.w, u));
    EXPECT_EQ(map.winner(u, -1), nearest_node(m.w, u));
    // A slowly moving query starting from the previous winner examines few nodes.
    const Vec4 v = m.w[start] + Vec4(1, -1, 1, 0.5);
    map.winner(v, start);
    examined += map.last_examined();
    ++queries;
  }
  EXPECT_LT(examined / queries, m.size() / 4);
}

TEST(KsomServoMap, BlendedInverseAtTheWinnerIncludesTheWeights) {
  KsomModel m;
  m.lattice = {3, 3, 3};
  m.weights << 1, 1, 100, 1, 1, 1;
  for (int idx = 0; idx < m.size(); ++idx) {
    m.w.push_back(Vec4::Constant(idx));
    m.theta.push_back(Vec6::Zero());
    m.A.push_back(Mat64::Constant(idx == 13 ? 1.0 : 0.0));
  }
  // σ → 0: the winner's A alone, rows scaled by W^{-1/2}.
  const KsomServoMap map(m, 0.05);
  const Mat64& b = map.inverse_jacobian(13);
  EXPECT_NEAR(b(0, 0), 1.0, 1e-12);
  EXPECT_NEAR(b(2, 0), 0.1, 1e-12);
  EXPECT_NEAR(map.inverse_jacobian(0).norm(), 0.0, 1e-12);
}

}  // namespace
}  // namespace ctrl

namespace ctrl {
namespace {

TEST(PatternGenerator, KeepsOnlyVisibleWorkspacePointsAndMatchesTheKinematics) {
  const rig::Rig rig = rig::load_rig("powercube7");
  const StereoForwardMap fwd(rig.powercube7, rig.cameras);
  PatternGenerator gen(fwd, rig.workspace, 4, 2.0);
  const Vec6 lo = joint_min(rig.powercube7), hi = joint_max(rig.powercube7);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int n = 0; n < 2000; ++n) {
    Vec6 q;
    const Vec4 u = gen.next(&q);
    EXPECT_TRUE((q.array() >= lo.array()).all() && (q.array() <= hi.array()).all());
    const Eigen::VectorXd qx = q;
    const Eigen::Vector3d p = rig.powercube7.tip(qx);
    EXPECT_TRUE(rig.workspace.contains(p));
    EXPECT_LT((u - rig::image_features(rig.powercube7, rig.cameras, qx)).norm(), 1e-9);
    EXPECT_TRUE(rig.cameras[0].in_image(u.head<2>(), 2.0) && rig.cameras[1].in_image(u.tail<2>(), 2.0));
    mean += p / 2000;
  }
  EXPECT_GT(gen.tried(), 10 * gen.kept());  // most random joint vectors miss the workspace
  // Kept tips spread over the workspace (centre ±0.1 m in x).
  EXPECT_LT(std::abs(mean.x()), 0.1);
}

}  // namespace
}  // namespace ctrl

#include <fstream>

namespace ctrl {
namespace {

TEST(Cameras, CalibratedFileReplacesTheConfiguredModel) {
  const rig::Rig rig = rig::load_rig("powercube7");
  YAML::Node cams = YAML::Clone(rig.raw["cameras"]);
  cams[1]["fx"] = 700.0;  // a "calibrated" right camera
  YAML::Node file;
  file["cameras"] = cams;
  const std::string path = ::testing::TempDir() + "controller_calibrated_cameras.yaml";
  std::ofstream(path) << YAML::Dump(file);
  const std::vector<rig::Camera> loaded = load_cameras(path, "powercube7");
  ASSERT_EQ(loaded.size(), 2u);
  EXPECT_EQ(loaded[0].fx, rig.cameras[0].fx);
  EXPECT_EQ(loaded[1].fx, 700.0);
  EXPECT_LT((loaded[0].rotation - rig.cameras[0].rotation).norm(), 1e-15);

  std::ofstream(path) << "something: else\n";
  try {
    load_cameras(path, "powercube7");
    FAIL() << "a file without cameras must be rejected";
  } catch (const rig::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos);
  }
}

}  // namespace
}  // namespace ctrl
