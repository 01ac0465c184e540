// The rig description in config/ (YAML), read with yaml-cpp: the same files and
// the same meaning as common/rigcommon/config.py.
#pragma once

#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "rig_common/kinematics.hpp"

namespace rig {

struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// RIG_CONFIG_DIR, else the source tree's config/.
std::string config_dir();
// "powercube7"/"vertical2" name config/rigs/<name>.yaml; anything else is a path.
std::string rig_file(const std::string& rig);
YAML::Node load_yaml(const std::string& path);
// The section for `rig` of a per-process file, e.g. process_config("controller", "powercube7").
YAML::Node process_config(const std::string& name, const std::string& rig);

std::uint64_t fnv1a64(const std::string& bytes);
// FNV-1a 64 of the rig file, as 16 hex digits (equal to Python's config_hash).
std::string config_hash(const std::string& rig);

// --lcm-url if given, else LCM_DEFAULT_URL, else config/transport.yaml.
std::string lcm_url(const std::string& override_url = "");
std::string channel(const std::string& key);

struct Rig {
  std::string name;
  std::string path;
  std::string kind;                 // "powercube7" or "vertical2"
  PowerCube7 powercube7;            // valid when kind == "powercube7"
  Vertical2 vertical2;              // valid when kind == "vertical2"
  std::vector<Camera> cameras;
  Workspace workspace;
  Eigen::Vector2d image_origin{0, 0};                  // vertical2: centred pixel frame
  Eigen::Matrix2d image_rotation = Eigen::Matrix2d::Identity();
  YAML::Node raw;

  const std::vector<Joint>& joints() const {
    return kind == "powercube7" ? powercube7.joints : vertical2.joints;
  }
  const Camera& camera(const std::string& name) const;
};

Rig load_rig(const std::string& rig);

}  // namespace rig
