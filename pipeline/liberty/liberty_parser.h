// Streaming parser for Polhemus LIBERTY ASCII output (see liberty_format.h and
// docs/liberty_parser.md).
//
// The parser walks the configured item list field by field (not line by line:
// item 6 spans lines and a list without item 1 runs records together), accepts
// the 4- and 5-byte headers, inches or centimetres, items 0-12. Feed it any
// chunking of the byte stream; the output is identical for every split. Memory
// is bounded (a carry buffer of a few KB plus one frame), whatever the input size.
//
// Errors never abort: a corrupt or truncated record is reported (source name,
// byte offset, line) and skipped, and parsing resynchronises on the next byte
// position where a whole valid record parses. Whitespace between records is
// skipped silently. Frames are assembled from consecutive records (a new frame
// starts when the frame count changes, or when the station number does not
// increase); frame counts and timestamps are unwrapped across the 2^32 rollover;
// gaps and duplicated frames are reported with frame numbers.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/liberty/liberty_format.h"
#include "pipeline/status.h"

namespace closecap::liberty {

struct ParserOptions {
  // Output item list the device was configured with (the `O*` command).
  std::vector<int> items = {2, 4, 1};
  // Units of positions (U0 inches is the device default).
  Units units = Units::kInches;
  // Active stations, ascending; empty = learn them from the stream (the union of
  // stations seen). Used to report frames that miss a station.
  std::vector<int> stations;
  // Name used in messages (usually the file path).
  std::string source_name = "<stream>";
  // A record whose quaternion norm differs from 1 by more than this is corrupt
  // (printed with 5 decimals, a good one is within ~2e-5). <= 0 disables.
  double quaternion_norm_tolerance = 2e-3;
  // Deliver the samples of duplicated frames too (flagged); by default they are
  // reported and dropped so that (frame, station) stays unique.
  bool emit_duplicates = false;
  // Nominal frame rate; used only for gap detection by timestamp when the item
  // list has a timestamp but no frame count. 0 disables that check.
  double rate_hz = 240.0;
  Status Check() const;
};

// One parsed station record.
struct Sample {
  uint64_t frame = 0;        // unwrapped frame count (item 9), else 0-based index of the assembled frame
  int station = 0;           // 1..16
  char error = ' ';          // header error indicator: ' ' none, 'a'..'z' sensor/source fault code
  bool has_timestamp = false;
  uint64_t timestamp_ms = 0; // unwrapped (item 8)
  bool has_position = false;
  Vec3 position_m = Vec3::Zero();   // transmitter frame, metres (item 2 or 3)
  bool has_orientation = false;
  Quat orientation = Quat::Identity();  // transmitter_from_sensor, from item 7, else 6, else 5, else 4
  bool has_euler = false;
  Vec3 euler_deg = Vec3::Zero();    // azimuth, elevation, roll as printed (item 4 or 5)
  int stylus = -1;           // item 10, -1 = not in list
  int distortion = -1;       // item 11
  int sync = -1;             // item 12
  bool duplicate = false;    // only with ParserOptions::emit_duplicates
  uint64_t byte_offset = 0;  // offset of the record's first byte in the stream
  uint32_t byte_length = 0;  // record size: its last byte is at byte_offset + byte_length - 1
                             // (the .idx chunk holding that byte gives the best host time)
  uint64_t line = 0;         // 1-based line of that byte
};

// A frame: the records of consecutive stations sharing one frame count.
struct Frame {
  uint64_t frame = 0;               // as Sample::frame
  bool has_timestamp = false;
  uint64_t timestamp_ms = 0;        // of the first record
  std::vector<Sample> samples;      // in stream order (station 1 first)
  std::vector<int> missing_stations;  // active stations absent from this frame
};

enum class EventKind {
  kBadRecord,       // corrupt/truncated bytes skipped (offset, line, length)
  kGap,             // frames [frame_first, frame_last] missing
  kDuplicateFrame,  // frame `frame_first` seen again
  kFrameBackwards,  // frame count decreased (not a rollover) to frame_first from frame_last
  kIncompleteFrame, // frame `frame_first` lacks stations (see message)
  kSensorError,     // a record's error indicator is set (first occurrence per station and code)
};
const char* EventKindName(EventKind kind);

struct Event {
  EventKind kind = EventKind::kBadRecord;
  uint64_t byte_offset = 0;  // where the problem starts
  uint64_t line = 0;         // 1-based
  uint64_t length = 0;       // bytes skipped (kBadRecord)
  uint64_t frame_first = 0, frame_last = 0;
  int station = 0;
  std::string message;       // complete sentence: "<source>: byte N, line L: ..."
};

// Receives the parser's output. Callbacks run synchronously inside Feed/Finish.
class Sink {
 public:
  virtual ~Sink() = default;
  virtual void OnSample(const Sample& /*sample*/) {}
  virtual void OnFrame(const Frame& /*frame*/) {}
  virtual void OnEvent(const Event& /*event*/) {}
};

struct Stats {
  uint64_t bytes = 0;              // bytes fed
  uint64_t records = 0;            // good station records (including duplicates)
  uint64_t frames = 0;             // frames assembled (excluding duplicates)
  uint64_t bad_records = 0;        // corrupt regions skipped
  uint64_t bad_bytes = 0;          // bytes in them
  uint64_t gaps = 0;               // gap events
  uint64_t missing_frames = 0;     // frames missing in gaps
  uint64_t duplicate_frames = 0;
  uint64_t backwards = 0;
  uint64_t incomplete_frames = 0;
  uint64_t sensor_error_records = 0;
  uint32_t station_mask = 0;       // bit s set = station s seen
  bool has_frame_count = false, has_timestamp = false;
  uint64_t first_frame = 0, last_frame = 0;
  uint64_t first_timestamp_ms = 0, last_timestamp_ms = 0;
  int StationCount() const;
  // Frame rate from timestamps (else 0).
  double RateHz() const;
};

class Parser {
 public:
  // `sink` may be null (statistics only); it must outlive the parser.
  static Result<std::unique_ptr<Parser>> Create(const ParserOptions& options, Sink* sink);
  ~Parser();

  // Parses as much as possible; an incomplete record at the end is kept (bounded).
  void Feed(const char* data, size_t size);
  void Feed(std::string_view data) { Feed(data.data(), data.size()); }
  // End of stream: a pending incomplete record is reported as truncated and the
  // last frame is delivered. Feed must not be called afterwards.
  void Finish();

  const Stats& stats() const;
  const ParserOptions& options() const;

 private:
  struct Impl;
  explicit Parser(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Reads a file in `chunk_bytes` pieces and feeds them to a parser (memory stays
// bounded). `options.source_name` defaults to the path when left "<stream>".
Result<Stats> ParseFile(const std::filesystem::path& path, ParserOptions options, Sink* sink,
                        size_t chunk_bytes = 1 << 16);

// Human-readable summary (frames, stations, rate, gaps, duplicates, bad records).
std::string SummaryText(const Stats& stats, const ParserOptions& options);

}  // namespace closecap::liberty
