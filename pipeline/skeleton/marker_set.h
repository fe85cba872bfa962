// Marker sets: which LIBERTY sensor (station) is taped to which skeleton
// segment, and where (configs/marker_sets/*.yaml).
#pragma once

#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/skeleton/skeleton.h"
#include "pipeline/status.h"

namespace closecap::skeleton {

struct SensorPlacement {
  int station = 0;                 // LIBERTY station number, 1..16
  std::string name;                // e.g. right_index_tip
  std::string segment;             // joint name the sensor moves with
  int joint = -1;                  // index of `segment` once bound to a skeleton (BindMarkerSet)
  Rigid3 segment_from_sensor;      // sensor pose in the segment frame
};

struct MarkerSet {
  std::string name;
  std::string skeleton;            // the skeleton it was designed for (informational)
  std::vector<SensorPlacement> sensors;

  // Index into `sensors` for a station, -1 when absent.
  int FindStation(int station) const;
};

Result<MarkerSet> ParseMarkerSet(const std::string& yaml_text, const std::string& source);
Result<MarkerSet> LoadMarkerSet(const std::string& path);
// Marker-set YAML as configs/marker_sets/*.yaml, `header` (comment lines) first; ParseMarkerSet reads it back.
std::string FormatMarkerSetYaml(const MarkerSet& marker_set, const std::string& header = "");

// Resolves every sensor's segment name to a joint index of `skeleton`; a
// NotFound names the marker set, the station and the missing segment.
Status BindMarkerSet(const Skeleton& skeleton, MarkerSet* marker_set);

// world_from_sensor = world_from_joint[segment] * segment_from_sensor, in the
// order of marker_set.sensors. The marker set must be bound to the skeleton.
std::vector<Rigid3> SensorPoses(const MarkerSet& marker_set, const std::vector<Rigid3>& world_from_joint);

}  // namespace closecap::skeleton
