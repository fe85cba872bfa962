// Tracker import: parses a recording's LIBERTY bytes and gives every frame a
// host time, so later stages can pair tracker samples with Kinect frames.
//
// Why a clock model: the host time of a byte is the time its read() chunk
// returned (liberty/<label>.idx), which lags the measurement by the device
// latency plus a variable serial/USB buffering delay. Frames are evenly spaced
// on the device clock, so host time is a line in the frame number; the fit is
// the lower envelope of (frame, chunk time) (least-squares slope, offset at a
// low residual quantile: the least-delayed chunks), minus the LIBERTY latency.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap::tracker {

struct ImportOptions {
  // Time from measurement to the device's output, ms (LIBERTY spec: 3.5 ms).
  double latency_ms = 3.5;
  // Residual quantile that defines the envelope (0 = the single earliest chunk).
  double envelope_quantile = 0.02;
  Status Check() const;
};

struct TrackerSample {
  uint64_t frame = 0;
  int station = 0;
  int64_t host_time_ns = 0;    // estimated measurement time, host monotonic clock
  Vec3 position_m = Vec3::Zero();  // transmitter frame, uncorrected
  Quat orientation = Quat::Identity();  // transmitter_from_sensor, uncorrected
};

struct ImportReport {
  uint64_t frames = 0, samples = 0, bad_records = 0, gaps = 0, missing_frames = 0, duplicates = 0;
  std::vector<int> stations;
  double rate_hz = 0;               // from the fitted clock
  double clock_residual_p50_ms = 0; // chunk delay above the envelope
  double clock_residual_p99_ms = 0;
  bool recording_complete = true;
  std::vector<std::string> events;  // parser reports (gaps, bad records), at most 100
  // For the stage's ctx.Warn(): e.g. an incomplete recording was used
  // (session::CheckRecordingFiles). Not written to qa.json.
  std::vector<std::string> warnings;
};

// Parses liberty/<label>.txt with its .idx, using the items/units recorded in session.yaml.
// A devices.liberty whose items lack an orientation item, or whose commands disagree with its
// units/items/rate_hz, is InvalidArgument naming session.yaml, the session and the recording
// (liberty::CheckRecordedConfiguration), never samples with an identity orientation.
// The .txt is first cross-checked with session.yaml (session::CheckRecordingFiles):
// a complete recording whose .txt is not `liberty_bytes` long is DataLoss; an
// incomplete one adds a warning to the report.
Status ImportRecording(const std::filesystem::path& session_dir, const std::string& label,
                       const ImportOptions& options, std::vector<TrackerSample>* samples, ImportReport* report);

// tracker.csv: frame,station,host_time_ns,x,y,z,qw,qx,qy,qz (metres).
std::string FormatTrackerCsv(const std::vector<TrackerSample>& samples);
Result<std::vector<TrackerSample>> ParseTrackerCsv(const std::string& text, const std::string& file_name);

}  // namespace closecap::tracker
