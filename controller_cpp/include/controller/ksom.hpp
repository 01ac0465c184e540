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
using Mat66 = Eigen::Matrix<double, 6, 6>;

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
  // After on-line refinement (KsomServoMap::refine): the servo map's per-node
  // Ā_γ (joint space, rad/px) for servo_sigma `refined_servo_sigma`; empty for a
  // model straight from training (Ā_γ is then computed from A).
  std::vector<Mat64> servo_refined;
  double refined_servo_sigma = 0;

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

// How the servo reads the map (issue 14). Defaults: the paper-literal law.
struct KsomServoOptions {
  // false: Ā = the winner's precomputed W^{-1/2} s⁻¹ Σ h A (piecewise constant).
  // true: Ā(u) = Σ_γ h_γ(u) Ā_γ / Σ h over the `neighbours` nearest nodes with
  // h_γ = exp(-d_γ²/2ρ²) − exp(-d_{k+1}²/2ρ²), d_γ = |u − w_γ|, ρ = rho × node
  // spacing: continuous in u (a node enters and leaves the set with weight 0).
  bool continuous = false;
  int neighbours = 16;
  double rho = 0.5;           // × median distance between lattice-neighbour centres
  // Null-space pull θ̇ += K_n N(u) (θ_map(u) − θ) towards the coarse move of
  // Eq. (28); the projector N = I − Ā Ḡ with Ḡ blended like Ā from the
  // per-node (W-metric, rank-r) Ā_γ⁺ precomputed at start (N_γ = I − Ā_γ Ā_γ⁺
  // at a node). 0: off.
  double null_gain = 0;       // s⁻¹
  int null_rank = 3;          // rank of Ā_γ whose complement N_γ projects on (3: LJ is rank 3)
  // A blended projector is not a projector: its range leaks into the range of
  // the blended Ā, and a P loop turns that leak into a steady-state error. Each
  // correction p -= Ā (Ḡ p) cuts the leak by one more order. 0: the plain blend.
  int null_corrections = 1;
  // Integral action on the image error (the map's inverse error leaves a
  // velocity-proportional lag under feed-forward): v += K_i ∫e, the integral
  // leaking with `integral_leak_s` (0: none) and clamped to ±integral_limit px·s.
  double integral_gain = 0;   // s⁻²; 0: off
  double integral_leak_s = 10;
  double integral_limit = 5;
  // Feature-delay compensation: the features are ≈ 40 ms old when they arrive;
  // the error is predicted to the time of the measured joints θ: the tip by
  // u_c + Ḡ(θ − θ_image) (Ḡ, the blended W-metric Ā⁺, is the map's own
  // estimate of LJ; θ_image the measured joints when the image was taken), the
  // target by its fed-forward image velocity over the same interval. Needs
  // both joint vectors (else no prediction).
  bool delay_compensation = false;
  // Gates (0: always on): the pull acts in proportion to min(1, |u̇_t + kp ê| /
  // motion_gate_px_s) — on while the law asks for image motion, the approach
  // to a still target included — and the integral to min(1, |u̇_t| / it), the
  // fed-forward target velocity: a still target is settled by the P law alone.
  // Measured in the rig: with both always on, positioning decayed with a time
  // constant of seconds (the PI pole near −K_i/kp; the pull's leak through the
  // map's inexact null space) and ended at 0.1–0.3 px; gated 0.015 px. Gating
  // the pull by |u̇_t| too left it off in the approach: the line then 10.8 mm.
  double motion_gate_px_s = 0;
  // > 0: the pull's gate is min(1, |u̇_t| / motion_gate_px_s + |ê| / pull_full_error_px) instead, so
  // that at a still target it fades with the error. Gated as above the pull is full from
  // |ê| = motion_gate_px_s / kp (0.33 px) on, and its leak through the map's inexact null space (a
  // task velocity ∝ K_n) balances the P term off the target: training seed 2 held positioning 0.62 px
  // off (min-norm map) and 0.47 px (weighted) in the kinematic study. Fading with |ê|, the leak is
  // O(|ê|) like the P term and the target is reached. 0: the gate above.
  double pull_full_error_px = 0;
  // > 0: far from the target the law moves the joints towards the map's coarse move for the
  // target, θ̇ = kp (θ_map(u_t) − θ) (seed 1's Eq. 28 as the approach), blended with the visual
  // law by c = clamp(|ê| / coarse_approach_px × 2 − 1, 0, 1): all coarse from this error on,
  // all visual below half of it. Needs the measured joints. 0: off.
  double coarse_approach_px = 0;
};

