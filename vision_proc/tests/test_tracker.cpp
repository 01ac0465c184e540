// The tracker core on synthetic frames of the configured rigs: features,
// validity, pairing, bad images, triangulation, determinism.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "rig_common/config.hpp"
#include "synthetic.hpp"
#include "vision_proc/tracker.hpp"
#include "vision_proc/vision_config.hpp"

using namespace vision;
using namespace vision::testing;

namespace {

struct RigFixture {
  rig::Rig rig;
  TrackerConfig config;
  explicit RigFixture(const std::string& name) : rig(rig::load_rig(name)), config(load_tracker_config(rig)) {}
};

// An RGB8 frame of `cam` with LEDs (radius px) at the projections of world points.
rig::image_t render(const rig::Camera& cam, const Eigen::Vector3d* ee, const Eigen::Vector3d* target,
                    std::int64_t utime, std::int64_t seq, double noise = 2.0) {
  Canvas c(cam.width, cam.height, 3, kDark);
  if (ee) { const auto px = cam.project(*ee); c.draw(Disk{px.x(), px.y(), 3.5, kRed}); }
  if (target) { const auto px = cam.project(*target); c.draw(Disk{px.x(), px.y(), 3.5, kGreen}); }
  rig::image_t img{};
  img.utime = utime;
  img.seq = seq;
  img.width = cam.width;
  img.height = cam.height;
  img.row_stride = cam.width * 3;
  img.pixel_format = rig::image_t::RGB8;
  img.data = c.quantize(noise, static_cast<std::uint32_t>(seq * 7 + utime % 1000));
  img.size = static_cast<std::int32_t>(img.data.size());
  return img;
}

const Eigen::Vector3d kEe(0.05, 0.55, 0.12), kTarget(-0.12, 0.65, 0.25);

}  // namespace

TEST(Tracker, StereoFeaturesMatchProjectionsAndTriangulate) {
  RigFixture f("powercube7");
  Tracker t(f.config, f.rig.cameras);
  rig::vision_features_t out[2];
  std::string why;
  EXPECT_EQ(t.on_image(0, render(f.rig.cameras[0], &kEe, &kTarget, 1000000, 1), out, &why), 0);
  ASSERT_EQ(t.on_image(1, render(f.rig.cameras[1], &kEe, &kTarget, 1000500, 1), out, &why), 1);
  const auto& m = out[0];
  EXPECT_TRUE(m.paired);
  ASSERT_EQ(m.n_cameras, 2);
  ASSERT_EQ(m.n, 4);
  EXPECT_EQ(m.source_utime[0], 1000000);
  EXPECT_EQ(m.source_utime[1], 1000500);
  for (int c = 0; c < 2; ++c) {
    const auto& cam = f.rig.cameras[c];
    ASSERT_TRUE(m.ee_valid[c] && m.target_valid[c]);
    EXPECT_NEAR(m.ee[2 * c], cam.project(kEe).x(), 0.1);
    EXPECT_NEAR(m.ee[2 * c + 1], cam.project(kEe).y(), 0.1);
    EXPECT_NEAR(m.target[2 * c], cam.project(kTarget).x(), 0.1);
    EXPECT_NEAR(m.target[2 * c + 1], cam.project(kTarget).y(), 0.1);
    EXPECT_NEAR(m.ee_area[c], M_PI * 3.5 * 3.5, 4.0);
  }
  ASSERT_TRUE(m.has_triangulation);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(m.ee_xyz[i], kEe[i], 0.002);       // 0.1 px ≈ 0.3 mm at 2.5 m
    EXPECT_NEAR(m.target_xyz[i], kTarget[i], 0.002);
  }
}

