// The control laws as pure functions (no I/O, no state but what is passed in).
// 7-DOF: ksom (seed 1 §6.3), ibvs-global and ibvs-local (seed 1 Eq. 12), all
// returning joint velocities of joints 1..6 (joint 7 is held). 2-DOF: pd and
// pd-rbf (seed 2 Eqs. 15-17) returning joint torques.
#pragma once

#include <Eigen/Dense>

#include <limits>
#include <vector>

#include "controller/ksom.hpp"
#include "controller/stereo_model.hpp"

namespace ctrl {

using Mat46 = Eigen::Matrix<double, 4, 6>;

// Scales v uniformly so that |v_i| <= limit_i for all i (keeps the direction).
Vec6 saturate_uniform(const Vec6& v, const Vec6& limit);
// Clips every component to ±limit_i.
Eigen::Vector2d saturate_each(const Eigen::Vector2d& v, const Eigen::Vector2d& limit);

// ---- 7-DOF ---------------------------------------------------------------
struct KsomLawOutput {
  Vec6 qdot = Vec6::Zero();
  int winner = -1;
  int target_winner = -1;   // the coarse approach's node at u_t (-1: not searched this step)
};
// θ̇ = W^{-1/2} s⁻¹ Σ h A (u̇_t + kp·(u_t − u_c)), winner chosen by u_c and
// searched from `previous_winner` (exact result for any start; -1: brute force).
KsomLawOutput ksom_law(const KsomServoMap& map, const Vec4& u_c, const Vec4& u_t,
                       const Vec4& udot_t, double kp, int previous_winner);
// The issue-14 law: θ̇ = Ā(u_c)(u̇_t + kp(u_t − u_c)) + K_n N(u_c)(θ_map(u_c) − q)
// with Ā, N, θ_map from the map only (KsomServoMap::blend); q, the measured
// joints, is needed only when options.null_gain > 0 (nullptr: no pull).
// Default options give exactly the law above. `integral` (the state of the
// integral action, updated here with the step `dt` s) may be nullptr: no integral.
// `q_image` (the measured joints when u_c's images were taken, `image_age_s`
// before q) is used by options.delay_compensation only. The coarse approach's
// search at u_t starts from `previous_target_winner` (the last step's
// target_winner: the target moves little between steps) or, if -1, from u_c's winner.
KsomLawOutput ksom_law(const KsomServoMap& map, const KsomServoOptions& options, const Vec4& u_c,
                       const Vec4& u_t, const Vec4& udot_t, double kp, int previous_winner, const Vec6* q,
                       Vec4* integral = nullptr, double dt = 0, const Vec6* q_image = nullptr,
                       double image_age_s = 0, int previous_target_winner = -1);

// Moore–Penrose pseudo-inverse of the weighted image Jacobian mapped back to
// joint space: W^{-1/2} (LJ W^{-1/2})⁺ (complete orthogonal decomposition).
Mat64 weighted_pseudo_inverse(const Mat46& lj, const Vec6& w_inv_sqrt);
// θ̇ = kp · W^{-1/2}(LJ(q) W^{-1/2})⁺ e + feed-forward, LJ from the model at q.
Vec6 ibvs_global_law(const StereoForwardMap& model, const Vec6& q, const Vec4& e,
                     const Vec4& udot_t, double kp, const Vec6& w_inv_sqrt);
// Joints whose model features equal u_t, by damped Gauss–Newton from q_start
// (for ibvs-local's linearisation at the target); clamped to the limits.
struct ModelInverse {
  static constexpr int kIterations = 50;
  static constexpr double kDampingPx2 = 1e2;      // λ² of the damped least squares, px²/rad²
  static constexpr double kConvergedPx = 1e-9;    // |u_t − f(q)| at which it stops
};
Vec6 model_inverse(const StereoForwardMap& model, const Vec4& u_t, const Vec6& q_start,
                   int iterations = ModelInverse::kIterations);
// θ̇ = kp · P e + feed-forward, P = W^{-1/2}(LJ(q_t)W^{-1/2})⁺ fixed at the target.
Vec6 ibvs_local_law(const Mat64& pinv_at_target, const Vec4& e, const Vec4& udot_t, double kp);

// ---- 2-DOF (centred image frame x_s, px; robot→image rotation R) -------
// Filled in by load_planar_settings: the gains from config/controller.yaml,
// R and the torque limits from config/rigs.
struct PdRbfParams {
  Eigen::Matrix2d kp = Eigen::Matrix2d::Zero();                    // N·m per (m·px) through Ĵᵀ
  Eigen::Matrix2d kd = Eigen::Matrix2d::Zero();                    // N·m·s/rad
  double kw = 0, kappa = 0, mu = 0;                                // Ŵ update of Eq. (16)
  Eigen::Vector2d estimated_lengths = Eigen::Vector2d::Zero();      // l̂1, l̂2, m
  Eigen::Matrix2d rotation = Eigen::Matrix2d::Identity();          // R(θ), robot → image axes
  std::vector<Eigen::Vector2d> centres;                            // RBF centres, px
  Eigen::Vector2d widths = Eigen::Vector2d::Ones();                // p, px per axis
  bool use_rbf = true;                                             // false: the pd law
  Eigen::Vector2d torque_limit =                                   // N·m (none unless set)
      Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
};
// Centres evenly spaced on the segment from `first` to `last` (seed 2: 8 from [100, 60] to [-100, -60]).
std::vector<Eigen::Vector2d> evenly_spaced(const Eigen::Vector2d& first, const Eigen::Vector2d& last, int n);

using RbfWeights = Eigen::Matrix<double, Eigen::Dynamic, 2>;  // (1 + neurons) × 2, bias row first
// σ(x) = [1, exp(-Σ_k (x_k - c_jk)² / p_k²)]_j.
Eigen::VectorXd rbf_activation(const PdRbfParams& p, const Eigen::Vector2d& x_s);
// Ĵ(q): the Jacobian of Eq. (30) with the estimated lengths, in the rig's
// relative joint angles (q2 measured from link 1).
Eigen::Matrix2d estimated_jacobian(const PdRbfParams& p, const Eigen::Vector2d& q);

struct PdRbfOutput {
  Eigen::Vector2d torque = Eigen::Vector2d::Zero();   // saturated
  RbfWeights weight_rate;                              // dŴ/dt (zero rows when use_rbf is false)
};
// τ = Ĵᵀ Rᵀ Kp x̃ − Kd q̇ + Ŵᵀσ(x_s);
// dŴ/dt = −Kw σ [q̇ − μ Ĵ⁻¹ Rᵀ f(x̃)]ᵀ − κ Kw |x̃| |q̇| Ŵ, f(x̃) = x̃ / (1 + |x̃|).
// |det Ĵ| below which Ĵ⁻¹ in the Ŵ update is replaced by the pseudo-inverse
// (Ĵ is singular only with the arm stretched, q2 = 0), m².
constexpr double kSingularJacobianDet = 1e-9;
PdRbfOutput pd_rbf_law(const PdRbfParams& p, const Eigen::Vector2d& q, const Eigen::Vector2d& qdot,
                       const Eigen::Vector2d& x_s, const Eigen::Vector2d& x_err, const RbfWeights& w_hat);

}  // namespace ctrl
