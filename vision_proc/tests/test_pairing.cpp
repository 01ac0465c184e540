#include <gtest/gtest.h>

#include "vision_proc/stereo_pairer.hpp"

using vision::FrameResult;
using vision::FrameSet;
using vision::StereoPairer;

namespace {
FrameResult frame(std::int64_t utime, std::int64_t seq) {
  FrameResult f;
  f.utime = utime;
  f.seq = seq;
  return f;
}
}  // namespace

TEST(StereoPairer, FramesWithinHalfAPeriodArePaired) {
  StereoPairer p(2, 16667);
  FrameSet out[2];
  EXPECT_EQ(p.push(0, frame(1000000, 1), out), 0);
  ASSERT_EQ(p.push(1, frame(1016000, 1), out), 1);  // 16.0 ms apart: paired
  EXPECT_TRUE(out[0].paired);
  EXPECT_EQ(out[0].frames[0].seq, 1);
  EXPECT_EQ(out[0].frames[1].utime, 1016000);
  // Either camera may come first.
  EXPECT_EQ(p.push(1, frame(1033000, 2), out), 0);
  ASSERT_EQ(p.push(0, frame(1033500, 2), out), 1);
  EXPECT_TRUE(out[0].paired);
}

TEST(StereoPairer, FramesMoreThanHalfAPeriodApartAreNotPaired) {
  StereoPairer p(2, 16667);
  FrameSet out[2];
  EXPECT_EQ(p.push(0, frame(1000000, 1), out), 0);
  ASSERT_EQ(p.push(1, frame(1016668, 1), out), 1);  // 1 µs too far
  EXPECT_FALSE(out[0].paired);
  EXPECT_TRUE(out[0].present[0]);   // the older frame leaves alone
  EXPECT_FALSE(out[0].present[1]);
  // The newer right frame waits and pairs with the next left one.
  ASSERT_EQ(p.push(0, frame(1033333, 2), out), 1);
  EXPECT_TRUE(out[0].paired);
  EXPECT_EQ(out[0].frames[0].seq, 2);
  EXPECT_EQ(out[0].frames[1].seq, 1);
}

TEST(StereoPairer, ALostFrameLeavesItsPartnerUnpaired) {
  StereoPairer p(2, 16667);
  FrameSet out[2];
  EXPECT_EQ(p.push(0, frame(1000000, 1), out), 0);
  // Right frame 1 lost; left frame 2 arrives: left 1 can no longer be paired.
  ASSERT_EQ(p.push(0, frame(1033333, 2), out), 1);
  EXPECT_FALSE(out[0].paired);
  EXPECT_EQ(out[0].frames[0].seq, 1);
  ASSERT_EQ(p.push(1, frame(1033000, 2), out), 1);
  EXPECT_TRUE(out[0].paired);
  EXPECT_EQ(out[0].frames[0].seq, 2);
}

TEST(StereoPairer, TwoOutputsAtOnce) {
  StereoPairer p(2, 16667);
  FrameSet out[2];
  p.push(0, frame(1000000, 1), out);
  ASSERT_EQ(p.push(1, frame(1100000, 1), out), 1);   // left 1 alone
  ASSERT_EQ(p.push(1, frame(1133333, 2), out), 1);   // right 1 alone (replaced by right 2)
  EXPECT_FALSE(out[0].paired);
  EXPECT_EQ(out[0].frames[1].seq, 1);
  ASSERT_EQ(p.push(0, frame(1133000, 2), out), 1);
  EXPECT_TRUE(out[0].paired);
}

TEST(StereoPairer, SingleCameraFramesAreCompleteSets) {
  StereoPairer p(1, 10000);
  FrameSet out[2];
  ASSERT_EQ(p.push(0, frame(5, 7), out), 1);
  EXPECT_TRUE(out[0].paired);
  EXPECT_EQ(out[0].frames[0].seq, 7);
  EXPECT_EQ(p.push(1, frame(5, 7), out), 0);  // no such camera
}