// On-line refinement of the servo map while servoing (issue 14; seed 1's
// future work): the Eq. (27) step with a measured pair (Δu from the tracker,
// Δθ from ARM_STATUS at the two images' times), Broyden's rank-one form.
struct KsomRefineSettings {
  double rate = 0.25;            // η in (0, 1): fraction of the residual removed at u per update
  double min_du_px = 2;          // |Δu| below this is not learnt from (tracker noise ≈ 0.03 px)
  double max_change = 0.2;       // per update, ‖ΔĀ_γ‖_F ≤ this × ‖Ā_γ‖_F
  double min_eigenvalue = 0.2;   // the 3 task eigenvalues of Ḡ_γ Ā_γ' keep real parts ≥ this
};

enum class RefineOutcome { accepted, too_small, outside, not_positive };

// The map blended at one input: Ā (rad/px), Ḡ (its blended left inverse),
// θ_map (the coarse move), plus the nodes used; N (projector onto the map's
// null space in the W metric) is formed only for diagnostics (with_null) or at
// the winner (continuous = false).
struct KsomBlend {
  int winner = -1;
  Mat64 A = Mat64::Zero();
  Mat66 N = Mat66::Zero();
  Eigen::Matrix<double, 4, 6> G = Eigen::Matrix<double, 4, 6>::Zero();  // blend of Ā_γ⁺ (W metric, rank r)
  Vec6 theta_map = Vec6::Zero();
  int nodes = 0;              // nodes with weight > 0
  // The pull direction (I − Ā Ḡ)^(1+corrections) d (see KsomServoOptions): at
  // a node N_γ d exactly; between nodes a blend whose leak into the range of
  // Ā each correction cuts by one more order. Vector products only.
  Vec6 null_step(const Vec6& d, int corrections) const {
    Vec6 p = d;
    for (int i = 0; i <= corrections; ++i) p.noalias() -= A * (G * p);
    return p;
  }
};

// The servo's view of a trained model: per winner the blended inverse Jacobian
// W^{-1/2} s⁻¹ Σ h A (precomputed, since after training h depends on the winner
// only), per node the null-space projector I − Ā_γĀ_γ⁺ in the W metric and the
// offset of the linear coarse move, and exact searches that start from the
// previous winner. Nothing here is computed from a robot or camera model.
class KsomServoMap {
 public:
  KsomServoMap(const KsomModel& model, double servo_sigma, int null_rank = 3);

  // Exact nearest node: a descent over lattice neighbours from `start`, then a
  // check of every node within twice the found distance (Orchard's bound,
  // using per-node lists sorted by centre distance). start < 0: brute force.
  int winner(const Vec4& u, int start) const;
  // W^{-1/2} s⁻¹ Σ h A at a winner: joint motion per image motion, rad/px.
  const Mat64& inverse_jacobian(int winner) const { return blended_[winner]; }
  // W^{-1/2}(I − U_r U_rᵀ)W^{1/2}, U_r the first r left singular vectors of the
  // scaled s⁻¹ΣhA at the node: Ā_γ N_γ-free directions, LJ·N ≈ 0 if Ā ≈ (LJ)⁺.
  const Mat66& null_projector(int node) const { return null_[node]; }
  // θ_map(u) = θ_γ + Ā_γ (u − w_γ) = offset_γ + Ā_γ u (linear coarse move at one node).
  const Vec6& coarse_offset(int node) const { return offset_[node]; }
  // W^{-1/2}-metric rank-r pseudo-inverse of Ā_γ (4×6), precomputed.
  const Eigen::Matrix<double, 4, 6>& map_pseudo_inverse(int node) const { return pinv_[node]; }
  // The k nearest nodes to u as (squared distance, node), exact, ascending
  // (warm-started from `start` by the triangle inequality; start < 0: brute
  // force). k+1 are returned when available (the (k+1)-th sets the kernel's zero).
  void nearest(const Vec4& u, int start, int k, std::vector<std::pair<double, int>>& out) const;
  // Ā, N, θ_map at u (continuous or winner-only, per `options`); N and θ_map
  // only when the pull is on or `with_null` (diagnostics).
  void blend(const Vec4& u, int start, const KsomServoOptions& options, KsomBlend& out,
             bool with_null = false) const;
  // θ_map(u) alone, as blend() gives it (the trained map's coarse move, Eq. 28), without Ā's
  // and Ḡ's blends; `winner` is set to u's nearest node (the next call's start).
  Vec6 coarse_move(const Vec4& u, int start, const KsomServoOptions& options, int& winner) const;
  // On-line refinement at u (the nodes and weights of blend(u, start, options)):
  // Δθ_r = Ā Ḡ Δθ (the null-space part of the measured motion removed: the map
  // cannot learn self-motion), r = Δθ_r − Ā Δu, and each node of the blend
  //   Ā_γ += η (h_γ/s) / Σ(h/s)² · r Δuᵀ / |Δu|²,
  // so that Ā(u) Δu moves η of the way to Δθ_r (η = 1 with one node: Broyden's
  // update). A pair longer than one node spacing, or at a u farther than that
  // from every node (the approach from far outside the map), is not learnt. Each node's change is bounded by max_change; the update is refused
  // when any node's task eigenvalues (Ḡ_γ before × Ā_γ after: the node's own
  // estimate of LJ times its new inverse) would lose the positive real parts the
  // Lyapunov argument of seed 1 §6 needs. An accepted update recomputes the
  // nodes' Ḡ_γ, N_γ and coarse-move offsets (one 6×4 SVD per node, per update,
  // never per servo step).
  RefineOutcome refine(const Vec4& u, int start, const KsomServoOptions& options, const Vec4& du,
                       const Vec6& dtheta, const KsomRefineSettings& settings);
  // The model with this map's (refined) Ā_γ in servo_refined: save it with save_model.
  // (Refinement leaves the coarse move θ_map to the trained map.)
  KsomModel refined_model() const;
  // Median distance between the centres of lattice neighbours, px.
  double node_spacing() const { return spacing_; }
  const KsomModel& model() const { return model_; }
  // Nodes examined by the last winner()/nearest() call (diagnostics and benchmarks).
  int last_examined() const { return examined_; }

