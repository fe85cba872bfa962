// The real Stanford bunny range scans shipped in tests/data/bunny_scans, merged into one oriented cloud
// with bun.conf's poses (for the meshing test and benchmark). Normals: jet fit over 18 neighbours within
// each scan, oriented towards the scanner (+z of the scan's frame: the Cyberware looks down -z), then
// rotated with the scan.
#pragma once

#include <fstream>
#include <map>
#include <string>

#include <Eigen/Geometry>

#include "pipeline/ply/ply.h"
#include "stages/poisson_mesh/poisson_mesh.h"
#include "tests/common/registration_truth.h"

namespace closecap::testing {

inline Result<PointCloud> LoadMergedBunnyScans(const std::string& dir) {
  const std::map<std::string, Mat4> conf = ReadBunConf(dir);
  if (conf.empty()) return NotFound(dir + "/bun.conf missing");
  PointCloud merged;
  int loaded = 0;
  for (const auto& [file, common_from_scan] : conf) {
    if (!std::ifstream(dir + "/" + file)) continue;  // only some scans are shipped
    auto scan = ReadPlyPointCloud(dir + "/" + file);
    if (!scan.ok()) return scan.status();
    scan->colors.clear();
    // A far point on the scanner's axis: orientation by direction, as the scanner is far away.
    Status st = EstimateNormals(&*scan, 18, {Eigen::Vector3d(0, 0, 10)});
    if (!st.ok()) return st.WithContext(dir + "/" + file);
    const Eigen::Matrix3d r = common_from_scan.block<3, 3>(0, 0);
    const Eigen::Vector3d t = common_from_scan.block<3, 1>(0, 3);
    for (size_t i = 0; i < scan->size(); ++i) {
      merged.points.push_back(r * scan->points[i] + t);
      merged.normals.push_back(r * scan->normals[i]);
    }
    ++loaded;
  }
  // tests/data ships bun000, bun045 and bun090 of the scans bun.conf lists.
  if (loaded < 3) return NotFound("fewer than the three shipped bunny scans in " + dir);
  return merged;
}

}  // namespace closecap::testing
