// Tracker settings from the rig file (LED colours, cameras) and
// config/vision.yaml (detector levels, pairing).
#pragma once

#include <yaml-cpp/yaml.h>

#include <string>

#include "rig_common/config.hpp"
#include "vision_proc/tracker.hpp"

namespace vision {

// Throws rig::ConfigError with the offending key on bad values.
TrackerConfig tracker_config(const rig::Rig& rig, const YAML::Node& vision);
TrackerConfig load_tracker_config(const rig::Rig& rig);  // reads config/vision.yaml

}  // namespace vision
