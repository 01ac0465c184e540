#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "synthetic.hpp"
#include "vision_proc/detector.hpp"

using namespace vision;
using namespace vision::testing;

namespace {

struct ErrorStats {
  double mean = 0, max = 0;
  int missed = 0, n = 0;
};

// Random LEDs (both classes, apart) at sub-pixel positions, radii 2-6 px.
ErrorStats accuracy(int channels, double noise, int trials, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> pos_u(20, 300), pos_v(20, 220), radius(2.0, 6.0);
  DetectorConfig cfg = two_led_config();
  if (channels == 1) {  // grey LEDs differ only in brightness: 255 vs 150
    cfg.classes[0].seed_fraction = 0.8;
    cfg.classes[1].peak_max_fraction = 200.0 / 150.0;
  }
  Detector det(cfg);
  ErrorStats st;
  double sum = 0;
  for (int t = 0; t < trials; ++t) {
    Canvas c(320, 240, channels, channels == 3 ? kDark : std::array<double, 3>{25, 0, 0});
    Disk ee{pos_u(rng), pos_v(rng), radius(rng), channels == 3 ? kRed : std::array<double, 3>{255, 0, 0}};
    Disk tg{0, 0, radius(rng), channels == 3 ? kGreen : std::array<double, 3>{150, 0, 0}};
    do { tg.u = pos_u(rng); tg.v = pos_v(rng); } while (std::hypot(tg.u - ee.u, tg.v - ee.v) < 20);
    c.draw(ee);
    c.draw(tg);
    const auto bytes = c.quantize(noise, seed + t);
    const auto out = det.detect(c.view(bytes));
    const Disk* truth[2] = {&ee, &tg};
    for (int k = 0; k < 2; ++k) {
      ++st.n;
      if (!out[k].valid) { ++st.missed; continue; }
      const double e = std::hypot(out[k].u - truth[k]->u, out[k].v - truth[k]->v);
      sum += e;
      st.max = std::max(st.max, e);
      EXPECT_NEAR(out[k].area, M_PI * truth[k]->radius * truth[k]->radius,
                  0.15 * M_PI * truth[k]->radius * truth[k]->radius) << "class " << k;
    }
  }
  st.mean = sum / std::max(1, st.n - st.missed);
  return st;
}

void expect_accurate(const ErrorStats& st, double mean_limit, double max_limit) {
  std::printf("    mean %.4f px, max %.4f px, missed %d of %d\n", st.mean, st.max, st.missed, st.n);
  EXPECT_EQ(st.missed, 0);
  EXPECT_LE(st.mean, mean_limit);
  EXPECT_LE(st.max, max_limit);
}

}  // namespace

TEST(DetectorAccuracy, RgbNoiseFree) { expect_accurate(accuracy(3, 0.0, 300, 11), 0.05, 0.15); }
TEST(DetectorAccuracy, RgbNoiseSigma3) { expect_accurate(accuracy(3, 3.0, 150, 12), 0.05, 0.25); }
TEST(DetectorAccuracy, RgbNoiseSigma6) { expect_accurate(accuracy(3, 6.0, 150, 13), 0.05, 0.3); }
TEST(DetectorAccuracy, GrayNoiseFree) { expect_accurate(accuracy(1, 0.0, 300, 14), 0.05, 0.15); }
TEST(DetectorAccuracy, GrayNoiseSigma3) { expect_accurate(accuracy(1, 3.0, 150, 15), 0.05, 0.25); }

TEST(DetectorAccuracy, NoBiasAlongAxes) {
  // Sweep one LED across a pixel: a coverage-weighted centroid has no
  // systematic pull towards pixel centres (the failure of a binary mask).
  Detector det(two_led_config());
  double worst = 0;
  for (int i = 0; i < 20; ++i) {
    Canvas c(320, 240, 3, kDark);
    const double u = 100 + i / 20.0, v = 80 + 0.37;
    c.draw(Disk{u, v, 2.5, kRed});
    const auto bytes = c.quantize();
    const auto out = det.detect(c.view(bytes));
    ASSERT_TRUE(out[0].valid);
    worst = std::max(worst, std::abs(out[0].u - u));
  }
  EXPECT_LT(worst, 0.06);
}

TEST(DetectorClasses, RedAndGreenAreNotConfused) {
  Detector det(two_led_config());
  Canvas c(320, 240, 3, kDark);
  c.draw(Disk{50.3, 60.7, 4, kGreen});  // only the target
  const auto bytes = c.quantize();
  const auto out = det.detect(c.view(bytes));
  EXPECT_FALSE(out[0].valid);
  EXPECT_EQ(out[0].reason, Reason::NotFound);
  ASSERT_TRUE(out[1].valid);
  EXPECT_NEAR(out[1].u, 50.3, 0.05);
  EXPECT_NEAR(out[1].v, 60.7, 0.05);
}

