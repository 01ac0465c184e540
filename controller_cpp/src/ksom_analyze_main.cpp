// ksom_analyze: seed 1's checks of a trained KSOM as CSV: eigenvalues of
// LJ·W^{-1/2}·ΣhA at every node (Fig. 4) and the positioning error at every
// node centre (Fig. 5). Fig. 3 (eigenvalues at the centre node during
// training) is written by `ksom_train --snapshots`.
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>

#include "controller/analysis.hpp"
#include "controller/cli.hpp"
#include "controller/model_file.hpp"
#include "controller/settings.hpp"

using namespace ctrl;

namespace {

const char* kHelp = R"(usage: ksom_analyze [options]

  --rig NAME          rig the model belongs to (default powercube7)
  --model FILE        model file (default: <rig>.model of config/controller.yaml)
  --cameras FILE      camera model to evaluate with (default: the configured one)
  --eigenvalues FILE  CSV: node, eigenvalues (re, im) of LJ(θ_γ)·W^-1/2·ΣhA   [ksom_eigenvalues.csv]
  --errors FILE       CSV: node, coarse/fine positioning error at w_γ (px, mm) [ksom_centre_errors.csv]
  --help              this text
Prints a summary (share of nodes with the three non-null eigenvalues within
0.2 of 1, error quantiles) on stdout.
)";

int run(int argc, char** argv) {
  std::string rig_name = "powercube7", model_path, cameras_file, eig_file = "ksom_eigenvalues.csv",
              err_file = "ksom_centre_errors.csv";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kHelp;
      return 0;
    } else if (take_option(argc, argv, i, "--rig", &rig_name) || take_option(argc, argv, i, "--model", &model_path) ||
               take_option(argc, argv, i, "--cameras", &cameras_file) ||
               take_option(argc, argv, i, "--eigenvalues", &eig_file) ||
               take_option(argc, argv, i, "--errors", &err_file)) {
    } else {
      throw UsageError("unknown argument '" + a + "' (see --help)");
    }
  }
  const rig::Rig rig = rig::load_rig(rig_name);
  const ArmSettings s = load_arm_settings(rig, rig::process_config("controller", rig.name));
  if (model_path.empty()) model_path = s.model_path;
  ModelMetadata meta;
  const KsomModel m = load_model_for(model_path, rig.name, rig::config_hash(rig.name), &meta);
  const StereoForwardMap forward(rig.powercube7, cameras_file.empty() ? rig.cameras : load_cameras(cameras_file, rig.name));

  std::ofstream eig(eig_file), err(err_file);
  if (!eig) throw UsageError("cannot write " + eig_file);
  if (!err) throw UsageError("cannot write " + err_file);
  eig << "node_i,node_j,node_k,interior,ev0_re,ev0_im,ev1_re,ev1_im,ev2_re,ev2_im,ev3_re,ev3_im\n";
  err << "node_i,node_j,node_k,interior,coarse_px,fine_px,fine_mm\n";
  int good = 0, good_interior = 0, interior_nodes = 0;
  std::vector<double> fine_mm;
  for (int idx = 0; idx < m.size(); ++idx) {
    const auto c = m.lattice.coords(idx);
    const bool interior = c[0] > 0 && c[1] > 0 && c[2] > 0 && c[0] < m.lattice.nx - 1 && c[1] < m.lattice.ny - 1 &&
                          c[2] < m.lattice.nz - 1;
    const Eigen::Vector4cd ev = node_eigenvalues(m, forward, idx, s.servo_sigma);
    eig << c[0] << ',' << c[1] << ',' << c[2] << ',' << interior;
    for (int k = 0; k < 4; ++k) eig << ',' << ev[k].real() << ',' << ev[k].imag();
    eig << '\n';
    bool ok = std::abs(ev[0]) < 0.2;
    for (int k = 1; k < 4; ++k) ok &= std::abs(ev[k] - 1.0) < 0.2;
    good += ok;
    interior_nodes += interior;
    good_interior += ok && interior;
    const CentreError e = centre_error(m, forward, idx, s.servo_sigma);
    err << c[0] << ',' << c[1] << ',' << c[2] << ',' << interior << ',' << e.coarse_px << ',' << e.fine_px << ','
        << e.fine_mm << '\n';
    fine_mm.push_back(e.fine_mm);
  }
  std::sort(fine_mm.begin(), fine_mm.end());
  std::printf("model %s: %dx%dx%d, W = diag(%g,%g,%g,%g,%g,%g), %lld patterns, seed %llu, cameras %s\n",
              model_path.c_str(), m.lattice.nx, m.lattice.ny, m.lattice.nz, m.weights[0], m.weights[1], m.weights[2],
              m.weights[3], m.weights[4], m.weights[5], static_cast<long long>(meta.patterns),
              static_cast<unsigned long long>(meta.seed), meta.cameras.c_str());
  std::printf("eigenvalues within 0.2 of 1 (and one within 0.2 of 0): %d/%d nodes, %d/%d interior nodes\n", good,
              m.size(), good_interior, interior_nodes);
  std::printf("positioning error at the node centres (fine move): median %.2f mm, 90%% %.2f mm, max %.2f mm\n",
              fine_mm[fine_mm.size() / 2], fine_mm[fine_mm.size() * 9 / 10], fine_mm.back());
  std::printf("wrote %s, %s\n", eig_file.c_str(), err_file.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return ctrl::run_main("ksom_analyze", run, argc, argv); }
