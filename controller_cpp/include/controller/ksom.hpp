// Kohonen self-organizing map that learns the inverse Jacobian from stereo image
// space (4-D) to the six active joints of the PowerCube arm (seed 1, Sections 3
// and 6; DESIGN.md §5). No I/O: the forward map is passed in.
#pragma once

#include <Eigen/Dense>

#include <array>
#include <cstdint>
#include <vector>

namespace ctrl {

using Vec4 = Eigen::Matrix<double, 4, 1>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat64 = Eigen::Matrix<double, 6, 4>;

// A 3-D lattice of nodes; node index = (i * ny + j) * nz + k, coordinates 0-based.
struct Lattice {
  int nx = 7, ny = 7, nz = 7;
  int size() const { return nx * ny * nz; }
  int index(int i, int j, int k) const { return (i * ny + j) * nz + k; }
  std::array<int, 3> coords(int index) const {
    return {index / (ny * nz), (index / nz) % ny, index % nz};
  }
  bool operator==(const Lattice& o) const { return nx == o.nx && ny == o.ny && nz == o.nz; }
};

// The learned map. A is stored in scaled joint space: joint motion = W^{-1/2} A Δu.
struct KsomModel {
  Lattice lattice;
  Vec6 weights = Vec6::Ones();          // diagonal of W (joints 1..6)
  std::vector<Vec4> w;                  // image-space centres, px
  std::vector<Vec6> theta;              // joint vectors, rad
  std::vector<Mat64> A;                 // local inverse Jacobians (scaled), rad/px

  Vec6 w_inv_sqrt() const { return weights.cwiseSqrt().cwiseInverse(); }
  int size() const { return lattice.size(); }
};

// Image features of the tip for a joint vector: u = f(θ).
class ForwardMap {
 public:
  virtual ~ForwardMap() = default;
  virtual Vec4 operator()(const Vec6& q) const = 0;
};

// x(t) = initial · (final/initial)^(t/T), t/T = fraction of the run.
struct Decay {
  double initial = 1, final = 1;
  double at(double fraction) const;
};

struct TrainingSchedule {
  Decay epsilon{1.0, 0.05};        // learning rate of w
  Decay epsilon_prime{0.9, 0.045}; // learning rate of θ and A
  Decay sigma{2.5, 0.1};           // neighbourhood width of w and of the coarse/fine move, lattice units
  Decay sigma_prime{2.5, 0.1};     // neighbourhood width of θ and A
  double h_cutoff = 1e-3;          // nodes with h and h' below this are left out
  double min_dv_px = 1e-3;         // A is not updated when |Δv| is below this (ill-conditioned step)
  double max_correction_rad = 0;   // > 0: bound on |W^{-1/2}A(v0 - w)|∞ in the θ update (trust region)
  bool clamp_nodes = false;        // keep θ_γ within the joint limits
};

struct InitSettings {
  Vec6 theta_centre = Vec6::Zero();  // θ_γ = centre + N(0, theta_noise²)
  double theta_noise = 0.1;          // rad
  double a_noise = 3e-4;             // A_γ entries ~ N(0, a_noise²), rad/px (~0.1 rad/m at 3 mm/px)
};

class Prng;

// w_γ on a regular grid over the image of a Cartesian box, θ_γ and A_γ random.
// `grid_point(i, j, k)` gives the features of the lattice node's grid point.
template <typename GridFeatures>
KsomModel initial_model(const Lattice& lattice, const Vec6& weights, const InitSettings& init,
                        GridFeatures grid_point, Prng& prng);

struct StepResult {
  int winner = 0;
  Vec6 theta0, theta1;
  Vec4 v0, v1;
  double error_px = 0;  // |u_t - v1|
};

// One training step of DESIGN.md §5 per call; joint limits clamp θ0 and θ1.
class KsomTrainer {
 public:
  KsomTrainer(KsomModel& model, const ForwardMap& forward, const Vec6& q_min, const Vec6& q_max,
              const TrainingSchedule& schedule);
  StepResult step(const Vec4& u_target, double fraction);

 private:
  struct Member {
    int index;
    double h, h_prime;
  };
  void neighbourhood(int winner, double sigma, double sigma_prime);

  KsomModel& model_;
  const ForwardMap& forward_;
  Vec6 q_min_, q_max_, w_inv_sqrt_;
  TrainingSchedule schedule_;
  std::vector<Member> members_;
};

// Index of the node nearest to u (brute force; ties to the lowest index).
int nearest_node(const std::vector<Vec4>& w, const Vec4& u);

// Σ_γ h_γ A_γ / s around `centre` with h_γ = exp(-|centre - γ|² / 2σ²) (scaled space).
Mat64 blended_a(const KsomModel& model, int centre, double sigma, double h_cutoff = 1e-6);

// The servo's view of a trained model: per winner the blended inverse Jacobian
// W^{-1/2} s⁻¹ Σ h A (precomputed, since after training h depends on the winner
// only), and an exact nearest-node search that starts from the previous winner.
class KsomServoMap {
 public:
  KsomServoMap(const KsomModel& model, double servo_sigma);

  // Exact nearest node: a descent over lattice neighbours from `start`, then a
  // check of every node within twice the found distance (Orchard's bound,
  // using per-node lists sorted by centre distance). start < 0: brute force.
  int winner(const Vec4& u, int start) const;
  // W^{-1/2} s⁻¹ Σ h A at a winner: joint motion per image motion, rad/px.
  const Mat64& inverse_jacobian(int winner) const { return blended_[winner]; }
  const KsomModel& model() const { return model_; }
  // Nodes examined by the last winner() call (diagnostics and benchmarks).
  int last_examined() const { return examined_; }

 private:
  const KsomModel& model_;
  std::vector<Mat64> blended_;
  std::vector<std::vector<int>> lattice_neighbours_;
  // For each node: all nodes sorted by centre distance, with that distance.
  std::vector<std::vector<std::pair<double, int>>> by_distance_;
  mutable int examined_ = 0;
};

}  // namespace ctrl

#include "controller/ksom_init.ipp"
