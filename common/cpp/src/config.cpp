#include "rig_common/config.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#ifndef RIG_SOURCE_DIR
#error "RIG_SOURCE_DIR must be defined by the build"
#endif

namespace rig {
namespace {

YAML::Node require(const YAML::Node& node, const std::string& key, const std::string& where) {
  if (!node.IsMap() || !node[key]) throw ConfigError(where + ": missing key '" + key + "'");
  return node[key];
}

template <typename T>
T get(const YAML::Node& node, const std::string& key, const std::string& where) {
  try {
    return require(node, key, where).as<T>();
  } catch (const YAML::Exception& e) {
    throw ConfigError(where + ": key '" + key + "': " + e.what());
  }
}

template <typename T>
T get_or(const YAML::Node& node, const std::string& key, T fallback) {
  return node[key] ? node[key].as<T>() : fallback;
}

Eigen::Vector3d vec3(const YAML::Node& node, const std::string& where) {
  if (!node.IsSequence() || node.size() != 3) throw ConfigError(where + ": expected 3 numbers");
  return {node[0].as<double>(), node[1].as<double>(), node[2].as<double>()};
}

constexpr double kDeg = M_PI / 180.0;

std::vector<Joint> parse_joints(const YAML::Node& items, const std::string& where) {
  std::vector<Joint> joints;
  for (size_t i = 0; i < items.size(); ++i) {
    const std::string w = where + ": joints[" + std::to_string(i) + "]";
    const YAML::Node& j = items[i];
    Joint joint;
    joint.name = get<std::string>(j, "name", w);
    joint.module_id = get<int>(j, "module_id", w);
    joint.min = get<double>(j, "min_deg", w) * kDeg;
    joint.max = get<double>(j, "max_deg", w) * kDeg;
    joint.max_velocity = get<double>(j, "max_velocity", w);
    joint.max_acceleration = get<double>(j, "max_acceleration", w);
    joint.max_current = get<double>(j, "max_current", w);
    joint.torque_constant = get<double>(j, "torque_constant", w);
    joint.mass = get_or<double>(j, "mass", 0.0);
    joint.viscous_friction = get_or<double>(j, "viscous_friction", 0.0);
    if (!(joint.min < joint.max)) throw ConfigError(w + ": min_deg must be below max_deg");
    if (joint.module_id < 1 || joint.module_id > 31) throw ConfigError(w + ": module_id must be 1..31");
    joints.push_back(joint);
  }
  return joints;
}

Camera parse_camera(const YAML::Node& c, const std::string& where) {
  Camera cam;
  cam.name = get<std::string>(c, "name", where);
  cam.channel = get_or<std::string>(c, "channel", "CAMERA");
  cam.width = get<int>(c, "width", where);
  cam.height = get<int>(c, "height", where);
  cam.fx = get<double>(c, "fx", where);
  cam.fy = get<double>(c, "fy", where);
  cam.cx = get<double>(c, "cx", where);
  cam.cy = get<double>(c, "cy", where);
  cam.rate_hz = get_or<double>(c, "rate_hz", 30.0);
  cam.pixel_format = get_or<std::string>(c, "pixel_format", "RGB8");
  if (cam.pixel_format != "GRAY8" && cam.pixel_format != "RGB8")
    throw ConfigError(where + ": pixel_format must be GRAY8 or RGB8, not " + cam.pixel_format);
  if (c["distortion"]) {
    const YAML::Node d = c["distortion"];
    if (d.size() > 5) throw ConfigError(where + ": distortion takes at most 5 values (k1 k2 p1 p2 k3)");
    for (size_t i = 0; i < d.size(); ++i) cam.distortion[i] = d[i].as<double>();
  }
  const YAML::Node ext = require(c, "extrinsics", where);
  if (ext["rvec"]) {
    cam.rotation = rotation_from_rvec(vec3(ext["rvec"], where + ": extrinsics.rvec"));
    cam.translation = vec3(require(ext, "tvec", where), where + ": extrinsics.tvec");
  } else {
    const Eigen::Vector3d up = ext["up"] ? vec3(ext["up"], where + ": extrinsics.up") : Eigen::Vector3d(0, 0, 1);
    look_at(vec3(require(ext, "position", where), where + ": extrinsics.position"),
            vec3(require(ext, "look_at", where), where + ": extrinsics.look_at"), up, &cam.rotation,
            &cam.translation);
  }
  return cam;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path + ": no such config file");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

std::string config_dir() {
  const char* dir = std::getenv("RIG_CONFIG_DIR");
  return dir ? dir : std::string(RIG_SOURCE_DIR) + "/config";
}

std::string rig_file(const std::string& rig) {
  const bool is_path = rig.find('/') != std::string::npos ||
                       (rig.size() > 5 && (rig.rfind(".yaml") == rig.size() - 5 || rig.rfind(".yml") == rig.size() - 4));
  return is_path ? rig : config_dir() + "/rigs/" + rig + ".yaml";
}

YAML::Node load_yaml(const std::string& path) {
  const std::string text = read_file(path);
  YAML::Node node;
  try {
    node = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(path + ": not valid YAML: " + e.what());
  }
  if (!node.IsMap()) throw ConfigError(path + ": expected a mapping at the top level");
  return node;
}

YAML::Node process_config(const std::string& name, const std::string& rig) {
  const std::string path = config_dir() + "/" + name + ".yaml";
  const YAML::Node data = load_yaml(path);
  if (!data[rig]) throw ConfigError(path + ": no section for rig '" + rig + "'");
  return data[rig];
}

std::uint64_t fnv1a64(const std::string& bytes) {
  std::uint64_t h = 0xCBF29CE484222325ull;
  for (unsigned char b : bytes) {
    h ^= b;
    h *= 0x100000001B3ull;
  }
  return h;
}

std::string config_hash(const std::string& rig) {
  char out[17];
  std::snprintf(out, sizeof out, "%016llx",
                static_cast<unsigned long long>(fnv1a64(read_file(rig_file(rig)))));
  return out;
}

std::string lcm_url(const std::string& override_url) {
  if (!override_url.empty()) return override_url;
  if (const char* env = std::getenv("LCM_DEFAULT_URL"); env && *env) return env;
  return get<std::string>(load_yaml(config_dir() + "/transport.yaml"), "lcm_url", "transport.yaml");
}

std::string channel(const std::string& key) {
  const std::string path = config_dir() + "/transport.yaml";
  return get<std::string>(require(load_yaml(path), "channels", path), key, path + ": channels");
}

const Camera& Rig::camera(const std::string& cam_name) const {
  for (const auto& c : cameras)
    if (c.name == cam_name) return c;
  throw ConfigError(path + ": no camera named '" + cam_name + "'");
}

Rig load_rig(const std::string& rig_name) {
  Rig rig;
  rig.path = rig_file(rig_name);
  rig.raw = load_yaml(rig.path);
  const std::string& w = rig.path;
  rig.name = get<std::string>(rig.raw, "rig", w);
  const YAML::Node robot = require(rig.raw, "robot", w);
  const std::string wr = w + ": robot";
  rig.kind = get<std::string>(robot, "kind", wr);
  if (rig.kind == "powercube7") {
    auto& r = rig.powercube7;
    r.d1 = get<double>(robot, "d1", wr);
    r.d3 = get<double>(robot, "d3", wr);
    r.d5 = get<double>(robot, "d5", wr);
    r.d7 = get<double>(robot, "d7", wr);
    if (robot["led_offset"]) r.led_offset = vec3(robot["led_offset"], wr + ".led_offset");
    r.joints = parse_joints(require(robot, "joints", wr), wr);
    if (r.joints.size() != 7) throw ConfigError(wr + ".joints must list 7 joints");
    if (robot["home_deg"])
      for (int i = 0; i < 7; ++i) r.home[i] = robot["home_deg"][i].as<double>() * kDeg;
  } else if (rig.kind == "vertical2") {
    auto& r = rig.vertical2;
    r.l1 = get<double>(robot, "l1", wr);
    r.l2 = get<double>(robot, "l2", wr);
    r.gravity = get_or<double>(robot, "gravity", 9.81);
    const YAML::Node links = require(robot, "links", wr);
    r.joints = parse_joints(require(robot, "joints", wr), wr);
    if (links.size() != 2 || r.joints.size() != 2) throw ConfigError(wr + ": vertical2 needs 2 joints and 2 links");
    for (int i = 0; i < 2; ++i) {
      const std::string wl = wr + ".links[" + std::to_string(i) + "]";
      r.masses[i] = get<double>(links[i], "mass", wl);
      r.coms[i] = get<double>(links[i], "com", wl);
      r.inertias[i] = get<double>(links[i], "inertia", wl);
    }
    r.elbow_up = get_or<std::string>(robot, "elbow", "up") == "up";
  } else {
    throw ConfigError(wr + ".kind '" + rig.kind + "' is not one of powercube7, vertical2");
  }
  const YAML::Node cams = require(rig.raw, "cameras", w);
  for (size_t i = 0; i < cams.size(); ++i)
    rig.cameras.push_back(parse_camera(cams[i], w + ": cameras[" + std::to_string(i) + "]"));
  if (const YAML::Node ws = rig.raw["workspace"]) {
    for (int a = 0; a < 3; ++a) {
      const char* key = a == 0 ? "x" : a == 1 ? "y" : "z";
      rig.workspace.min[a] = get<std::vector<double>>(ws, key, w + ": workspace").at(0);
      rig.workspace.max[a] = get<std::vector<double>>(ws, key, w + ": workspace").at(1);
    }
  }
  if (const YAML::Node f = rig.raw["image_frame"]) {
    const auto origin = get<std::vector<double>>(f, "origin_px", w + ": image_frame");
    rig.image_origin = {origin.at(0), origin.at(1)};
    const YAML::Node rot = require(f, "rotation", w + ": image_frame");
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 2; ++c) rig.image_rotation(r, c) = rot[r][c].as<double>();
  }
  return rig;
}

}  // namespace rig
