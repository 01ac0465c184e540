// The 7-DOF servo laws as objects that own their state between steps (the
// pure formulas are in laws.hpp). One type per law family, as ViSP's vpServo
// keeps its variants: ibvs-global and ibvs-local are one IbvsLaw whose
// interaction matrix is taken at the current or at the desired (target) joints.
// Adding a law: a kind and its name (law_names), a type here, a case in make_arm_law.
#pragma once

#include <array>
#include <cstdint>
#include <memory>

#include "controller/ksom.hpp"
#include "controller/law_names.hpp"
#include "controller/laws.hpp"
#include "controller/settings.hpp"
#include "controller/stereo_model.hpp"
#include "rig_common/config.hpp"

namespace ctrl {

// One valid VISION_FEATURES sample as a law sees it.
struct ArmSample {
  std::int64_t utime = 0;      // of the message, µs
  Vec4 u_c = Vec4::Zero();     // tip features, px
  Vec4 u_t = Vec4::Zero();     // target features, px
  Vec4 udot_t = Vec4::Zero();  // target image velocity fed forward (zero when off), px/s
  const Vec6* q = nullptr;     // measured joints 1-6 (nullptr: no ARM_STATUS yet)
  std::int64_t q_utime = 0;    // when q was measured, µs
  std::int64_t image_utime = 0;     // when the images of u_c were taken, µs
  const Vec6* q_image = nullptr;    // measured joints at image_utime (nullptr: not known)
};

struct ArmStep {
  Vec6 qdot = Vec6::Zero();                     // rad/s, joints 1-6, before saturation
  std::array<std::int16_t, 3> winner{-1, -1, -1};  // KSOM winner, lattice coordinates (-1: none)
};

class ArmLaw {
 public:
  virtual ~ArmLaw() = default;
  // A step needs fresh measured joints (else the controller holds the arm).
  virtual bool needs_joints() const = 0;
  virtual ArmStep step(const ArmSample& x) = 0;
  // The controller held the arm (invalid or stale input): forget what assumes continuity.
  virtual void hold() {}
};

// On-line refinement while servoing (controller --learn): pairs of
// (tip features, joints at that image's time) at least min_du_px apart and at
// most max_span_s apart refine the map (KsomServoMap::refine).
struct KsomLearning {
  bool on = false;
  KsomRefineSettings refine;
  double max_span_s = 0.5;
};

// seed 1 §6.3 and issue 14: θ̇ = Ā(u_c)(u̇_t + kp e + K_i ∫e) + K_n N (θ_map − q)
// (ksom_law). Owns the model and its servo map, the winner the next search
// starts from, the integral, and the refinement's last measured pair.
class KsomLaw final : public ArmLaw {
 public:
  // Integration steps are at most this long: a gap in the features is not integrated.
  static constexpr double kMaxIntegralStepS = 0.1;

  KsomLaw(std::unique_ptr<KsomModel> model, double servo_sigma, const KsomServoOptions& options, double kp,
          const KsomLearning& learning = {});
  // The null-space pull, the delay compensation and the coarse approach work on the measured joints.
  bool needs_joints() const override {
    return options_.null_gain > 0 || options_.delay_compensation || options_.coarse_approach_px > 0;
  }
  ArmStep step(const ArmSample& x) override;
  void hold() override;
  // The model with the refined servo map (for save_model), and the refinement's counts.
  KsomModel refined_model() const { return map_.refined_model(); }
  std::int64_t refinements() const { return refinements_; }
  std::int64_t refusals() const { return refusals_; }

 private:
  void learn(const ArmSample& x);

  std::unique_ptr<KsomModel> model_;
  KsomServoMap map_;  // refers to *model_
  KsomServoOptions options_;
  double kp_;
  KsomLearning learning_;
  int winner_ = -1;
  int target_winner_ = -1;
  Vec4 integral_ = Vec4::Zero();
  std::int64_t previous_utime_ = -1;
  bool have_anchor_ = false;          // the refinement's previous pair
  Vec4 anchor_u_ = Vec4::Zero();
  Vec6 anchor_q_ = Vec6::Zero();
  std::int64_t anchor_utime_ = 0;
  std::int64_t refinements_ = 0, refusals_ = 0;
};

// seed 1 Eq. (12): θ̇ = W^{-1/2}(LJ W^{-1/2})⁺ (u̇_t + kp e) with LJ from the
// model, at the current joints (ibvs-global; vpServo's CURRENT) or at the
// joints of the target (ibvs-local; DESIRED), recomputed when the target
// features move by more than `relinearize_px`.
class IbvsLaw final : public ArmLaw {
 public:
  enum class Interaction { current, desired };
  IbvsLaw(const rig::Rig& rig, Interaction interaction, const Vec6& weights, double kp, double relinearize_px);
  bool needs_joints() const override { return true; }
  ArmStep step(const ArmSample& x) override;

 private:
  StereoForwardMap forward_;
  Interaction interaction_;
  Vec6 w_inv_sqrt_;
  double kp_, relinearize_px_;
  // desired: (LJ)⁺ at the target and the target features it belongs to.
  bool have_desired_ = false;
  Vec4 desired_u_ = Vec4::Zero();
  Mat64 desired_pinv_ = Mat64::Zero();
};

// The target's image velocity from successive target features, low-passed
// per message with `smoothing` (1 = raw): the feed-forward u̇_t.
class TargetVelocity {
 public:
  // A target faster than `jump_px_s` between two feature messages jumped to a
  // new set point: no velocity to feed forward (the derivative of a step is an
  // impulse), and jumped() says so until the next update.
  TargetVelocity(double smoothing, double jump_px_s) : smoothing_(smoothing), jump_px_s_(jump_px_s) {}
  const Vec4& update(const Vec4& u_t, std::int64_t utime);
  bool jumped() const { return jumped_; }
  void reset();

 private:
  double smoothing_, jump_px_s_;
  bool have_previous_ = false, jumped_ = false;
  Vec4 previous_ = Vec4::Zero(), velocity_ = Vec4::Zero();
  std::int64_t previous_utime_ = 0;
};

// settings.law with the gains of `settings`; `model` is required for ksom (and owned by the law).
std::unique_ptr<ArmLaw> make_arm_law(const rig::Rig& rig, const ArmSettings& settings,
                                     std::unique_ptr<KsomModel> model);

}  // namespace ctrl