TEST(Tracker, OccludedLedIsInvalidNeverTheLastGoodValue) {
  RigFixture f("powercube7");
  Tracker t(f.config, f.rig.cameras);
  rig::vision_features_t out[2];
  std::string why;
  t.on_image(0, render(f.rig.cameras[0], &kEe, &kTarget, 1000000, 1), out, &why);
  ASSERT_EQ(t.on_image(1, render(f.rig.cameras[1], &kEe, &kTarget, 1000000, 1), out, &why), 1);
  ASSERT_TRUE(out[0].ee_valid[1]);
  t.on_image(0, render(f.rig.cameras[0], &kEe, &kTarget, 1033333, 2), out, &why);
  ASSERT_EQ(t.on_image(1, render(f.rig.cameras[1], nullptr, &kTarget, 1033333, 2), out, &why), 1);
  const auto& m = out[0];
  EXPECT_TRUE(m.paired);
  EXPECT_TRUE(m.ee_valid[0]);
  EXPECT_FALSE(m.ee_valid[1]);
  EXPECT_TRUE(std::isnan(m.ee[2]) && std::isnan(m.ee[3]));
  EXPECT_EQ(m.ee_area[1], 0.f);
  EXPECT_TRUE(m.target_valid[1]);
  EXPECT_FALSE(m.has_triangulation);
  EXPECT_TRUE(std::isnan(m.ee_xyz[0]));
  EXPECT_EQ(t.counters().reasons[0][static_cast<int>(Reason::NotFound)], 1);
}

TEST(Tracker, FramesTooFarApartAreFlaggedUnpaired) {
  RigFixture f("powercube7");
  ASSERT_EQ(f.config.max_pair_dt_us, 16667);  // half of 1/30 s
  Tracker t(f.config, f.rig.cameras);
  rig::vision_features_t out[2];
  std::string why;
  t.on_image(0, render(f.rig.cameras[0], &kEe, &kTarget, 1000000, 1), out, &why);
  ASSERT_EQ(t.on_image(1, render(f.rig.cameras[1], &kEe, &kTarget, 1020000, 1), out, &why), 1);
  const auto& m = out[0];
  EXPECT_FALSE(m.paired);
  EXPECT_EQ(m.source_utime[0], 1000000);
  EXPECT_EQ(m.source_seq[1], -1);
  EXPECT_TRUE(m.ee_valid[0]);
  EXPECT_FALSE(m.ee_valid[1]);
  EXPECT_TRUE(std::isnan(m.ee[2]));
  EXPECT_FALSE(m.has_triangulation);
  EXPECT_EQ(t.counters().unpaired_frames, 1);
}

TEST(Tracker, BadImagesAreCountedAndSkipped) {
  RigFixture f("powercube7");
  Tracker t(f.config, f.rig.cameras);
  rig::vision_features_t out[2];
  const auto good = render(f.rig.cameras[0], &kEe, &kTarget, 1000000, 1);
  struct Case { const char* expect; void (*spoil)(rig::image_t&); };
  const Case cases[] = {
      {"unknown pixel format", [](rig::image_t& i) { i.pixel_format = 9; }},
      {"differs from the configured", [](rig::image_t& i) { i.width = 160; }},
      {"row_stride", [](rig::image_t& i) { i.row_stride = 100; }},
      {"truncated data", [](rig::image_t& i) { i.data.resize(1000); i.size = 1000; }},
      {"truncated data", [](rig::image_t& i) { i.size = 5; }},
      {"truncated data", [](rig::image_t& i) { i.pixel_format = rig::image_t::GRAY8; i.row_stride = 320; }},
  };
  int n = 0;
  for (const auto& c : cases) {
    rig::image_t bad = good;
    c.spoil(bad);
    std::string why;
    EXPECT_EQ(t.on_image(0, bad, out, &why), 0);
    EXPECT_NE(why.find(c.expect), std::string::npos) << why;
    EXPECT_EQ(t.counters().bad_images, ++n);
  }
  // A good frame afterwards is processed normally.
  std::string why;
  t.on_image(0, good, out, &why);
  EXPECT_EQ(t.on_image(1, render(f.rig.cameras[1], &kEe, &kTarget, 1000000, 1), out, &why), 1);
  EXPECT_TRUE(why.empty());
  EXPECT_TRUE(out[0].paired && out[0].ee_valid[0] && out[0].ee_valid[1]);
}

