// The servo laws by name: parsed once (from config or --law) into these kinds;
// nothing downstream compares law strings.
#pragma once

#include <optional>
#include <string>

namespace ctrl {

// powercube7 (7-DOF, joint velocities of joints 1-6).
enum class ArmLawKind {
  ksom,         // seed 1 §6.3: the learnt inverse Jacobian (KsomLaw)
  ibvs_global,  // seed 1 Eq. (12), interaction matrix at the current joints (IbvsLaw, current)
  ibvs_local,   // the same at the target's joints (IbvsLaw, desired)
};
// vertical2 (2-DOF, joint torques).
enum class PlanarLawKind {
  pd,      // seed 2 Eq. (15) without the RBF term (PdRbfLaw without RBF)
  pd_rbf,  // seed 2 Eqs. (15)-(17) (PdRbfLaw)
};

// The name in config, on the command line and in CONTROLLER_STATUS.law.
const char* name(ArmLawKind kind);
const char* name(PlanarLawKind kind);
// The kind of a name; nothing for an unknown one.
std::optional<ArmLawKind> arm_law_from_name(const std::string& name);
std::optional<PlanarLawKind> planar_law_from_name(const std::string& name);
// "ksom, ibvs-global, ibvs-local" / "pd, pd-rbf": every name, for messages.
std::string arm_law_names();
std::string planar_law_names();

}  // namespace ctrl
