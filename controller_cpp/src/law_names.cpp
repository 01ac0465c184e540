#include "controller/law_names.hpp"

namespace ctrl {
namespace {

template <typename Kind>
struct Named {
  Kind kind;
  const char* name;
};
// The one list of law names (adding a law: its kind, its name here, its type).
constexpr Named<ArmLawKind> kArmLaws[] = {
    {ArmLawKind::ksom, "ksom"}, {ArmLawKind::ibvs_global, "ibvs-global"}, {ArmLawKind::ibvs_local, "ibvs-local"}};
constexpr Named<PlanarLawKind> kPlanarLaws[] = {{PlanarLawKind::pd, "pd"}, {PlanarLawKind::pd_rbf, "pd-rbf"}};

template <typename Kind, std::size_t N>
const char* name_of(const Named<Kind> (&table)[N], Kind kind) {
  for (const auto& n : table)
    if (n.kind == kind) return n.name;
  return "?";
}

template <typename Kind, std::size_t N>
std::optional<Kind> kind_of(const Named<Kind> (&table)[N], const std::string& name) {
  for (const auto& n : table)
    if (name == n.name) return n.kind;
  return std::nullopt;
}

template <typename Kind, std::size_t N>
std::string names_of(const Named<Kind> (&table)[N]) {
  std::string out;
  for (const auto& n : table) out += (out.empty() ? "" : ", ") + std::string(n.name);
  return out;
}

}  // namespace

const char* name(ArmLawKind kind) { return name_of(kArmLaws, kind); }
const char* name(PlanarLawKind kind) { return name_of(kPlanarLaws, kind); }
std::optional<ArmLawKind> arm_law_from_name(const std::string& name) { return kind_of(kArmLaws, name); }
std::optional<PlanarLawKind> planar_law_from_name(const std::string& name) { return kind_of(kPlanarLaws, name); }
std::string arm_law_names() { return names_of(kArmLaws); }
std::string planar_law_names() { return names_of(kPlanarLaws); }

}  // namespace ctrl
