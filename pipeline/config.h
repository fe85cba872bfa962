// The database configuration: what the engine processes.
//
// A database YAML lists sessions (raw session folders) and, per session, the
// rig, what each recording is, objects, takes and option overrides. Every
// error names the file, line and key path (see docs/config.md for the schema).
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/status.h"

namespace closecap {

struct Location {
  std::string file;
  int line = 0;  // 1-based, 0 = unknown
  int column = 0;
  std::string key_path;  // "sessions[0].takes[1].objects"
  std::string ToString() const;
};

struct FieldCalibrationPosition {
  std::string recording;        // recording label in the session
  int row = 0, col = 0;         // grid cell
  std::optional<std::array<double, 3>> base_m;  // base sensor position in the transmitter frame (surveyed)
  double yaw_deg = 0.0;         // the pole's turn about its axis at this placement (surveyed)
};

struct FieldCalibrationConfig {
  std::vector<int> pole_stations;   // stations along the pole, base first
  double pole_spacing_m = 0.0;      // distance between neighbouring pole sensors
  std::array<double, 3> pole_direction{0, 0, 1};  // pole axis in the transmitter frame
  // transmitter_from_sensor rotation (w, x, y, z) of every pole sensor at yaw 0.
  std::array<double, 4> pole_sensor_rotation{1, 0, 0, 0};
  double grid_spacing_m = 0.0;      // spacing of the 5x5 grid
  std::vector<FieldCalibrationPosition> positions;
  std::string model;                // empty = choose the best automatically
};

struct LandmarkConfig {
  std::string recording;
  std::map<int, std::string> stations;  // station -> landmark name (e.g. "marker0_corner0")
};

struct ObjectConfig {
  std::string id;
  std::string scan;        // object_scan recording label
  int station = 0;         // LIBERTY station of the object's sensor
  std::string mesh;        // optional: template mesh instead of a fused scan
  nlohmann::json options = nlohmann::json::object();  // stage -> overrides
  Location where;
};

struct TakeConfig {
  std::string id;
  std::string recording;   // take recording label
  std::vector<std::string> objects;
  std::map<std::string, std::array<double, 16>> manual_pose;  // object -> world_from_object, row-major
  nlohmann::json options = nlohmann::json::object();  // stage -> overrides
  Location where;
};

struct SessionConfig {
  std::string id;
  std::filesystem::path path;  // absolute raw session folder (read-only)
  std::map<int, std::string> rig;  // station -> sensor role
  std::filesystem::path rig_file, marker_set, skeleton;  // resolved paths, may be empty
  // ArUco marker layout on the floor (dictionary, size, world pose of each marker;
  // format: docs/world_frame.md); defines the world frame. May be empty.
  std::filesystem::path marker_layout;
  std::optional<FieldCalibrationConfig> field_calibration;
  std::optional<LandmarkConfig> landmarks;
  std::string world_scan;  // recording label, may be empty
  std::vector<ObjectConfig> objects;
  std::vector<TakeConfig> takes;
  nlohmann::json options = nlohmann::json::object();
  Location where;

  const ObjectConfig* FindObject(const std::string& id) const;
  const TakeConfig* FindTake(const std::string& id) const;
};

struct DatabaseConfig {
  std::string name;
  std::filesystem::path file;          // absolute path of the YAML
  std::filesystem::path base_dir;      // its folder; relative paths resolve here
  std::filesystem::path output;        // default output folder
  std::filesystem::path stage_defaults_dir;
  std::vector<std::string> pipeline;   // stages to run; empty = all registered
  nlohmann::json options = nlohmann::json::object();  // database-wide stage overrides
  std::vector<SessionConfig> sessions;
  std::map<std::string, Location> option_locations;  // "stage" -> where its overrides were given

  const SessionConfig* FindSession(const std::string& id) const;
};

// An integer written as text (a YAML scalar) in [lo, hi]: decimal, or a number
// with an integral value ("1e3", "5.0"). The error says the range instead of
// wrapping (4294967298 -> 2 as an int) or only "expected an integer"; the
// caller prefixes the key. YAML's own conversion also reads "010" as octal 8,
// which no config or session file means.
Result<int64_t> ParseInteger(std::string_view text, int64_t lo, int64_t hi);

// A recording label names files and folders of a session (liberty/<label>.txt,
// kinect/<label>/), so it must be a plain file-name stem: letters, digits, '_',
// '-', '.', not starting with '.', at most 100 characters. The recorder
// (session::CheckLabel) and the config share this rule.
Status CheckRecordingLabel(std::string_view label);

// Loads and validates a database config (not the stage options: those are
// checked against the stages by the engine, see ResolveOptions()).
Result<DatabaseConfig> LoadDatabaseConfig(const std::filesystem::path& file);

// Converts YAML to JSON, inferring scalar types (int, double, bool, string).
nlohmann::json YamlToJson(const void* yaml_node);

// Merges `overrides` into `base`: every key must exist in base with a
// compatible type; numbers convert to the base's type. `where` prefixes errors.
Status MergeOptions(nlohmann::json* base, const nlohmann::json& overrides, const std::string& where);

}  // namespace closecap
