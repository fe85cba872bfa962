// Object motion (issue 4): the world pose of every object of a take at every
// tracker frame, from its sensor:
//   world_from_object(t) = world_from_marker(t) * inverse(object_from_marker)
// where world_from_marker(t) is the object sensor's sample, field-corrected
// and mapped to the world (stages/take_input/take_input.h), and
// object_from_marker comes from template_alignment/poses.json. The object
// frame is the one of that file: the coordinates of the object's template
// cloud (the world frame of the object's scan).
#pragma once

#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/take_input/take_input.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::objectmotion {

struct ObjectTrack {
  std::string id;
  int station = 0;
  Rigid3 object_from_marker;
  std::vector<uint64_t> frames;
  std::vector<int64_t> host_time_ns;
  std::vector<Rigid3> world_from_object;
};

// poses.json "objects.<id>.object_from_marker" {quaternion_wxyz, translation_m}; NotFound when the object
// or its object_from_marker is absent or null (the stage then skips the object with a warning), DataLoss
// when it is malformed.
Result<Rigid3> ParseObjectFromMarker(const nlohmann::json& poses, const std::string& object, const std::string& source);

// One track per object (in the order of `station_of_object`, by id): every
// frame in which the object's station was sampled. `where` ("session s01, take
// t01") prefixes errors; a station without any sample is an error naming it.
Result<std::vector<ObjectTrack>> TrackObjects(const std::vector<tracker::TrackerSample>& samples,
                                              const std::map<std::string, int>& station_of_object,
                                              const std::map<std::string, Rigid3>& object_from_marker,
                                              const field_calibration::FieldCorrection* correction,
                                              const Sim3& world_from_magnetic, bool correct_orientations,
                                              const std::string& where);

// objects.csv: frame,host_time_ns,object,x,y,z,qw,qx,qy,qz (world_from_object; metres, qw >= 0), by frame then object.
std::string FormatObjectsCsv(const std::vector<ObjectTrack>& tracks);

}  // namespace closecap::objectmotion
