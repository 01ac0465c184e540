#include "controller/model_file.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <vector>

#include "rig_common/config.hpp"

namespace ctrl {
namespace {

constexpr char kMagic[8] = {'K', 'S', 'O', 'M', 'M', 'O', 'D', 'L'};

class Writer {
 public:
  template <typename T>
  void put(const T& v) {
    const auto* p = reinterpret_cast<const char*>(&v);
    bytes.insert(bytes.end(), p, p + sizeof(T));
  }
  void put_string(const std::string& s) {
    put(static_cast<std::uint32_t>(s.size()));
    bytes.insert(bytes.end(), s.begin(), s.end());
  }
  std::string bytes;
};

class Reader {
 public:
  Reader(const std::string& path, const std::string& bytes) : path_(path), bytes_(bytes) {}
  template <typename T>
  T get(const char* what) {
    if (pos_ + sizeof(T) > bytes_.size()) fail(std::string("truncated (ends inside ") + what + ")");
    T v;
    std::memcpy(&v, bytes_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  std::string get_string(const char* what) {
    const auto n = get<std::uint32_t>(what);
    if (pos_ + n > bytes_.size()) fail(std::string("truncated (ends inside ") + what + ")");
    std::string s = bytes_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  [[noreturn]] void fail(const std::string& problem) const {
    throw ModelFileError("KSOM model file " + path_ + ": " + problem);
  }

 private:
  const std::string& path_;
  const std::string& bytes_;
  size_t pos_ = 0;
};

// The whole file; a clear error when it cannot be opened or read (a directory, EIO, ...).
std::string read_file(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) {
    const int err = errno;
    throw ModelFileError("KSOM model file " + path + ": cannot open: " + std::strerror(err) +
                         (err == ENOENT ? " (train one with ksom_train)" : ""));
  }
  std::string bytes;
  char buf[1 << 16];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) bytes.append(buf, n);
  const int err = errno;
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) throw ModelFileError("KSOM model file " + path + ": cannot read: " + std::strerror(err));
  return bytes;
}

}  // namespace

void save_model(const std::string& path, const KsomModel& m, const ModelMetadata& meta) {
  Writer w;
  w.bytes.append(kMagic, sizeof(kMagic));
  w.put(kModelFileVersion);
  w.put<std::int32_t>(m.lattice.nx);
  w.put<std::int32_t>(m.lattice.ny);
  w.put<std::int32_t>(m.lattice.nz);
  for (int i = 0; i < 6; ++i) w.put(m.weights[i]);
  w.put_string(meta.rig);
  w.put_string(meta.config_hash);
  w.put_string(meta.cameras);
  w.put(meta.patterns);
  w.put(meta.seed);
  w.put_string(meta.settings);
  for (int n = 0; n < m.size(); ++n) {
    for (int i = 0; i < 4; ++i) w.put(m.w[n][i]);
    for (int i = 0; i < 6; ++i) w.put(m.theta[n][i]);
    for (int i = 0; i < 24; ++i) w.put(m.A[n].data()[i]);
  }
  const bool refined = !m.servo_refined.empty();
  if (refined && static_cast<int>(m.servo_refined.size()) != m.size())
    throw ModelFileError("KSOM model file " + path + ": the refined servo map has the wrong number of nodes");
  w.put<std::uint8_t>(refined ? 1 : 0);
  if (refined) {
    w.put(m.refined_servo_sigma);
    for (const Mat64& a : m.servo_refined)
      for (int i = 0; i < 24; ++i) w.put(a.data()[i]);
  }
  w.put(rig::fnv1a64(w.bytes));
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw ModelFileError("KSOM model file " + path + ": cannot open for writing");
    out.write(w.bytes.data(), static_cast<std::streamsize>(w.bytes.size()));
    if (!out) throw ModelFileError("KSOM model file " + path + ": write failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0)
    throw ModelFileError("KSOM model file " + path + ": cannot move " + tmp + " into place");
}

KsomModel load_model(const std::string& path, ModelMetadata* meta_out) {
  const std::string bytes = read_file(path);
  Reader r(path, bytes);
  if (bytes.size() < sizeof(kMagic) || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
    r.fail("not a KSOM model (bad magic)");
  if (bytes.size() < sizeof(kMagic) + 4 + 8) r.fail("truncated (too short for a header)");
  std::uint64_t stored;
  std::memcpy(&stored, bytes.data() + bytes.size() - 8, 8);
  for (size_t i = 0; i < sizeof(kMagic); ++i) r.get<char>("magic");
  const auto version = r.get<std::uint32_t>("version");
  if (version != kModelFileVersion && version != 1)
    r.fail("format version " + std::to_string(version) + ", this program reads version " +
           std::to_string(kModelFileVersion));
  if (rig::fnv1a64(bytes.substr(0, bytes.size() - 8)) != stored) r.fail("checksum mismatch (corrupt or truncated)");
  KsomModel m;
  m.lattice.nx = r.get<std::int32_t>("lattice");
  m.lattice.ny = r.get<std::int32_t>("lattice");
  m.lattice.nz = r.get<std::int32_t>("lattice");
  for (int d : {m.lattice.nx, m.lattice.ny, m.lattice.nz})
    if (d < 1 || d > 64) r.fail("implausible lattice size " + std::to_string(d));
  for (int i = 0; i < 6; ++i) m.weights[i] = r.get<double>("weights");
  if ((m.weights.array() <= 0).any()) r.fail("weights must be positive");
  ModelMetadata meta;
  meta.rig = r.get_string("rig");
  meta.config_hash = r.get_string("config hash");
  meta.cameras = r.get_string("cameras");
  meta.patterns = r.get<std::int64_t>("patterns");
  meta.seed = r.get<std::uint64_t>("seed");
  meta.settings = r.get_string("settings");
  const int n = m.size();
  m.w.resize(n);
  m.theta.resize(n);
  m.A.resize(n);
  for (int k = 0; k < n; ++k) {
    for (int i = 0; i < 4; ++i) m.w[k][i] = r.get<double>("nodes");
    for (int i = 0; i < 6; ++i) m.theta[k][i] = r.get<double>("nodes");
    for (int i = 0; i < 24; ++i) m.A[k].data()[i] = r.get<double>("nodes");
    if (!m.w[k].allFinite() || !m.theta[k].allFinite() || !m.A[k].allFinite())
      r.fail("node " + std::to_string(k) + " holds non-finite values");
  }
  if (version >= 2 && r.get<std::uint8_t>("refined flag") == 1) {
    m.refined_servo_sigma = r.get<double>("refined servo_sigma");
    m.servo_refined.resize(n);
    for (int k = 0; k < n; ++k) {
      for (int i = 0; i < 24; ++i) m.servo_refined[k].data()[i] = r.get<double>("refined servo map");
      if (!m.servo_refined[k].allFinite()) r.fail("refined servo map of node " + std::to_string(k) + " is non-finite");
    }
  }
  r.get<std::uint64_t>("checksum");
  if (meta_out) *meta_out = meta;
  return m;
}

KsomModel load_model_for(const std::string& path, const std::string& rig, const std::string& config_hash,
                         ModelMetadata* meta_out) {
  ModelMetadata meta;
  KsomModel m = load_model(path, &meta);
  if (meta.rig != rig)
    throw ModelFileError("KSOM model file " + path + ": trained for rig '" + meta.rig + "', not '" + rig + "'");
  if (meta.config_hash != config_hash)
    throw ModelFileError("KSOM model file " + path + ": trained for rig config hash " + meta.config_hash +
                         " but config/rigs/" + rig + ".yaml now hashes to " + config_hash +
                         " (the robot or cameras changed: retrain with ksom_train)");
  if (meta_out) *meta_out = meta;
  return m;
}

}  // namespace ctrl
