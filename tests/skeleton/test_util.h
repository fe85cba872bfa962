#pragma once

#include <string>

#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"

namespace closecap::skeleton::testing {

inline std::string ConfigPath(const std::string& rel) { return std::string(CLOSECAP_SOURCE_DIR) + "/configs/" + rel; }

inline Skeleton Adult() {
  auto sk = LoadSkeleton(ConfigPath("skeletons/adult.yaml"));
  if (!sk.ok()) throw std::runtime_error(sk.status().ToString());
  return *sk;
}

}  // namespace closecap::skeleton::testing
