// Test helpers for registration against ground truth: the Stanford bunny scans' bun.conf poses and
// the pose error figures (rotation angle, translation at a point of the template).
#pragma once

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "pipeline/fs.h"
#include "pipeline/geometry.h"

namespace closecap::testing {

// bun.conf: "bmesh FILE tx ty tz qx qy qz qw" per scan; returns common_from_scan per file, with
// p_common = R(q)^T p_scan + t (tests/data/bunny_scans/CONF_CONVENTION.txt). Empty when unreadable.
inline std::map<std::string, Mat4> ReadBunConf(const fs::path& dir) {
  std::map<std::string, Mat4> out;
  std::ifstream in(dir / "bun.conf");
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string tag, file;
    double tx, ty, tz, qx, qy, qz, qw;
    if (!(ls >> tag >> file >> tx >> ty >> tz >> qx >> qy >> qz >> qw) || tag != "bmesh") continue;
    Mat4 m = Mat4::Identity();
    m.block<3, 3>(0, 0) = Quat(qw, qx, qy, qz).normalized().toRotationMatrix().transpose();
    m.block<3, 1>(0, 3) = Vec3(tx, ty, tz);
    out[file] = m;
  }
  return out;
}

struct PoseError {
  double rot_deg;
  double trans_m;  // at `template_centre` (a far origin would inflate it through the rotation)
};

inline PoseError Error(const Mat4& est, const Mat4& truth, const Vec3& template_centre) {
  const Mat3 r = est.block<3, 3>(0, 0).transpose() * truth.block<3, 3>(0, 0);
  const double c = std::clamp((r.trace() - 1.0) / 2.0, -1.0, 1.0);
  const Vec3 a = est.block<3, 3>(0, 0) * template_centre + est.block<3, 1>(0, 3);
  const Vec3 b = truth.block<3, 3>(0, 0) * template_centre + truth.block<3, 1>(0, 3);
  return {std::acos(c) * 180.0 / M_PI, (a - b).norm()};
}

}  // namespace closecap::testing
