// Seed 1's checks of a trained KSOM (Figs. 3-5) and a kinematic closed-loop
// simulation of the 7-DOF servo (used by the tests, ksom_analyze and bench).
#pragma once

#include <functional>
#include <vector>

#include "controller/ksom.hpp"
#include "controller/stereo_model.hpp"

namespace ctrl {

// The node the paper calls (4,4,4) in a 7×7×7 lattice: the centre node.
int centre_node(const Lattice& lattice);

// Eigenvalues of LJ(θ_γ) · W^{-1/2} s⁻¹ Σ h A around node γ (4 of them; complex
// in general), sorted by real part. 1 everywhere means the map is (LJ)⁺.
Eigen::Vector4cd node_eigenvalues(const KsomModel& model, const StereoForwardMap& forward, int node,
                                  double sigma);

// Open-loop positioning at a node centre: target u = w_γ, the coarse and fine
// moves of the map (h at `sigma`), errors in px and mm (against the point the
// target features triangulate to).
struct CentreError {
  double coarse_px = 0, fine_px = 0, fine_mm = 0;
};
CentreError centre_error(const KsomModel& model, const StereoForwardMap& forward, int node, double sigma);

// Least-squares stereo triangulation with the camera models, m.
Eigen::Vector3d triangulate(const StereoForwardMap& forward, const Vec4& u, const Eigen::Vector3d& start);

// Joints whose tip is at p (damped least squares on the kinematics from `seed`).
Vec6 joints_for_point(const StereoForwardMap& forward, const Eigen::Vector3d& p, const Vec6& seed);

// Kinematic closed loop: q += θ̇ dt (θ̇ saturated to the velocity limits, q to the
// joint limits), the law sees u_c = f(q) and the target of that instant.
using VelocityLaw = std::function<Vec6(const Vec6& q, const Vec4& u_c, const Vec4& u_t, const Vec4& udot_t)>;
struct ServoRun {
  std::vector<double> error_px;    // |u_t − f(q)| per step (true features, no delay, no noise)
  std::vector<double> error_mm;    // |tip − target point| per step
  std::vector<Vec6> q;             // joints at each step (before the step's command)
  std::vector<Vec4> u_seen;        // the features the law saw (delayed, noisy)
  Vec6 q_final;
  Vec6 travel = Vec6::Zero();      // Σ |Δq_i| per joint, rad
};
// The rig's measurement path in the kinematic loop: the law sees the tip and
// target features of the image taken `delay_s` ago (tip joints linear between
// steps) plus N(0, noise_px²) per coordinate of each; it gets the current
// joints (ARM_STATUS is fresher than the image). Errors are scored at the
// current time (true tip against true target, as the rig's scenario does).
struct PlantOptions {
  double delay_s = 0;
  double noise_px = 0;
  std::uint64_t seed = 1;
};
ServoRun run_servo(const StereoForwardMap& forward, const Vec6& q0,
                   const std::function<Eigen::Vector3d(double t)>& target_point, const VelocityLaw& law,
                   double dt, int steps, const PlantOptions& plant = {});

// Issue 14's diagnosis along a recorded trajectory (the model is used here
// only, never in the law): per step the error of the learnt inverse
// ‖LJ(θ)·Ā(u)·P − P‖ (P = LJ(LJ)⁺, the projector onto the image motions the
// arm can make — two views of one point — so the untrained fourth direction
// does not count; spectral norm; 0 for the exact inverse) at the actual joints and at the winner's θ_γ, the null-space drift
// ‖θ − θ_map(u)‖ (rad) and the jump ‖Ā_k − Ā_{k−1}‖ / ‖Ā_{k−1}‖ when the
// winner changes (0 otherwise).
struct DiagnosisRow {
  double error_px = 0, error_mm = 0;
  int winner = -1;
  double inverse_error_actual = 0, inverse_error_node = 0, drift_rad = 0, a_jump = 0;
};
std::vector<DiagnosisRow> diagnose(const StereoForwardMap& forward, const KsomServoMap& map,
                                   const KsomServoOptions& options, const ServoRun& run);

}  // namespace ctrl
