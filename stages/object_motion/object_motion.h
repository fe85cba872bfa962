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
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/take_input/take_input.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::objectmotion {

// Where an object's object_from_marker came from (template_alignment/poses.json), so every row of
// objects.csv says whether its pose rests on a trusted offset: a low-confidence or a hand-given one moves
// the object exactly like a good one, and nothing downstream could tell otherwise.
struct OffsetSource {
  std::string method = "unknown";  // poses.json "method" (manual, prior_icp, ransac, prior, ...); "unknown" when absent
  std::optional<bool> confident;   // poses.json "confident"; absent in files that do not score the offset
};

// The per-row flag of objects.csv: "manual" (a hand-given offset, only scored), else "low_confidence"
// (template_alignment did not trust its own result), else "unknown" (poses.json does not say), else "ok".
// Manual wins over low confidence: what a user must check first is that a person, not the data, set it.
const char* OffsetFlag(const OffsetSource& source);

// poses.json "objects.<id>.method" / ".confident"; DataLoss when present with the wrong type.
Result<OffsetSource> ParseOffsetSource(const nlohmann::json& poses, const std::string& object,
                                       const std::string& source);

struct ObjectTrack {
  std::string id;
  int station = 0;
  Rigid3 object_from_marker;
  OffsetSource offset;  // where object_from_marker came from (copied onto every row of objects.csv)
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

// objects.csv, by frame then object:
//   frame,host_time_ns,object,x,y,z,qw,qx,qy,qz,offset_method,offset_confident,flag
// world_from_object (metres, qw >= 0), then the track's OffsetSource: the method, 1 when template_alignment
// called the offset confident (0 when not or unknown) and OffsetFlag. The first ten columns are those of
// object_motion v1, so readers of the pose alone need not change.
std::string FormatObjectsCsv(const std::vector<ObjectTrack>& tracks);

}  // namespace closecap::objectmotion
