// config/controller.yaml is the only copy of the controller's settings: every
// key it holds is required, and the law names parse once into kinds.
#include <gtest/gtest.h>

#include <functional>

#include "controller/law_names.hpp"
#include "controller/settings.hpp"

namespace ctrl {
namespace {

// Every key below `node` as a path of keys (mappings are walked, their leaves and the mappings themselves).
void key_paths(const YAML::Node& node, std::vector<std::string>& prefix, std::vector<std::vector<std::string>>& out) {
  for (const auto& item : node) {
    prefix.push_back(item.first.as<std::string>());
    out.push_back(prefix);
    if (item.second.IsMap()) key_paths(item.second, prefix, out);
    prefix.pop_back();
  }
}

std::string dotted(const std::string& rig, const std::vector<std::string>& path) {
  std::string s = rig;
  for (const auto& k : path) s += "." + k;
  return s;
}

// Loading the section with each key removed in turn fails, naming the file and the key.
void every_key_is_required(const std::string& rig_name,
                           const std::function<void(const rig::Rig&, const YAML::Node&)>& load) {
  const rig::Rig rig = rig::load_rig(rig_name);
  const YAML::Node section = rig::process_config("controller", rig_name);
  ASSERT_NO_THROW(load(rig, section));
  std::vector<std::string> prefix;
  std::vector<std::vector<std::string>> paths;
  key_paths(section, prefix, paths);
  ASSERT_GT(paths.size(), 10u);
  for (const auto& path : paths) {
    YAML::Node copy = YAML::Clone(section);
    YAML::Node parent = copy;
    for (size_t i = 0; i + 1 < path.size(); ++i) parent.reset(parent[path[i]]);
    ASSERT_TRUE(parent.remove(path.back())) << dotted(rig_name, path);
    try {
      load(rig, copy);
      ADD_FAILURE() << dotted(rig_name, path) << " removed: loaded without it";
    } catch (const rig::ConfigError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("controller.yaml"), std::string::npos) << what;
      EXPECT_NE(what.find(dotted(rig_name, path) + ": missing"), std::string::npos) << what;
    }
  }
}

TEST(Settings, EveryPowercube7KeyIsRequired) {
  every_key_is_required("powercube7", [](const rig::Rig& r, const YAML::Node& s) { load_arm_settings(r, s); });
}

TEST(Settings, EveryVertical2KeyIsRequired) {
  every_key_is_required("vertical2", [](const rig::Rig& r, const YAML::Node& s) { load_planar_settings(r, s); });
}

TEST(Settings, AnUnknownLawIsAnErrorNamingTheKeyAndTheLaws) {
  const rig::Rig rig = rig::load_rig("vertical2");
  YAML::Node s = YAML::Clone(rig::process_config("controller", "vertical2"));
  s["law"] = "ksom";
  try {
    load_planar_settings(rig, s);
    FAIL() << "law ksom accepted for vertical2";
  } catch (const rig::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("vertical2.law: 'ksom' is not one of pd, pd-rbf"), std::string::npos)
        << e.what();
  }
}

TEST(LawNames, RoundTripAndNothingElse) {
  for (ArmLawKind k : {ArmLawKind::ksom, ArmLawKind::ibvs_global, ArmLawKind::ibvs_local})
    EXPECT_EQ(arm_law_from_name(name(k)), k);
  for (PlanarLawKind k : {PlanarLawKind::pd, PlanarLawKind::pd_rbf}) EXPECT_EQ(planar_law_from_name(name(k)), k);
  EXPECT_EQ(std::string(name(ArmLawKind::ibvs_local)), "ibvs-local");
  EXPECT_EQ(std::string(name(PlanarLawKind::pd_rbf)), "pd-rbf");
  EXPECT_FALSE(arm_law_from_name("pd"));
  EXPECT_FALSE(arm_law_from_name("KSOM"));
  EXPECT_FALSE(planar_law_from_name("ksom"));
  EXPECT_EQ(arm_law_names(), "ksom, ibvs-global, ibvs-local");
  EXPECT_EQ(planar_law_names(), "pd, pd-rbf");
}

}  // namespace
}  // namespace ctrl