// The rig's LEDs (config/rigs: red 200,0,0 and a virtual green target added
// as light) at convergence lie on top of each other: both centres must stay
// exact, which the class-separated scores (R − B, G − B) give.
TEST(DetectorClasses, OverlappingEndEffectorAndAdditiveTargetStayUnbiased) {
  DetectorConfig cfg = two_led_config();
  cfg.classes[0].color = {200, 0, 0};
  cfg.classes[1].color = {0, 200, 0};
  Detector det(cfg);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> pos(60, 260), offset(-3, 3), radius(2.5, 5.0);
  double worst = 0, sum = 0;
  for (int t = 0; t < 100; ++t) {
    Canvas c(320, 240, 3, {20, 20, 20});
    Disk ee{pos(rng), pos(rng) - 40, radius(rng), {200, 0, 0}};
    Disk tg{ee.u + offset(rng), ee.v + offset(rng), radius(rng), {0, 200, 0}};
    c.draw(ee);
    c.add(tg);
    const auto bytes = c.quantize(0.0, t);
    const auto out = det.detect(c.view(bytes));
    ASSERT_TRUE(out[0].valid && out[1].valid) << "trial " << t;
    const double e_ee = std::hypot(out[0].u - ee.u, out[0].v - ee.v), e_tg = std::hypot(out[1].u - tg.u, out[1].v - tg.v);
    worst = std::max({worst, e_ee, e_tg});
    sum += e_ee + e_tg;
  }
  EXPECT_LT(sum / 200, 0.05);   // as accurate as apart (DetectorAccuracy)
  EXPECT_LT(worst, 0.15);
  // Without the separation the end effector's centre is pulled by the target.
  cfg.separate_classes = false;
  Detector mixed(cfg);
  Canvas c(320, 240, 3, {20, 20, 20});
  c.draw(Disk{150.3, 100.6, 3.5, {200, 0, 0}});
  c.add(Disk{152.8, 100.6, 3.5, {0, 200, 0}});
  const auto bytes = c.quantize(0.0, 1);
  const auto out = mixed.detect(c.view(bytes));
  EXPECT_TRUE(!out[0].valid || std::abs(out[0].u - 150.3) > 0.1);
}

TEST(DetectorClasses, GreyBackgroundOfAnyBrightnessIsIgnored) {
  Detector det(two_led_config());
  Canvas c(320, 240, 3, kDark);
  c.fill_rect(0, 0, 160, 240, {230, 230, 230});  // a white wall
  c.draw(Disk{200.2, 100.6, 3, kRed});
  const auto bytes = c.quantize(3.0);
  const auto out = det.detect(c.view(bytes));
  ASSERT_TRUE(out[0].valid);
  EXPECT_NEAR(out[0].u, 200.2, 0.1);
  EXPECT_EQ(out[0].candidates, 1);
}

TEST(DetectorClasses, GrayImageTellsLedsByPeakIntensity) {
  DetectorConfig cfg = two_led_config();
  cfg.classes[0].seed_fraction = 0.8;                  // ee: brighter than 204
  cfg.classes[1].peak_max_fraction = 200.0 / 150.0;    // target: peak at most 200
  Detector det(cfg);
  Canvas c(320, 240, 1, {20, 0, 0});
  c.draw(Disk{80.4, 90.1, 4, {255, 0, 0}});
  c.draw(Disk{220.6, 150.9, 4, {150, 0, 0}});
  const auto bytes = c.quantize(2.0);
  const auto out = det.detect(c.view(bytes));
  ASSERT_TRUE(out[0].valid);
  ASSERT_TRUE(out[1].valid);
  EXPECT_NEAR(out[0].u, 80.4, 0.1);
  EXPECT_NEAR(out[1].u, 220.6, 0.1);
  EXPECT_NEAR(out[1].v, 150.9, 0.1);
}

TEST(DetectorOcclusion, HiddenLedIsInvalidNotStale) {
  Detector det(two_led_config());
  Canvas c(320, 240, 3, kDark);
  c.draw(Disk{100, 100, 4, kRed});
  auto bytes = c.quantize();
  ASSERT_TRUE(det.detect(c.view(bytes))[0].valid);
  c.fill_rect(90, 90, 110, 110, {60, 60, 60});
  bytes = c.quantize();
  const auto out = det.detect(c.view(bytes));
  EXPECT_FALSE(out[0].valid);
  EXPECT_EQ(out[0].reason, Reason::NotFound);
  EXPECT_EQ(out[0].area, 0.f);
}

