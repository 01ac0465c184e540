#include "controller/settings.hpp"

#include <cstdio>
#include <set>
#include <vector>

namespace ctrl {
namespace {

// The file the sections come from, for messages (RIG_CONFIG_DIR may move it).
std::string controller_file() { return rig::config_dir() + "/controller.yaml"; }

// Every key a loader asks for ("powercube7.ksom.lattice"), so that what is
// left in the file afterwards is a typo or a setting this program does not have.
thread_local std::set<std::string> g_known;

[[noreturn]] void fail(const std::string& path, const std::string& problem) {
  throw rig::ConfigError(controller_file() + ": " + path + ": " + problem);
}

// Every setting is required: config/controller.yaml is its only copy.
template <typename T>
T get(const YAML::Node& n, const std::string& key, const std::string& where) {
  g_known.insert(where + "." + key);
  if (!n[key]) fail(where + "." + key, "missing (a required setting)");
  try {
    return n[key].as<T>();
  } catch (const YAML::Exception& e) {
    fail(where + "." + key, e.what());
  }
}

// A required sub-section (a mapping).
YAML::Node section(const YAML::Node& n, const std::string& key, const std::string& where) {
  if (!n[key]) fail(where + "." + key, "missing (a required section)");
  if (!n[key].IsMap()) fail(where + "." + key, "expected a mapping");
  return n[key];
}

std::vector<double> numbers(const YAML::Node& n, const std::string& key, size_t count, const std::string& where) {
  const auto v = get<std::vector<double>>(n, key, where);
  if (v.size() != count) fail(where + "." + key, "expected " + std::to_string(count) + " numbers");
  return v;
}

Decay decay(const YAML::Node& n, const std::string& key, const std::string& where) {
  const auto v = numbers(n, key, 2, where);
  if (v[0] <= 0 || v[1] <= 0) fail(where + "." + key, "values must be > 0");
  return {v[0], v[1]};
}

void reject_unknown_keys(const YAML::Node& n, const std::string& where) {
  if (!n.IsMap()) throw rig::ConfigError(controller_file() + ": " + where + ": expected a mapping");
  for (const auto& item : n) {
    const std::string path = where + "." + item.first.as<std::string>();
    if (g_known.count(path)) continue;
    const auto below = g_known.lower_bound(path + ".");
    if (item.second.IsMap() && below != g_known.end() && below->rfind(path + ".", 0) == 0)
      reject_unknown_keys(item.second, path);
    else
      throw rig::ConfigError(controller_file() + ": " + path + ": unknown key (a typo? see the keys in the file's comments)");
  }
}

// The law named in the file, parsed once (an unknown name is an error naming the key).
template <typename FromName>
auto law_kind(const std::string& law, FromName from_name, const std::string& names, const std::string& where) {
  const auto kind = from_name(law);
  if (!kind) fail(where + ".law", "'" + law + "' is not one of " + names);
  return *kind;
}

Vec6 vec6(const std::vector<double>& v) {
  Vec6 out;
  for (int i = 0; i < 6; ++i) out[i] = v[i];
  return out;
}

}  // namespace

std::string describe(const KsomServoOptions& o) {
  if (!o.continuous && o.null_gain <= 0 && o.integral_gain <= 0 && !o.delay_compensation)
    return "paper-literal (winner's precomputed ΣhA)";
  char b[200];
  std::string map = o.continuous ? "continuous map (k " + std::to_string(o.neighbours) + ", rho " +
                                       std::to_string(o.rho).substr(0, 4) + ")"
                                 : std::string("winner's ΣhA");
  if (o.null_gain > 0)
    std::snprintf(b, sizeof b, ", null-space pull K_n %.2g s^-1 (rank-%d projector, %d leak corrections)", o.null_gain,
                  o.null_rank, o.null_corrections);
  else
    b[0] = 0;
  std::string out = map + b;
  if (o.integral_gain > 0) {
    std::snprintf(b, sizeof b, ", integral K_i %.2g s^-2 (leak %.3g s, limit %.3g px s)", o.integral_gain,
                  o.integral_leak_s, o.integral_limit);
    out += b;
  }
  if (o.motion_gate_px_s > 0 && (o.null_gain > 0 || o.integral_gain > 0)) {
    std::snprintf(b, sizeof b, ", gated by the motion (full at %.3g px/s)", o.motion_gate_px_s);
    out += b;
    if (o.null_gain > 0 && o.pull_full_error_px > 0) {
      std::snprintf(b, sizeof b, ", the pull at a still target by the error (full at %.3g px)", o.pull_full_error_px);
      out += b;
    }
  }
  if (o.delay_compensation) out += ", feature delay compensated (Ḡ·Δθ since the image)";
  if (o.coarse_approach_px > 0) {
    std::snprintf(b, sizeof b, ", the coarse move θ_map(u_t) from %.3g px error on (blended from %.3g px)",
                  o.coarse_approach_px, o.coarse_approach_px / 2);
    out += b;
  }
  return out;
}

ArmSettings load_arm_settings(const rig::Rig& rig, const YAML::Node& s) {
  const std::string w = rig.name;
  g_known.clear();
  ArmSettings a;
  a.law = law_kind(get<std::string>(s, "law", w), arm_law_from_name, arm_law_names(), w);
  a.kp = get<double>(s, "kp", w);
  a.kp_paper = get<double>(s, "kp_paper", w);
  a.feed_forward = get<bool>(s, "feed_forward", w);
  a.feed_forward_smoothing = get<double>(s, "feed_forward_smoothing", w);
  a.set_point_jump_px_s = get<double>(s, "set_point_jump_px_s", w);
  if (a.set_point_jump_px_s <= 0) fail(w + ".set_point_jump_px_s", "must be > 0");
  a.stale_after_s = get<double>(s, "stale_after_s", w);
  a.status_stale_after_s = get<double>(s, "status_stale_after_s", w);
  a.target_memory_s = get<double>(s, "target_memory_s", w);
  a.target_memory_max_shift_px = get<double>(s, "target_memory_max_shift_px", w);
  if (a.target_memory_max_shift_px <= 0) fail(w + ".target_memory_max_shift_px", "must be > 0");
  const double fraction = get<double>(s, "velocity_limit_fraction", w);
  for (int i = 0; i < rig::PowerCube7::kActive; ++i)
    a.velocity_limit[i] = fraction * rig.powercube7.joints.at(i).max_velocity;

  const std::string wk = w + ".ksom";
  const YAML::Node k = section(s, "ksom", w);
  const auto lat = numbers(k, "lattice", 3, wk);
  a.training.lattice = {int(lat[0]), int(lat[1]), int(lat[2])};
  for (double d : lat)
    if (d < 2 || d > 64) fail(wk + ".lattice", "sizes must be 2..64");
  a.training.weights = vec6(numbers(k, "weights", 6, wk));
  if ((a.training.weights.array() <= 0).any()) fail(wk + ".weights", "must be > 0");
  a.servo_sigma = get<double>(k, "servo_sigma", wk);

  const std::string wsv = wk + ".servo";
  const YAML::Node sv = section(k, "servo", wk);
  KsomServoOptions& o = a.servo;
  a.ksom_kp = get<double>(sv, "kp", wsv);
  if (a.ksom_kp <= 0) fail(wsv + ".kp", "must be > 0");
  o.continuous = get<bool>(sv, "continuous", wsv);
  o.neighbours = get<int>(sv, "neighbours", wsv);
  o.rho = get<double>(sv, "rho", wsv);
  o.null_gain = get<double>(sv, "null_gain", wsv);
  o.null_rank = get<int>(sv, "null_rank", wsv);
  o.null_corrections = get<int>(sv, "null_corrections", wsv);
  o.integral_gain = get<double>(sv, "integral_gain", wsv);
  o.integral_leak_s = get<double>(sv, "integral_leak_s", wsv);
  o.integral_limit = get<double>(sv, "integral_limit", wsv);
  o.delay_compensation = get<bool>(sv, "delay_compensation", wsv);
  o.motion_gate_px_s = get<double>(sv, "motion_gate_px_s", wsv);
  if (o.motion_gate_px_s < 0) fail(wsv + ".motion_gate_px_s", "must be >= 0");
  o.pull_full_error_px = get<double>(sv, "pull_full_error_px", wsv);
  if (o.pull_full_error_px < 0) fail(wsv + ".pull_full_error_px", "must be >= 0");
  o.coarse_approach_px = get<double>(sv, "coarse_approach_px", wsv);
  if (o.coarse_approach_px < 0) fail(wsv + ".coarse_approach_px", "must be >= 0");
  if (o.integral_gain < 0 || o.integral_leak_s < 0 || o.integral_limit <= 0)
    fail(wsv, "integral_gain, integral_leak_s must be >= 0, integral_limit > 0");
  if (o.null_corrections < 0 || o.null_corrections > 4) fail(wsv + ".null_corrections", "must be 0..4");
  if (o.neighbours < 1 || o.neighbours > 64) fail(wsv + ".neighbours", "must be 1..64");
  if (o.rho <= 0) fail(wsv + ".rho", "must be > 0");
  if (o.null_gain < 0) fail(wsv + ".null_gain", "must be >= 0");
  if (o.null_rank < 0 || o.null_rank > 4) fail(wsv + ".null_rank", "must be 0..4");

  const std::string wl = wk + ".learn";
  const YAML::Node l = section(k, "learn", wk);
  a.refine.rate = get<double>(l, "rate", wl);
  a.refine.min_du_px = get<double>(l, "min_du_px", wl);
  a.refine.max_change = get<double>(l, "max_change", wl);
  a.refine.min_eigenvalue = get<double>(l, "min_eigenvalue", wl);
  a.learn_max_span_s = get<double>(l, "max_span_s", wl);
  if (a.refine.rate <= 0 || a.refine.rate >= 1) fail(wl + ".rate", "must be in (0, 1)");
  if (a.refine.min_du_px <= 0) fail(wl + ".min_du_px", "must be > 0");
  if (a.refine.max_change <= 0) fail(wl + ".max_change", "must be > 0");
  if (a.refine.min_eigenvalue <= 0) fail(wl + ".min_eigenvalue", "must be > 0");
  if (a.learn_max_span_s <= 0) fail(wl + ".max_span_s", "must be > 0");

  const std::string wt = wk + ".training";
  const YAML::Node t = section(k, "training", wk);
  TrainingSettings& tr = a.training;
  tr.patterns = get<std::int64_t>(t, "patterns", wt);
  tr.seed = get<std::uint64_t>(t, "seed", wt);
  tr.theta_init = get<std::string>(t, "theta_init", wt);
  tr.init.theta_noise = get<double>(t, "theta_noise", wt);
  tr.init.a_noise = get<double>(t, "a_noise", wt);
  tr.margin_px = get<double>(t, "margin_px", wt);
  tr.schedule.epsilon = decay(t, "epsilon", wt);
  tr.schedule.epsilon_prime = decay(t, "epsilon_prime", wt);
  tr.schedule.sigma = decay(t, "sigma", wt);
  tr.schedule.sigma_prime = decay(t, "sigma_prime", wt);
  tr.schedule.h_cutoff = get<double>(t, "h_cutoff", wt);
  tr.schedule.min_dv_px = get<double>(t, "min_dv_px", wt);
  tr.schedule.clamp_nodes = get<bool>(t, "clamp_nodes", wt);
  tr.schedule.max_correction_rad = get<double>(t, "max_correction_rad", wt);
  tr.polish = get<bool>(t, "polish", wt);
  tr.polish_null_sweeps = get<int>(t, "polish_null_sweeps", wt);
  tr.polish_limit_margin_rad = get<double>(t, "polish_limit_margin_rad", wt);
  if (tr.polish_null_sweeps < 0) fail(wt + ".polish_null_sweeps", "must be >= 0");
  if (tr.polish_limit_margin_rad < 0) fail(wt + ".polish_limit_margin_rad", "must be >= 0");
  a.snapshot_every = get<int>(t, "snapshot_every", wt);

  const std::string wi = w + ".ibvs";
  const YAML::Node ib = section(s, "ibvs", w);
  a.ibvs_weights = vec6(numbers(ib, "weights", 6, wi));
  a.relinearize_px = get<double>(ib, "relinearize_px", wi);
  reject_unknown_keys(s, w);
  return a;
}

PlanarSettings load_planar_settings(const rig::Rig& rig, const YAML::Node& s) {
  const std::string w = rig.name;
  g_known.clear();
  PlanarSettings p;
  p.law = law_kind(get<std::string>(s, "law", w), planar_law_from_name, planar_law_names(), w);
  const auto t = numbers(s, "default_target_px", 2, w);
  p.default_target_px = {t[0], t[1]};
  p.stale_after_s = get<double>(s, "stale_after_s", w);
  p.hold_decay_s = get<double>(s, "hold_decay_s", w);
  p.max_dt_s = get<double>(s, "max_dt_s", w);
  const double fraction = get<double>(s, "torque_limit_fraction", w);
  PdRbfParams& q = p.params;
  for (int i = 0; i < rig::Vertical2::kActive; ++i) {
    const auto& j = rig.vertical2.joints.at(i);
    q.torque_limit[i] = fraction * j.max_current * j.torque_constant;
  }
  q.rotation = rig.image_rotation;
  const std::string wc = w + ".pd_rbf";
  const YAML::Node c = section(s, "pd_rbf", w);
  const auto kp = numbers(c, "kp", 2, wc), kd = numbers(c, "kd", 2, wc);
  q.kp = Eigen::Vector2d(kp[0], kp[1]).asDiagonal();
  q.kd = Eigen::Vector2d(kd[0], kd[1]).asDiagonal();
  q.kw = get<double>(c, "kw", wc);
  q.kappa = get<double>(c, "kappa", wc);
  q.mu = get<double>(c, "mu", wc);
  const auto l = numbers(c, "estimated_lengths", 2, wc);
  q.estimated_lengths = {l[0], l[1]};
  const int n = get<int>(c, "rbf_neurons", wc);
  const auto first = numbers(c, "rbf_first_centre", 2, wc);
  const auto last = numbers(c, "rbf_last_centre", 2, wc);
  q.centres = evenly_spaced({first[0], first[1]}, {last[0], last[1]}, n);
  const auto widths = numbers(c, "rbf_widths", 2, wc);
  q.widths = {widths[0], widths[1]};
  q.use_rbf = p.law == PlanarLawKind::pd_rbf;
  reject_unknown_keys(s, w);
  return p;
}

}  // namespace ctrl
