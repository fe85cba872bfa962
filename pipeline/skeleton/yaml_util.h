// Small helpers that read yaml-cpp nodes and turn every problem into a Status
// that names the file and the key path (internal to closecap_skeleton).
#pragma once

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap::skeleton::internal {

inline Result<YAML::Node> LoadYaml(const std::string& text, const std::string& source) {
  try {
    YAML::Node root = YAML::Load(text);
    if (!root.IsMap()) return InvalidArgument(source + ": expected a YAML mapping at the top level");
    return root;
  } catch (const YAML::Exception& e) {
    return InvalidArgument(source + ": YAML parse error at line " + std::to_string(e.mark.line + 1) + ": " +
                           e.msg);
  }
}

inline Result<std::string> GetString(const YAML::Node& node, const std::string& key, const std::string& where) {
  const YAML::Node v = node[key];
  if (!v) return InvalidArgument(where + ": missing key '" + key + "'");
  if (!v.IsScalar()) return InvalidArgument(where + "." + key + ": expected a string");
  return v.as<std::string>();
}

inline Result<double> GetDouble(const YAML::Node& v, const std::string& where) {
  if (!v || !v.IsScalar()) return InvalidArgument(where + ": expected a number");
  try {
    return v.as<double>();
  } catch (const YAML::Exception&) {
    return InvalidArgument(where + ": '" + v.as<std::string>() + "' is not a number");
  }
}

inline Result<int> GetInt(const YAML::Node& v, const std::string& where) {
  if (!v || !v.IsScalar()) return InvalidArgument(where + ": expected an integer");
  try {
    return v.as<int>();
  } catch (const YAML::Exception&) {
    return InvalidArgument(where + ": '" + v.as<std::string>() + "' is not an integer");
  }
}

// A fixed-size list of numbers.
inline Result<std::vector<double>> GetNumbers(const YAML::Node& v, size_t n, const std::string& where) {
  if (!v) return InvalidArgument(where + ": missing");
  if (!v.IsSequence() || v.size() != n)
    return InvalidArgument(where + ": expected a list of " + std::to_string(n) + " numbers");
  std::vector<double> out;
  for (size_t i = 0; i < n; ++i) {
    CLOSECAP_ASSIGN_OR_RETURN(double d, GetDouble(v[i], where + "[" + std::to_string(i) + "]"));
    out.push_back(d);
  }
  return out;
}

inline Result<Vec3> GetVec3(const YAML::Node& v, const std::string& where) {
  CLOSECAP_ASSIGN_OR_RETURN(std::vector<double> d, GetNumbers(v, 3, where));
  return Vec3(d[0], d[1], d[2]);
}

// Quaternion written [w, x, y, z]; must be close to unit length.
inline Result<Quat> GetQuatWxyz(const YAML::Node& v, const std::string& where) {
  CLOSECAP_ASSIGN_OR_RETURN(std::vector<double> d, GetNumbers(v, 4, where));
  Quat q(d[0], d[1], d[2], d[3]);
  if (std::abs(q.norm() - 1.0) > 1e-3)
    return InvalidArgument(where + ": quaternion [w, x, y, z] has norm " + std::to_string(q.norm()) +
                           ", expected 1");
  return q.normalized();
}

// Numbers for the YAML writers: %.9g, tiny values written as 0 (round trip through the parsers).
inline std::string Num(double v) {
  char b[40];
  std::snprintf(b, sizeof(b), "%.9g", std::abs(v) < 5e-13 ? 0.0 : v);
  return b;
}
inline std::string V3Text(const Vec3& v) { return "[" + Num(v.x()) + ", " + Num(v.y()) + ", " + Num(v.z()) + "]"; }
inline std::string QText(Quat q) {
  q.normalize();
  return "[" + Num(q.w()) + ", " + Num(q.x()) + ", " + Num(q.y()) + ", " + Num(q.z()) + "]";
}

}  // namespace closecap::skeleton::internal
