// Test helper: sessions of configs/sample.yaml for tests that build their own database config.
#pragma once

#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <string>

namespace closecap::testing {

// The sample config's session paths are relative to configs/: make them absolute so that a config written
// to a temporary folder still finds the sessions, marker sets, skeletons and layouts.
inline void MakeSessionPathsAbsolute(YAML::Node* session, const std::filesystem::path& source_dir) {
  for (const char* key : {"path", "marker_set", "skeleton", "marker_layout"})
    if ((*session)[key])
      (*session)[key] = ((source_dir / "configs") / (*session)[key].as<std::string>()).lexically_normal().string();
}

// A copy of session `id` of configs/sample.yaml with absolute paths (a null node if there is none).
inline YAML::Node SampleSession(const std::string& id, const std::filesystem::path& source_dir) {
  YAML::Node root = YAML::LoadFile((source_dir / "configs" / "sample.yaml").string());
  YAML::Node s;
  for (const auto& n : root["sessions"])
    if (n["id"].as<std::string>() == id) s = YAML::Clone(n);
  if (s) MakeSessionPathsAbsolute(&s, source_dir);
  return s;
}

}  // namespace closecap::testing
