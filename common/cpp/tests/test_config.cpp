#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>

#include "rig_common/config.hpp"
#include "rig_common/netns.hpp"

namespace {

std::string write_temp(const std::string& text) {
  char name[] = "/tmp/rig_config_XXXXXX.yaml";
  const int fd = mkstemps(name, 5);
  std::FILE* f = fdopen(fd, "w");
  std::fputs(text.c_str(), f);
  std::fclose(f);
  return name;
}

TEST(Config, LoadsBothRigs) {
  const rig::Rig pc = rig::load_rig("powercube7");
  EXPECT_EQ(pc.kind, "powercube7");
  ASSERT_EQ(pc.joints().size(), 7u);
  EXPECT_NEAR(pc.joints()[1].max, 95.0 * M_PI / 180.0, 1e-15);
  EXPECT_EQ(pc.cameras.size(), 2u);
  EXPECT_EQ(pc.cameras[1].channel, "CAMERA_RIGHT");
  const rig::Rig v2 = rig::load_rig("vertical2");
  EXPECT_EQ(v2.kind, "vertical2");
  EXPECT_DOUBLE_EQ(v2.vertical2.l1, 0.21);
  EXPECT_EQ(v2.cameras.size(), 1u);
}

TEST(Config, ErrorsNameTheFileAndTheProblem) {
  try {
    rig::load_rig("/nonexistent/rig.yaml");
    FAIL();
  } catch (const rig::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/rig.yaml: no such config file"), std::string::npos);
  }
  const std::string path = write_temp("rig: x\nrobot: {kind: powercube7, d1: 0.39}\ncameras: []\n");
  try {
    rig::load_rig(path);
    FAIL();
  } catch (const rig::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("'d3'"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}

TEST(Config, HashEqualsPythonsFnv1a) {
  EXPECT_EQ(rig::fnv1a64(""), 0xCBF29CE484222325ull);
  EXPECT_EQ(rig::fnv1a64("a"), 0xAF63DC4C8601EC8Cull);  // published FNV-1a 64 test vector
  EXPECT_EQ(rig::config_hash("powercube7").size(), 16u);
}

TEST(Config, LcmUrlPrecedence) {
  EXPECT_EQ(rig::lcm_url("memq://"), "memq://");
  setenv("LCM_DEFAULT_URL", "udpm://239.255.76.67:7668?ttl=0", 1);
  EXPECT_EQ(rig::lcm_url(), "udpm://239.255.76.67:7668?ttl=0");
  unsetenv("LCM_DEFAULT_URL");
  EXPECT_NE(rig::lcm_url().find("recv_buf_size=2097152"), std::string::npos);
}

TEST(Netns, ParsesProcNetDev) {
  const std::string path = write_temp(
      "Inter-|   Receive\n face |bytes\n    lo: 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n  eth0: 1 2 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n");
  const auto names = rig::network_interfaces(path);
  ASSERT_EQ(names.size(), 2u);
  EXPECT_EQ(names[0], "lo");
  EXPECT_EQ(names[1], "eth0");
  std::remove(path.c_str());
}

}  // namespace
