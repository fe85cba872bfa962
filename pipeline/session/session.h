// The raw session folder written by closecap-record (docs/session_format.md).
//
// A session folder is written once, by the recorder, recording by recording,
// and never modified afterwards by anything else. This header gives typed
// access to its four small formats:
//   session.yaml            - what was recorded, with which device settings
//   liberty/<label>.idx     - host times of every chunk of tracker bytes
//   kinect/<label>/frames.csv - one row per written Kinect frame
//   kinect/intrinsics.yaml  - the depth/colour camera model
// The tracker bytes themselves (liberty/<label>.txt) are the device's ASCII
// output exactly as received; parse them with closecap_liberty.
//
// Host times: every `*_host_ns` / `host_*` value is CLOCK_MONOTONIC in
// nanoseconds (one clock for tracker and Kinect, so they can be aligned);
// `*_wall_ns` values are CLOCK_REALTIME nanoseconds since the Unix epoch, for
// humans and for matching notes to recordings.
//
// Every reader returns a Status naming the file and line on bad input.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/status.h"

namespace closecap::session {

namespace fs = std::filesystem;

// Version written as `format_version` in session.yaml; readers refuse newer ones.
inline constexpr int kSessionFormatVersion = 1;

enum class RecordingKind {
  kFieldCalibration,
  kLandmarks,
  kWorldScan,
  kObjectScan,
  kTake,
  kCameraCalibration,
  kActorCalibration,  // a range-of-motion take of the actor (fingers one by one, wrists, arms): tracker only
};

// "field_calibration", "landmarks", "world_scan", "object_scan", "take",
// "camera_calibration" (Kinect colour frames of a ChArUco board), "actor_calibration" (the actor's
// range-of-motion take, read by the actor_calibration stage).
const char* RecordingKindName(RecordingKind kind);
Result<RecordingKind> ParseRecordingKind(std::string_view name);

// The LIBERTY as configured for this session. `commands` are the exact
// configuration commands sent (without the CR), in order; the other fields
// restate them in a typed form so a parser does not have to re-read commands.
struct LibertyDevice {
  std::string port;                       // e.g. "/dev/ttyUSB0" (informational)
  std::string identification;             // the ^V who-am-I text, verbatim
  std::vector<std::string> commands;      // e.g. F0 U1 R4 O*,2,7,8,9,1 H*,1,0,0 Q0 C
  std::string units = "cm";               // "cm" (U1) or "in" (U0)
  std::vector<int> items{2, 7, 8, 9, 1};  // the O list
  double rate_hz = 240.0;                 // 240 (R4) or 120 (R3)
  std::array<int, 3> hemisphere{1, 0, 0}; // the H vector
  std::vector<int> stations;              // active stations seen in the data, ascending
};

struct KinectDevice {
  std::string source;           // "freenect", "openni2", "replay:<dir>"
  std::string serial;           // device serial when known
  int color_width = 640;        // colour image size, pixels
  int color_height = 480;
  int depth_width = 640;        // depth image size, pixels
  int depth_height = 480;
  double fps = 30.0;            // nominal frame rate
  std::string intrinsics = "kinect/intrinsics.yaml";  // relative to the session folder
};

struct Recording {
  std::string label;            // unique in the session; names the files
  RecordingKind kind = RecordingKind::kTake;
  int64_t start_host_ns = 0;    // CLOCK_MONOTONIC when recording started
  int64_t stop_host_ns = 0;     // CLOCK_MONOTONIC when it stopped; 0 while running
  int64_t start_wall_ns = 0;    // CLOCK_REALTIME at start
  bool complete = false;        // false while running and after a crash/kill
  std::vector<std::string> files;  // relative to the session folder
  std::string stop_reason;      // duration, enter, signal, disk_full, device_lost, kinect_error, io_error
  // Honest counters, filled at stop (0 for an incomplete recording).
  int64_t liberty_bytes = 0;
  int64_t kinect_frames_offered = 0;   // frames the source delivered
  int64_t kinect_frames_written = 0;   // frames on disk and in frames.csv
  int64_t kinect_frames_dropped = 0;   // offered - written (queue full or write error)
  std::vector<int> stations;    // only when different from devices.liberty.stations
};

struct Session {
  int format_version = kSessionFormatVersion;
  std::string id;               // session id (defaults to the folder name)
  std::string date;             // ISO 8601 date-time of creation, UTC
  std::string notes;            // operator notes, free text
  std::optional<LibertyDevice> liberty;
  std::optional<KinectDevice> kinect;
  std::vector<Recording> recordings;

