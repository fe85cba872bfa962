// The real Stanford bunny range scans shipped in tests/data/bunny_scans, merged into one oriented cloud
// with bun.conf's poses (for the meshing test and benchmark). Normals: jet fit over 18 neighbours within
// each scan, oriented towards the scanner (+z of the scan's frame: the Cyberware looks down -z), then
// rotated with the scan.
#pragma once

#include <fstream>
#include <sstream>
#include <string>

#include <Eigen/Geometry>

#include "pipeline/ply/ply.h"
#include "stages/poisson_mesh/poisson_mesh.h"

namespace closecap::testing {

inline Result<PointCloud> LoadMergedBunnyScans(const std::string& dir) {
  std::ifstream conf(dir + "/bun.conf");
  if (!conf) return NotFound(dir + "/bun.conf missing");
  PointCloud merged;
  std::string line;
  int loaded = 0;
  while (std::getline(conf, line)) {
    std::istringstream ls(line);
    std::string kw, file;
    double tx, ty, tz, qx, qy, qz, qw;
    if (!(ls >> kw) || kw != "bmesh") continue;
    ls >> file >> tx >> ty >> tz >> qx >> qy >> qz >> qw;
    if (!std::ifstream(dir + "/" + file)) continue;  // only some scans are shipped
    auto scan = ReadPlyPointCloud(dir + "/" + file);
    if (!scan.ok()) return scan.status();
    scan->colors.clear();
    // A far point on the scanner's axis: orientation by direction, as the scanner is far away.
    Status st = EstimateNormals(&*scan, 18, {Eigen::Vector3d(0, 0, 10)});
    if (!st.ok()) return st.WithContext(dir + "/" + file);
    // CONF_CONVENTION.txt: p_common = R(q)^T * p_scan + t.
    const Eigen::Matrix3d rt = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix().transpose();
    for (size_t i = 0; i < scan->size(); ++i) {
      merged.points.push_back(rt * scan->points[i] + Eigen::Vector3d(tx, ty, tz));
      merged.normals.push_back(rt * scan->normals[i]);
    }
    ++loaded;
  }
  // tests/data ships bun000, bun045 and bun090 of the scans bun.conf lists.
  if (loaded < 3) return NotFound("fewer than the three shipped bunny scans in " + dir);
  return merged;
}

}  // namespace closecap::testing
