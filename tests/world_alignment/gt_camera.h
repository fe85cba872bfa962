// Test helpers shared by the world-alignment and camera tests: the simulator's
// nominal Kinect v1 intrinsics and the gt camera.csv of a recording.
#pragma once

#include <cstdio>
#include <map>
#include <sstream>
#include <string>

#include "pipeline/geometry.h"
#include "stages/world_alignment/camera.h"

namespace closecap::world::test {

// docs/synth_scene.md: 640x480, fx = fy = 525, principal point at the centre.
inline CameraIntrinsics KinectV1() {
  CameraIntrinsics k;
  k.fx = 525;
  k.fy = 525;
  k.cx = 319.5;
  k.cy = 239.5;
  k.width = 640;
  k.height = 480;
  return k;
}

// gt/recordings/<rec>/camera.csv text (index,exposure_host_ns,x,y,z,qw,qx,qy,qz): index -> world_from_camera.
inline std::map<long, Rigid3> ParseGtCameraCsv(const std::string& text) {
  std::map<long, Rigid3> truth;
  std::istringstream in(text);
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    long idx;
    long long ns;
    double x, y, z, qw, qx, qy, qz;
    if (std::sscanf(line.c_str(), "%ld,%lld,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &idx, &ns, &x, &y, &z, &qw, &qx, &qy, &qz) ==
        9)
      truth[idx] = Rigid3(Quat(qw, qx, qy, qz).normalized(), Vec3(x, y, z));
  }
  return truth;
}

}  // namespace closecap::world::test