TEST(Tracker, GrayFramesUseLuminanceClasses) {
  RigFixture f("powercube7");
  Tracker t(f.config, f.rig.cameras);
  rig::vision_features_t out[2];
  std::string why;
  for (int c = 0; c < 2; ++c) {
    const auto& cam = f.rig.cameras[c];
    // Grey as a camera would give it: luminance of the RGB scene.
    Canvas g(cam.width, cam.height, 1, {20, 0, 0});   // the simulator's backdrop
    const auto pe = cam.project(kEe), pt = cam.project(kTarget);
    // The rig's LEDs (config/rigs/powercube7.yaml): red 200,0,0 and green 0,200,0.
    g.draw(Disk{pe.x(), pe.y(), 3.5, {0.299 * 200, 0, 0}});
    g.draw(Disk{pt.x(), pt.y(), 3.5, {0.587 * 200, 0, 0}});
    rig::image_t img{};
    img.utime = 1000000;
    img.seq = 1;
    img.width = cam.width;
    img.height = cam.height;
    img.row_stride = cam.width;
    img.pixel_format = rig::image_t::GRAY8;
    img.data = g.quantize(2.0, 5 + c);
    img.size = static_cast<std::int32_t>(img.data.size());
    t.on_image(c, img, out, &why);
  }
  ASSERT_TRUE(why.empty()) << why;
  const auto& m = out[0];
  for (int c = 0; c < 2; ++c) {
    ASSERT_TRUE(m.ee_valid[c] && m.target_valid[c]);
    EXPECT_NEAR(m.ee[2 * c], f.rig.cameras[c].project(kEe).x(), 0.1);
    EXPECT_NEAR(m.target[2 * c + 1], f.rig.cameras[c].project(kTarget).y(), 0.1);
  }
}

TEST(Tracker, SameInputGivesSameBytes) {
  RigFixture f("powercube7");
  Tracker a(f.config, f.rig.cameras), b(f.config, f.rig.cameras);
  rig::vision_features_t oa[2], ob[2];
  std::string why;
  for (int k = 0; k < 5; ++k) {
    const Eigen::Vector3d p = kEe + Eigen::Vector3d(0.01 * k, 0, 0.003 * k);
    const auto l = render(f.rig.cameras[0], &p, &kTarget, 1000000 + 33333 * k, k);
    const auto r = render(f.rig.cameras[1], &p, k == 3 ? nullptr : &kTarget, 1000000 + 33333 * k + 100, k);
    for (auto* t : {&a, &b}) t->on_image(0, l, t == &a ? oa : ob, &why);
    ASSERT_EQ(a.on_image(1, r, oa, &why), 1);
    ASSERT_EQ(b.on_image(1, r, ob, &why), 1);
    std::vector<std::uint8_t> ba(oa[0].getEncodedSize()), bb(ob[0].getEncodedSize());
    oa[0].encode(ba.data(), 0, static_cast<int>(ba.size()));
    ob[0].encode(bb.data(), 0, static_cast<int>(bb.size()));
    EXPECT_EQ(ba, bb);
  }
}

TEST(Tracker, SingleCameraRigHasTwoDimensionalFeatures) {
  RigFixture f("vertical2");
  ASSERT_EQ(f.config.detector.classes.size(), 1u);  // no target LED on this rig
  Tracker t(f.config, f.rig.cameras);
  rig::vision_features_t out[2];
  std::string why;
  const Eigen::Vector3d tip(0.25, 0.0, -0.1);
  ASSERT_EQ(t.on_image(0, render(f.rig.cameras[0], &tip, nullptr, 1000000, 1), out, &why), 1);
  const auto& m = out[0];
  EXPECT_TRUE(m.paired);
  ASSERT_EQ(m.n_cameras, 1);
  ASSERT_EQ(m.n, 2);
  ASSERT_TRUE(m.ee_valid[0]);
  EXPECT_NEAR(m.ee[0], f.rig.cameras[0].project(tip).x(), 0.1);
  EXPECT_FALSE(m.target_valid[0]);
  EXPECT_FALSE(m.has_triangulation);
}

TEST(TrackerConfig, BadLevelsAreConfigErrors) {
  const rig::Rig r = rig::load_rig("powercube7");
  YAML::Node v = YAML::Load("{leds: {end_effector: {low_fraction: 0.8, high_fraction: 0.5}}}");
  EXPECT_THROW(tracker_config(r, v), rig::ConfigError);
  v = YAML::Load("{coarse_step: 0}");
  EXPECT_THROW(tracker_config(r, v), rig::ConfigError);
  v = YAML::Load("{max_pair_dt_s: fast}");
  EXPECT_THROW(tracker_config(r, v), rig::ConfigError);
}