 private:
  void winner_only(const Vec4& u, KsomBlend& out) const;   // the blend of the winner alone
  // Ḡ_γ and N_γ of a node from its Ā_γ.
  void derive(int node);
  // The blend's nodes and kernel weights h at u (winner alone: h = 1); returns Σh (0: use the winner).
  double kernel(const Vec4& u, int start, const KsomServoOptions& options, int& winner) const;
  // The last kernel's Σ h [Ā | Ḡ | offset] (the first `length` floats of the blocks), and θ_map from it.
  void sum_blocks(int length, float* sum) const;
  Vec6 blended_theta_map(const float* sum, const Mat64& a, double inv, const Vec4& u) const;
  const KsomModel& model_;
  double servo_sigma_;
  int null_rank_;
  Vec6 w_inv_sqrt_, w_sqrt_;
  std::vector<Mat64> blended_;
  // The trained Ā_γ: the coarse move θ_map(u) = θ_γ + coarse_γ (u − w_γ) stays the trained
  // map's (Eq. 28) when refinement changes blended_ (to the arm's actual configurations).
  std::vector<Mat64> coarse_;
  bool refined_ = false;
  std::vector<Mat66> null_;
  std::vector<Vec6> offset_;
  std::vector<Eigen::Matrix<double, 4, 6>> pinv_;
  // Per node [Ā_γ | Ḡ_γ | offset_γ] (column-major) in one block of one array, as the blend reads
  // them: read from the three vectors above, search, kernel and blend took 302 ns, then 279 ns
  // (controller_bench, 2026-12-24); in single precision the configured step went 272 -> 218 ns
  // (with the kernel's float exp, 2026-12-25).
  static constexpr int kBlockA = 24, kBlockNull = 54, kServoStride = 56;   // Ā; Ā, Ḡ, offset; aligned
  std::vector<float, Eigen::aligned_allocator<float>> servo_blocks_;
  void pack(int node);
  std::vector<std::vector<int>> lattice_neighbours_;
  // For each node: all nodes sorted by centre distance, each with that distance and its
  // centre, so a search walks one contiguous array (the indirection through w cost a
  // third of the k-nearest scan).
  struct Ranked {
    Vec4 w;
    double dist;
    int node;
  };
  std::vector<std::vector<Ranked>> ranked_;
  static constexpr int kMaxNearest = 65;
  // The warm-started exact scan of nearest() into fixed arrays (ascending); returns the count.
  int nearest_fixed(const Vec4& u, int start, int want, double* d2, int* node) const;
  mutable std::array<double, kMaxNearest> near_d2_{};
  mutable std::array<int, kMaxNearest> near_node_{};
  double spacing_ = 1;
  mutable int examined_ = 0;
  // kernel(): nodes and weights of the last blend (no heap: at most 64 nodes).
  mutable std::array<int, 64> kernel_nodes_{};
  mutable std::array<double, 64> kernel_h_{};
  mutable int kernel_count_ = 0;
};

}  // namespace ctrl

#include "controller/ksom_init.ipp"
