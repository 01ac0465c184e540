// The cv::VideoCapture camera source on a video file written here with
// cv::VideoWriter, published over LCM (memq://, in process) and tracked.
#include <gtest/gtest.h>
#include <unistd.h>

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <cmath>
#include <cstdio>

#include "synthetic.hpp"
#include "vision_proc/image_check.hpp"
#include "vision_proc/video_source.hpp"

using namespace vision;

namespace {
std::string write_video(int frames, double* u0) {
  const std::string path = "/tmp/vision_camera_test_" + std::to_string(getpid()) + ".avi";
  cv::VideoWriter w(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30, cv::Size(320, 240), true);
  if (!w.isOpened()) return "";
  *u0 = 60.0;
  for (int i = 0; i < frames; ++i) {
    cv::Mat bgr(240, 320, CV_8UC3, cv::Scalar(30, 25, 25));
    // A 4 px red LED moving right by 10 px per frame; drawn with 8 bits of sub-pixel precision.
    cv::circle(bgr, cv::Point(static_cast<int>(std::lround((*u0 + 10 * i) * 256)), 100 * 256), 4 * 256,
               cv::Scalar(40, 40, 255), cv::FILLED, cv::LINE_AA, 8);
    w.write(bgr);
  }
  return path;
}
}  // namespace

TEST(VideoSource, PublishesAVideoFileAsImageFrames) {
  double u0 = 0;
  const std::string path = write_video(12, &u0);
  ASSERT_FALSE(path.empty()) << "OpenCV cannot write MJPG video";
  CameraOptions o;
  o.source = path;
  o.channel = "CAMERA_TEST";
  o.width = 320;
  o.height = 240;
  VideoSource src;
  std::string error;
  ASSERT_TRUE(src.open(o, &error)) << error;
  EXPECT_TRUE(src.is_file());

  lcm::LCM lc("memq://");
  ASSERT_TRUE(lc.good());
  struct Sink {
    std::vector<rig::image_t> frames;
    void on(const lcm::ReceiveBuffer*, const std::string&, const rig::image_t* m) { frames.push_back(*m); }
  } sink;
  lc.subscribe("CAMERA_TEST", &Sink::on, &sink);
  EXPECT_EQ(run_camera(src, o, lc, nullptr, &error), 12);
  EXPECT_TRUE(error.empty()) << error;
  while (lc.handleTimeout(0) > 0) {}
  ASSERT_EQ(sink.frames.size(), 12u);

  DetectorConfig dc = vision::testing::two_led_config();
  Detector det(dc);
  for (std::size_t i = 0; i < sink.frames.size(); ++i) {
    const auto& f = sink.frames[i];
    EXPECT_EQ(f.seq, static_cast<std::int64_t>(i));
    ImageView view;
    ASSERT_EQ(check_image(f, 320, 240, &view), "");
    ASSERT_EQ(f.pixel_format, +rig::image_t::RGB8);
    const auto out = det.detect(view);
    ASSERT_TRUE(out[0].valid) << reason_name(out[0].reason);
    EXPECT_NEAR(out[0].u, u0 + 10 * static_cast<double>(i), 0.3);  // MJPEG is lossy
    EXPECT_NEAR(out[0].v, 100, 0.3);
  }
  std::remove(path.c_str());
}

TEST(VideoSource, WrongSizeIsAnErrorUnlessResized) {
  double u0 = 0;
  const std::string path = write_video(2, &u0);
  ASSERT_FALSE(path.empty());
  CameraOptions o;
  o.source = path;
  o.width = 160;
  o.height = 120;
  VideoSource src;
  std::string error;
  ASSERT_TRUE(src.open(o, &error));
  rig::image_t img;
  EXPECT_FALSE(src.next(img, &error));
  EXPECT_NE(error.find("configured 160x120"), std::string::npos) << error;
  o.resize = true;
  o.format = PixelFormat::Gray8;
  VideoSource resized;
  ASSERT_TRUE(resized.open(o, &error));
  ASSERT_TRUE(resized.next(img, &error));
  EXPECT_EQ(img.width, 160);
  EXPECT_EQ(img.pixel_format, +rig::image_t::GRAY8);
  EXPECT_EQ(img.size, 160 * 120);
  std::remove(path.c_str());
}

TEST(VideoSource, MissingSourceIsAClearError) {
  CameraOptions o;
  o.source = "/nonexistent/video.avi";
  VideoSource src;
  std::string error;
  EXPECT_FALSE(src.open(o, &error));
  EXPECT_NE(error.find("cannot open"), std::string::npos);
}
