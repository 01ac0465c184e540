// Versioned binary KSOM model file (little-endian, as written by ksom_train):
//   "KSOMMODL" | u32 version | i32 nx, ny, nz | f64 weights[6]
//   | str rig | str config_hash | str cameras | i64 patterns | u64 seed | str settings
//   | per node (index order): f64 w[4], theta[6], A[24] (column-major)
//   | u8 refined (version 2) [ | f64 servo_sigma | per node f64 Ā[24]: the servo map after
//     on-line refinement (controller --learn), joint space, column-major ]
//   | u64 FNV-1a 64 of every preceding byte
// (str = u32 length + bytes). Nothing in it depends on the wall clock: the same
// settings and seed give a byte-identical file.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

#include "controller/ksom.hpp"

namespace ctrl {

constexpr std::uint32_t kModelFileVersion = 2;  // version 1 (no refined block) is still read

struct ModelMetadata {
  std::string rig;           // rig name it was trained for
  std::string config_hash;   // rig::config_hash of that rig file
  std::string cameras;       // "configured" or "<file> <fnv1a64 of the file>"
  std::int64_t patterns = 0;
  std::uint64_t seed = 0;
  std::string settings;      // the training settings as YAML text
};

struct ModelFileError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

void save_model(const std::string& path, const KsomModel& model, const ModelMetadata& meta);
// Throws ModelFileError naming the file and the problem (missing, truncated,
// wrong magic/version, corrupt checksum, implausible lattice).
KsomModel load_model(const std::string& path, ModelMetadata* meta = nullptr);
// load_model plus a check that it belongs to this rig configuration.
KsomModel load_model_for(const std::string& path, const std::string& rig, const std::string& config_hash,
                         ModelMetadata* meta = nullptr);

}  // namespace ctrl
