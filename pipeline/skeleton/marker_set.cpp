#include "pipeline/skeleton/marker_set.h"

#include <set>

#include "pipeline/fs.h"
#include "pipeline/skeleton/yaml_util.h"

namespace closecap::skeleton {

int MarkerSet::FindStation(int station) const {
  for (size_t i = 0; i < sensors.size(); ++i)
    if (sensors[i].station == station) return static_cast<int>(i);
  return -1;
}

Result<MarkerSet> ParseMarkerSet(const std::string& text, const std::string& source) {
  using namespace internal;
  CLOSECAP_ASSIGN_OR_RETURN(YAML::Node root, LoadYaml(text, source));
  MarkerSet ms;
  CLOSECAP_ASSIGN_OR_RETURN(ms.name, GetString(root, "name", source));
  if (root["skeleton"]) {
    CLOSECAP_ASSIGN_OR_RETURN(ms.skeleton, GetString(root, "skeleton", source));
  }
  const YAML::Node sensors = root["sensors"];
  if (!sensors || !sensors.IsSequence() || sensors.size() == 0)
    return InvalidArgument(source + ": 'sensors' must be a non-empty list");
  std::set<int> stations;
  for (size_t i = 0; i < sensors.size(); ++i) {
    const YAML::Node n = sensors[i];
    std::string where = source + ": sensors[" + std::to_string(i) + "]";
    if (!n.IsMap()) return InvalidArgument(where + ": expected a mapping");
    SensorPlacement s;
    CLOSECAP_ASSIGN_OR_RETURN(s.station, GetInt(n["station"], where + ".station"));
    if (s.station < 1 || s.station > 16)
      return InvalidArgument(where + ".station: " + std::to_string(s.station) + " is outside LIBERTY's 1..16");
    if (!stations.insert(s.station).second)
      return InvalidArgument(where + ".station: station " + std::to_string(s.station) + " is used twice");
    where += " (station " + std::to_string(s.station) + ")";
    CLOSECAP_ASSIGN_OR_RETURN(s.segment, GetString(n, "segment", where));
    if (n["name"]) {
      CLOSECAP_ASSIGN_OR_RETURN(s.name, GetString(n, "name", where));
    } else {
      s.name = "station_" + std::to_string(s.station);
    }
    const YAML::Node pose = n["segment_from_sensor"];
    if (!pose || !pose.IsMap())
      return InvalidArgument(where + ": missing 'segment_from_sensor' {translation: [x, y, z], rotation: [w, x, y, z]}");
    CLOSECAP_ASSIGN_OR_RETURN(Vec3 t, GetVec3(pose["translation"], where + ".segment_from_sensor.translation"));
    CLOSECAP_ASSIGN_OR_RETURN(Quat q, GetQuatWxyz(pose["rotation"], where + ".segment_from_sensor.rotation"));
    s.segment_from_sensor = Rigid3(q, t);
    ms.sensors.push_back(s);
  }
  return ms;
}

Result<MarkerSet> LoadMarkerSet(const std::string& path) {
  auto text = ReadFile(path);
  if (!text.ok()) return text.status();
  return ParseMarkerSet(*text, path);
}

Status BindMarkerSet(const Skeleton& skeleton, MarkerSet* ms) {
  for (SensorPlacement& s : ms->sensors) {
    s.joint = skeleton.Find(s.segment);
    if (s.joint < 0)
      return NotFound("marker set '" + ms->name + "', station " + std::to_string(s.station) + ": segment '" +
                      s.segment + "' is not a joint of skeleton '" + skeleton.name + "'");
  }
  return Status::Ok();
}

std::vector<Rigid3> SensorPoses(const MarkerSet& ms, const std::vector<Rigid3>& world_from_joint) {
  std::vector<Rigid3> out;
  out.reserve(ms.sensors.size());
  for (const SensorPlacement& s : ms.sensors) {
    const bool bound = s.joint >= 0 && s.joint < static_cast<int>(world_from_joint.size());
    out.push_back(bound ? world_from_joint[s.joint] * s.segment_from_sensor : s.segment_from_sensor);
  }
  return out;
}

std::string FormatMarkerSetYaml(const MarkerSet& ms, const std::string& header) {
  std::string s = header + "name: " + ms.name + "\n";
  if (!ms.skeleton.empty()) s += "skeleton: " + ms.skeleton + "\n";
  s += "sensors:\n";
  for (const auto& p : ms.sensors) {
    s += "  - station: " + std::to_string(p.station) + "\n    name: " + p.name + "\n    segment: " + p.segment + "\n";
    s += "    segment_from_sensor: {translation: " + internal::V3Text(p.segment_from_sensor.translation) +
         ", rotation: " + internal::QText(p.segment_from_sensor.rotation) + "}\n";
  }
  return s;
}


}  // namespace closecap::skeleton
