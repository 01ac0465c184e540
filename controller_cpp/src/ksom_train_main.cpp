// ksom_train: trains the KSOM of seed 1 offline from the rig's kinematics and
// camera model and writes a model file for the controller.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include "controller/analysis.hpp"
#include "controller/cli.hpp"
#include "controller/model_file.hpp"
#include "controller/settings.hpp"

using namespace ctrl;

namespace {

const char* kHelp = R"(usage: ksom_train [options]

Trains the KSOM inverse-Jacobian map of seed 1 (Kumar & Behera 2010) for the
7-DOF PowerCube rig and writes a versioned model file. Settings come from
config/controller.yaml (<rig>.ksom); the options override them.

  --rig NAME           rig (default powercube7; must be a powercube7 kind)
  --out FILE           model file to write (required; `rig run` caches its models
                       under build/models/)
  --patterns N         training patterns (default: <rig>.ksom.training.patterns)
  --seed S             random seed of the initial lattice and the targets
                       (default: <rig>.ksom.training.seed)
  --lattice N[,N,N]    lattice size (default: <rig>.ksom.lattice)
  --weights w1,...,w6  diagonal of W (default: <rig>.ksom.weights; seed 1's
                       weighted map: 1,1,100,1,1,1)
  --cameras FILE       calibrated cameras (YAML with a `cameras:` list in the
                       config/rigs format) instead of the configured model
  --snapshots FILE     CSV of the eigenvalues at the centre node (Fig. 3) every
                       `snapshot_every` patterns
  --no-polish          the paper's map alone: no exploratory A_γ after the run
                       (default: <rig>.ksom.training.polish)
  --quiet              no progress bar
  --help               this text
)";

std::string polish_text(const TrainingSettings& t, const TrainingStats& stats) {
  if (!t.polish) return "the paper's map (no polish)";
  if (t.polish_null_sweeps == 0) return "A_gamma from exploratory moves (polish)";
  char b[256];
  std::snprintf(b, sizeof b,
                "polish: theta_gamma smoothed along the self-motion (%d sweeps, null-space twist %.3f -> %.3f, "
                "%d nodes never moved), A_gamma from exploratory moves",
                t.polish_null_sweeps, stats.twist_before, stats.twist_after, stats.smoothing.never_moved);
  return b;
}

std::string settings_text(const TrainingSettings& t, double servo_sigma) {
  std::ostringstream s;
  s.precision(17);
  const auto& sc = t.schedule;
  s << "lattice: [" << t.lattice.nx << ", " << t.lattice.ny << ", " << t.lattice.nz << "]\n"
    << "weights: [" << t.weights[0];
  for (int i = 1; i < 6; ++i) s << ", " << t.weights[i];
  s << "]\npatterns: " << t.patterns << "\nseed: " << t.seed << "\ntheta_init: " << t.theta_init
    << "\ntheta_noise: " << t.init.theta_noise << "\na_noise: " << t.init.a_noise << "\nmargin_px: " << t.margin_px
    << "\nepsilon: [" << sc.epsilon.initial << ", " << sc.epsilon.final << "]\nepsilon_prime: ["
    << sc.epsilon_prime.initial << ", " << sc.epsilon_prime.final << "]\nsigma: [" << sc.sigma.initial << ", "
    << sc.sigma.final << "]\nsigma_prime: [" << sc.sigma_prime.initial << ", " << sc.sigma_prime.final
    << "]\nh_cutoff: " << sc.h_cutoff << "\nmin_dv_px: " << sc.min_dv_px << "\nclamp_nodes: "
    << (sc.clamp_nodes ? "true" : "false") << "\nmax_correction_rad: " << sc.max_correction_rad
    << "\npolish: " << (t.polish ? "true" : "false") << "\npolish_null_sweeps: " << t.polish_null_sweeps
    << "\npolish_limit_margin_rad: " << t.polish_limit_margin_rad << "\nservo_sigma: " << servo_sigma << "\n";
  return s.str();
}

class ProgressBar {
 public:
  explicit ProgressBar(bool enabled) : enabled_(enabled), start_(std::chrono::steady_clock::now()) {}
  void update(std::int64_t done, std::int64_t total) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    if (done != total && now - last_ < std::chrono::milliseconds(100)) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double rate = elapsed > 0 ? done / elapsed : 0;
    const double eta = rate > 0 ? (total - done) / rate : 0;
    const int width = 30, filled = static_cast<int>(width * done / std::max<std::int64_t>(total, 1));
    std::fprintf(stderr, "\r[%s%s] %3d%% %lld/%lld  %.0f patterns/s  elapsed %.1f s  ETA %.1f s ",
                 std::string(filled, '#').c_str(), std::string(width - filled, '.').c_str(),
                 static_cast<int>(100 * done / std::max<std::int64_t>(total, 1)), static_cast<long long>(done),
                 static_cast<long long>(total), rate, elapsed, eta);
    if (done == total) std::fprintf(stderr, "\n");
  }
  double elapsed() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  bool enabled_;
  std::chrono::steady_clock::time_point start_, last_{};
};

