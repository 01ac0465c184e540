#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <iterator>

#include "controller/model_file.hpp"
#include "controller/training.hpp"

namespace ctrl {
namespace {

std::string temp_path(const std::string& name) { return ::testing::TempDir() + "controller_" + name; }

KsomModel small_model() {
  KsomModel m;
  m.lattice = {2, 3, 2};
  m.weights << 1, 1, 100, 1, 1, 1;
  Prng prng(9);
  for (int i = 0; i < m.size(); ++i) {
    m.w.push_back(Vec4::NullaryExpr([&] { return prng.uniform(0, 320); }));
    m.theta.push_back(Vec6::NullaryExpr([&] { return prng.normal(); }));
    m.A.push_back(Mat64::NullaryExpr([&] { return 0.01 * prng.normal(); }));
  }
  return m;
}

ModelMetadata meta() {
  ModelMetadata md;
  md.rig = "powercube7";
  md.config_hash = "0123456789abcdef";
  md.cameras = "configured";
  md.patterns = 1234;
  md.seed = 7;
  md.settings = "lattice: [2, 3, 2]\n";
  return md;
}

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void write_all(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

std::string load_error(const std::string& path) {
  try {
    load_model(path);
  } catch (const ModelFileError& e) {
    return e.what();
  }
  return "";
}

TEST(ModelFile, RoundTripIsExact) {
  const std::string path = temp_path("roundtrip.ksom");
  const KsomModel m = small_model();
  save_model(path, m, meta());
  ModelMetadata back;
  const KsomModel l = load_model(path, &back);
  EXPECT_EQ(l.lattice, m.lattice);
  EXPECT_EQ(l.weights, m.weights);
  for (int i = 0; i < m.size(); ++i) {
    EXPECT_EQ(l.w[i], m.w[i]);
    EXPECT_EQ(l.theta[i], m.theta[i]);
    EXPECT_EQ(l.A[i], m.A[i]);
  }
  EXPECT_EQ(back.rig, "powercube7");
  EXPECT_EQ(back.config_hash, "0123456789abcdef");
  EXPECT_EQ(back.patterns, 1234);
  EXPECT_EQ(back.seed, 7u);
  EXPECT_EQ(back.settings, meta().settings);
  // Same content, same bytes.
  const std::string again = temp_path("roundtrip2.ksom");
  save_model(again, m, meta());
  EXPECT_EQ(read_all(path), read_all(again));
}

TEST(ModelFile, RejectsBadFilesNamingFileAndProblem) {
  const std::string path = temp_path("bad.ksom");
  save_model(path, small_model(), meta());
  const std::string good = read_all(path);

  EXPECT_NE(load_error(temp_path("does-not-exist.ksom")).find("cannot open"), std::string::npos);

  write_all(path, "GIF89a not a model at all");
  std::string msg = load_error(path);
  EXPECT_NE(msg.find(path), std::string::npos);
  EXPECT_NE(msg.find("bad magic"), std::string::npos);

  write_all(path, good.substr(0, good.size() / 2));
  EXPECT_NE(load_error(path).find("checksum"), std::string::npos);

  std::string flipped = good;
  flipped[good.size() / 2] ^= 0x40;
  write_all(path, flipped);
  EXPECT_NE(load_error(path).find("checksum mismatch"), std::string::npos);

  std::string future = good;
  future[8] = 99;  // version field
  write_all(path, future);
  EXPECT_NE(load_error(path).find("version 99"), std::string::npos);
}

TEST(ModelFile, RejectsAModelOfAnotherConfiguration) {
  const std::string path = temp_path("mismatch.ksom");
  save_model(path, small_model(), meta());
  EXPECT_NO_THROW(load_model_for(path, "powercube7", "0123456789abcdef"));
  try {
    load_model_for(path, "powercube7", "fedcba9876543210");
    FAIL() << "a config hash mismatch must be rejected";
  } catch (const ModelFileError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos);
    EXPECT_NE(msg.find("retrain"), std::string::npos);
  }
  EXPECT_THROW(load_model_for(path, "vertical2", "0123456789abcdef"), ModelFileError);
}

}  // namespace
}  // namespace ctrl