TEST(DetectorOcclusion, HalfHiddenLedIsRejected) {
  Detector det(two_led_config());
  Canvas c(320, 240, 3, kDark);
  c.draw(Disk{100.3, 100.2, 5, kRed});
  c.fill_rect(101, 80, 130, 120, {60, 60, 60});  // covers the right half
  const auto bytes = c.quantize();
  const auto out = det.detect(c.view(bytes));
  EXPECT_FALSE(out[0].valid);
  EXPECT_EQ(out[0].reason, Reason::NotRound);
}

TEST(DetectorOcclusion, LedCutByImageBorderIsRejected) {
  Detector det(two_led_config());
  Canvas c(320, 240, 3, kDark);
  c.draw(Disk{1.5, 100, 4, kRed});
  c.draw(Disk{200, 238.8, 4, kGreen});
  const auto bytes = c.quantize();
  const auto out = det.detect(c.view(bytes));
  EXPECT_EQ(out[0].reason, Reason::TouchesBorder);
  EXPECT_EQ(out[1].reason, Reason::TouchesBorder);
  EXPECT_FALSE(out[0].valid || out[1].valid);
}

TEST(DetectorRejection, AreaAndShape) {
  Detector det(two_led_config());
  {
    Canvas c(320, 240, 3, kDark);
    c.fill_rect(100, 100, 170, 160, kRed);  // a red object, not an LED
    const auto bytes = c.quantize();
    EXPECT_EQ(det.detect(c.view(bytes))[0].reason, Reason::TooLarge);
  }
  {
    Canvas c(320, 240, 3, kDark);
    c.draw(Disk{100.5, 100.5, 0.9, kRed});  // a speck
    const auto bytes = c.quantize();
    const auto out = det.detect(c.view(bytes));
    EXPECT_FALSE(out[0].valid);
  }
  {
    Canvas c(320, 240, 3, kDark);
    c.fill_rect(100, 100, 130, 103, kRed);  // a streak
    const auto bytes = c.quantize();
    EXPECT_EQ(det.detect(c.view(bytes))[0].reason, Reason::NotRound);
  }
  {
    Canvas c(320, 240, 3, kDark);
    for (int i = 0; i < 60; ++i) c.draw(Disk{10.0 + 5 * (i % 30), 20.0 + 40 * (i / 30), 1.5, kRed});
    const auto bytes = c.quantize();
    EXPECT_EQ(det.detect(c.view(bytes))[0].reason, Reason::TooManyCandidates);
  }
}

TEST(DetectorRejection, LargestRoundBlobWinsOverReflection) {
  Detector det(two_led_config());
  Canvas c(320, 240, 3, kDark);
  c.draw(Disk{60.2, 50.1, 2.2, kRed});   // small reflection
  c.draw(Disk{150.7, 120.3, 5, kRed});   // the LED
  const auto bytes = c.quantize(2.0);
  const auto out = det.detect(c.view(bytes));
  ASSERT_TRUE(out[0].valid);
  EXPECT_EQ(out[0].candidates, 2);
  EXPECT_NEAR(out[0].u, 150.7, 0.05);
}

TEST(DetectorBadImage, MalformedViewsGiveBadImage) {
  Detector det(two_led_config());
  std::vector<std::uint8_t> bytes(320 * 240 * 3, 0);
  const ImageView views[] = {
      {nullptr, 320, 240, 960, PixelFormat::Rgb8},
      {bytes.data(), 0, 240, 960, PixelFormat::Rgb8},
      {bytes.data(), 320, -1, 960, PixelFormat::Rgb8},
      {bytes.data(), 320, 240, 959, PixelFormat::Rgb8},
      {bytes.data(), 320, 240, 960, static_cast<PixelFormat>(7)},
  };
  for (const auto& v : views) {
    const auto out = det.detect(v);
    EXPECT_EQ(out[0].reason, Reason::BadImage);
    EXPECT_EQ(out[1].reason, Reason::BadImage);
    EXPECT_FALSE(out[0].valid);
  }
}

TEST(DetectorImage, PaddedRowsAndDeterminism) {
  Detector det(two_led_config());
  Canvas c(320, 240, 3, kDark);
  c.draw(Disk{123.4, 56.7, 3.3, kRed});
  const auto packed = c.quantize(4.0, 99);
  std::vector<std::uint8_t> padded(1000 * 240, 77);
  for (int y = 0; y < 240; ++y) std::memcpy(&padded[y * 1000], &packed[y * 960], 960);
  const auto a = det.detect(c.view(packed));
  const auto b = det.detect(ImageView{padded.data(), 320, 240, 1000, PixelFormat::Rgb8});
  const auto again = det.detect(c.view(packed));
  ASSERT_TRUE(a[0].valid);
  EXPECT_EQ(a[0].u, b[0].u);
  EXPECT_EQ(a[0].v, b[0].v);
  EXPECT_EQ(a[0].u, again[0].u);
  EXPECT_EQ(a[0].area, again[0].area);
}