  const Recording* FindRecording(std::string_view label) const;
  Recording* FindRecording(std::string_view label);
};

// session.yaml. `file_name` is used in error messages only.
Result<Session> ParseSessionYaml(std::string_view text, const std::string& file_name);
Result<Session> ReadSessionYaml(const fs::path& path);
std::string FormatSessionYaml(const Session& session);
// Atomic (temp file + fsync + rename + directory fsync).
Status WriteSessionYaml(const fs::path& path, const Session& session);

// Reads <session_dir>/session.yaml and checks that every file each recording
// lists exists (an error names the session, recording and file). The pipeline
// uses this; incomplete recordings are returned too (check `complete`).
Result<Session> OpenSession(const fs::path& session_dir);

// Cross-checks a recording's files with what session.yaml records for it
// (docs/session_format.md, "Life cycle"). `parts` says which files the caller
// reads (kCheckLiberty: liberty/<label>.txt, kCheckKinect: kinect/<label>/frames.csv);
// only files the recording lists are checked. A complete recording's counters
// are final, so a .txt that is not `liberty_bytes` long or a frames.csv without
// `kinect_frames_written` rows was cut or changed after the recorder closed it:
// DataLoss naming both numbers. An incomplete recording (`complete: false`, no
// final counters) may be used up to its last written byte, but the pipeline must
// say so: a sentence is appended to `warnings` for the stage's ctx.Warn().
inline constexpr int kCheckLiberty = 1;
inline constexpr int kCheckKinect = 2;
Status CheckRecordingFiles(const fs::path& session_dir, const Recording& rec, int parts,
                           std::vector<std::string>* warnings);
// The same for recording `label` of <session_dir>/session.yaml (NotFound if it is not listed).
Status CheckRecordingFiles(const fs::path& session_dir, const std::string& label, int parts,
                           std::vector<std::string>* warnings);

// ---- liberty/<label>.idx -------------------------------------------------
// Text, one line per read() chunk of tracker bytes: the byte offset of the
// chunk's first byte in the .txt file, the host monotonic time and the host
// wall-clock time of the read, in nanoseconds, separated by single spaces.
// The first line is the header "# closecap-idx 1 byte_offset host_monotonic_ns host_wall_ns".
// The recorder appends and fsyncs it with the .txt, so after a kill the last
// line may be cut short: readers drop an unterminated last line and say so.
struct IdxEntry {
  uint64_t byte_offset = 0;
  int64_t host_monotonic_ns = 0;
  int64_t host_wall_ns = 0;
};

struct IdxFile {
  std::vector<IdxEntry> entries;
  bool truncated_tail = false;  // an unterminated last line was dropped
};

inline constexpr std::string_view kIdxHeader =
    "# closecap-idx 1 byte_offset host_monotonic_ns host_wall_ns\n";
std::string FormatIdxEntry(const IdxEntry& e);  // one line with '\n'
Result<IdxFile> ParseIdx(std::string_view text, const std::string& file_name);
Result<IdxFile> ReadIdx(const fs::path& path);

// Index of the chunk holding byte `offset` (entries sorted by offset), or -1
// when offset precedes the first chunk.
int64_t ChunkOfByte(const std::vector<IdxEntry>& entries, uint64_t offset);

// ---- kinect/<label>/frames.csv --------------------------------------------
// Header "index,device_timestamp,host_timestamp,color_file,depth_file";
// index counts offered frames from 0 (gaps = dropped frames), device_timestamp
// is the device's own clock (integer, source-specific units), host_timestamp
// is CLOCK_MONOTONIC ns at arrival; files are relative to kinect/<label>/.
struct FrameRow {
  int64_t index = 0;
  int64_t device_timestamp = 0;
  int64_t host_timestamp = 0;
  std::string color_file;  // "color/000000.png"
  std::string depth_file;  // "depth/000000.png"
};

inline constexpr std::string_view kFramesCsvHeader =
    "index,device_timestamp,host_timestamp,color_file,depth_file\n";
std::string FormatFrameRow(const FrameRow& row);  // one line with '\n'
Result<std::vector<FrameRow>> ParseFramesCsv(std::string_view text, const std::string& file_name);
Result<std::vector<FrameRow>> ReadFramesCsv(const fs::path& path);
Status WriteFramesCsv(const fs::path& path, const std::vector<FrameRow>& rows);  // atomic

// ---- kinect/intrinsics.yaml -------------------------------------------------
// Pinhole model of the depth camera registered to colour (pixels), and the
// metres per depth-image unit (0.001 for the 16-bit millimetre PNGs).
struct KinectIntrinsics {
  double fx = 525.0;
  double fy = 525.0;
  double cx = 319.5;
  double cy = 239.5;
  int width = 640;
  int height = 480;
  double depth_scale = 0.001;  // metres per depth unit
  Status Check() const;
};

Result<KinectIntrinsics> ParseIntrinsicsYaml(std::string_view text, const std::string& file_name);
Result<KinectIntrinsics> ReadIntrinsicsYaml(const fs::path& path);
std::string FormatIntrinsicsYaml(const KinectIntrinsics& k);
Status WriteIntrinsicsYaml(const fs::path& path, const KinectIntrinsics& k);  // atomic

// ---- paths inside a session folder ------------------------------------------
fs::path SessionYamlPath(const fs::path& session_dir);                 // session.yaml
fs::path LibertyTxtPath(const fs::path& session_dir, const std::string& label);
fs::path LibertyIdxPath(const fs::path& session_dir, const std::string& label);
fs::path KinectDir(const fs::path& session_dir, const std::string& label);
fs::path IntrinsicsPath(const fs::path& session_dir);

// A label names files, so it must be a plain file-name stem.
Status CheckLabel(std::string_view label);

}  // namespace closecap::session