int run(int argc, char** argv) {
  std::string rig_name = "powercube7", out, cameras_file, snapshots_file, v;
  bool quiet = false, no_polish = false;
  std::string patterns_opt, seed_opt, lattice_opt, weights_opt;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kHelp;
      return 0;
    } else if (a == "--quiet") {
      quiet = true;
    } else if (a == "--no-polish") {
      no_polish = true;
    } else if (take_option(argc, argv, i, "--rig", &rig_name) || take_option(argc, argv, i, "--out", &out) ||
               take_option(argc, argv, i, "--cameras", &cameras_file) ||
               take_option(argc, argv, i, "--snapshots", &snapshots_file) ||
               take_option(argc, argv, i, "--patterns", &patterns_opt) ||
               take_option(argc, argv, i, "--seed", &seed_opt) ||
               take_option(argc, argv, i, "--lattice", &lattice_opt) ||
               take_option(argc, argv, i, "--weights", &weights_opt)) {
    } else {
      throw UsageError("unknown argument '" + a + "' (see --help)");
    }
  }
  const rig::Rig rig = rig::load_rig(rig_name);
  if (rig.kind != "powercube7") throw rig::ConfigError(rig.path + ": the KSOM is for a powercube7 rig, not " + rig.kind);
  ArmSettings s = load_arm_settings(rig, rig::process_config("controller", rig.name));
  TrainingSettings& t = s.training;
  if (!patterns_opt.empty()) t.patterns = parse_integer(patterns_opt, "--patterns");
  if (!seed_opt.empty()) t.seed = static_cast<std::uint64_t>(parse_integer(seed_opt, "--seed"));
  if (!lattice_opt.empty()) {
    const auto l = parse_numbers(lattice_opt, "--lattice");
    if (l.size() != 1 && l.size() != 3) throw UsageError("--lattice takes 1 or 3 sizes");
    t.lattice = {int(l[0]), int(l[l.size() == 3 ? 1 : 0]), int(l[l.size() == 3 ? 2 : 0])};
  }
  if (!weights_opt.empty()) {
    const auto w = parse_numbers(weights_opt, "--weights");
    if (w.size() != 6) throw UsageError("--weights takes 6 numbers (joints 1-6)");
    for (int i = 0; i < 6; ++i) t.weights[i] = w[i];
    if ((t.weights.array() <= 0).any()) throw UsageError("--weights must be > 0");
  }
  if (t.patterns < 1) throw UsageError("--patterns must be >= 1");
  if (no_polish) t.polish = false;
  if (out.empty()) throw UsageError("--out FILE is required (where to write the model)");

  ModelMetadata meta;
  meta.rig = rig.name;
  meta.config_hash = rig::config_hash(rig.name);
  std::vector<rig::Camera> cameras = rig.cameras;
  meta.cameras = "configured";
  if (!cameras_file.empty()) {
    cameras = load_cameras(cameras_file, rig.name);
    std::ifstream in(cameras_file, std::ios::binary);
    std::stringstream buf;
    buf << in.rdbuf();
    char hex[17];
    std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(rig::fnv1a64(buf.str())));
    meta.cameras = cameras_file + " " + hex;
  }
  meta.patterns = t.patterns;
  meta.seed = t.seed;
  meta.settings = settings_text(t, s.servo_sigma);

  const StereoForwardMap forward(rig.powercube7, cameras);
  std::ofstream snap;
  if (!snapshots_file.empty()) {
    snap.open(snapshots_file);
    if (!snap) throw UsageError("cannot write " + snapshots_file);
    snap << "patterns,node_i,node_j,node_k,ev0_re,ev0_im,ev1_re,ev1_im,ev2_re,ev2_im,ev3_re,ev3_im\n";
  }
  const int centre = centre_node(t.lattice);
  const auto cc = t.lattice.coords(centre);
  ProgressBar bar(!quiet);
  const std::int64_t every = snap.is_open() ? std::max(1, s.snapshot_every) : std::max<std::int64_t>(1, t.patterns / 1000);
  const std::int64_t bar_every = std::max<std::int64_t>(1, t.patterns / 1000);
  TrainingStats stats;
  const KsomModel model = train_ksom(
      forward, rig.workspace, t, &stats,
      [&](std::int64_t done, std::int64_t total, const KsomModel& m) {
        if (snap.is_open() && (done % s.snapshot_every == 0 || done == total)) {
          const auto ev = node_eigenvalues(m, forward, centre, s.servo_sigma);
          snap << done << ',' << cc[0] << ',' << cc[1] << ',' << cc[2];
          for (int k = 0; k < 4; ++k) snap << ',' << ev[k].real() << ',' << ev[k].imag();
          snap << '\n';
        }
        if (done % bar_every == 0 || done == total) bar.update(done, total);
      },
      std::min(every, bar_every));
  const double seconds = bar.elapsed();
  save_model(out, model, meta);
  std::fprintf(stderr,
               "ksom_train: %lld patterns on %dx%dx%d (W = diag(%g,%g,%g,%g,%g,%g)) in %.2f s, %.0f patterns/s; "
               "%.1f%% of random joint vectors kept; mean |u_t - v1| over the last 1%%: %.3f px; %s\nwrote %s\n",
               static_cast<long long>(t.patterns), t.lattice.nx, t.lattice.ny, t.lattice.nz, t.weights[0], t.weights[1],
               t.weights[2], t.weights[3], t.weights[4], t.weights[5], seconds, t.patterns / seconds,
               100.0 * stats.patterns / std::max<std::int64_t>(1, stats.tried), stats.mean_error_last_px,
               polish_text(t, stats).c_str(), out.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return ctrl::run_main("ksom_train", run, argc, argv); }
