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

// The operator's tape survey of the transmitter in the floor (world) frame.
struct TransmitterSurvey {
  std::array<double, 3> position_m{0, 0, 0};         // world_from_transmitter translation
  std::array<double, 3> rotation_zyx_deg{0, 0, 0};   // Rz(a) * Ry(b) * Rx(c)
  double position_sigma_m = 0.002;                    // survey error, 1 sigma per axis
  double rotation_sigma_deg = 0.5;
};

// The nominal grid of pole placements in the floor frame: cell (row, col) is at
// world (origin.x + col * spacing, origin.y + row * spacing, base_height).
struct GridSurvey {
  std::array<double, 2> origin_m{0, 0};
  double spacing_m = 0.0;
  double base_height_m = 0.0;       // base sensor centre above the floor
  double placement_sigma_m = 0.002; // how far a placement may sit off its grid point, 1 sigma per axis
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
  // Floor-frame survey (docs/config.md "field_calibration"): when set, the truth
  // of each placement comes from the nominal grid and the transmitter survey,
  // the pole's yaw and the sensors' mounts are estimated from the data, and
  // pole_direction / pole_sensor_rotation / base_m / yaw_deg are not used.
  std::optional<TransmitterSurvey> transmitter;
  GridSurvey grid;
  bool yaw_free = true;             // pole_yaw: free (unknown per placement) ...
  double yaw_keyed_sigma_deg = 0;   // ... or keyed to the grid: yaw 0 +- this, 1 sigma
  double mount_sigma_deg = 1.5;     // pole sensor mounting tolerance, 1 sigma per axis
  // world_from_sensor rotation (w, x, y, z) of every pole sensor at yaw 0 as built
  // (nominal: the sensor's axes along the floor's).
  std::array<double, 4> pole_sensor_rotation_world{1, 0, 0, 0};
};

struct LandmarkConfig {
  std::string recording;
  std::map<int, std::string> stations;  // station -> landmark name (e.g. "marker0_corner0")
  // Sensor centre relative to its corner in the marker frame (x along the top
  // edge, y up the left edge, z out of the floor), metres: a sensor lying on the
  // floor has its centre half its housing's height above the corner.
  std::array<double, 3> sensor_offset_m{0, 0, 0};
  // true: the sensor's axes are squared to the marker edges (its orientation is
  // known); false: it lies at an unknown turn, only its position is used.
  bool orientation_known = true;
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
