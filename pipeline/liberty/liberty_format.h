// Polhemus LIBERTY ASCII output: item lists, units, the record formatter and the
// orientation/unit conversions shared by the parser, the pseudo-terminal
// simulator and the synthetic session generator.
//
// Protocol facts: /work/shared/reference/LIBERTY_ASCII.md (manual URM03PH156).
// One station record = header + the configured output items (the `O` list) in
// order. The formatter below is the single definition of "the exact bytes the
// device prints" inside closecap; the parser accepts these bytes and the
// variations the manual allows (4- or 5-byte header, '+' or blank for a positive
// sign, narrower fields as in the manual's getting-started example).
//
// Orientation convention (manual): azimuth about Z, then elevation about the new
// Y, then roll about the new X. The attitude matrix R = Rz(az) * Ry(el) * Rx(roll)
// maps sensor coordinates into the transmitter frame, so every orientation here
// is `transmitter_from_sensor`. Its columns are the sensor X, Y, Z axes in the
// transmitter frame; item 6 prints them as its three rows (X axis first).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap::liberty {

// Output item ids of the `O` command (manual, "Output items").
enum Item : int {
  kItemSpace = 0,          // 1 char ' '
  kItemCrLf = 1,           // "\r\n"
  kItemPosition = 2,       // 3 x "Sxxx.xxxB"
  kItemPositionExt = 3,    // 3 x "Sx.xxxxxxESxxxB"
  kItemEuler = 4,          // 3 x "Sxxx.xxxB" azimuth, elevation, roll (degrees)
  kItemEulerExt = 5,       // 3 x "Sx.xxxxxxESxxxB"
  kItemDirectionCosines = 6,  // 3 rows of 3 x "Sx.xxxxxB", each row + "\r\n"
  kItemQuaternion = 7,     // 4 x "Sx.xxxxxB", order W X Y Z
  kItemTimestamp = 8,      // ms, decimal, rolls over at 2^32 (printed: digits + 'B')
  kItemFrameCount = 9,     // decimal, rolls over at 2^32 (printed: digits + 'B')
  kItemStylus = 10,        // 1 char '0'/'1'
  kItemDistortion = 11,    // 1 char '0'/'1'/'2'
  kItemSync = 12,          // 1 char '0'/'1'
};
constexpr int kMaxItem = 12;
constexpr int kMaxStation = 16;        // 16-sensor LIBERTY
constexpr size_t kMaxFrameBytes = 1000;  // manual: a whole P&O frame is at most 1000 bytes

enum class Units { kInches, kCentimetres };  // U0 (device default) / U1

// Record header variant. The manual's response-format table gives 5 bytes
// (station digits, command letter, error indicator, blank: "01P  "); its `P`
// example gives 4 bytes (station digits, error indicator, blank: "01  ").
enum class HeaderStyle { kFiveByte, kFourByte };

// Metres per device unit (0.0254 for inches, 0.01 for centimetres).
double MetresPerUnit(Units units);

// "cm"/"centimetres"/"U1" -> kCentimetres, "in"/"inches"/"U0" -> kInches.
Result<Units> ParseUnits(std::string_view text);
const char* UnitsName(Units units);  // "cm" / "in"

// Parses "2,7,8,9,1", "O*,2,7,8,9,1" or "O3,2,4,1" into item ids; checks each is
// 0..12. An empty list is an error (the device always prints something).
Result<std::vector<int>> ParseItemList(std::string_view text);
std::string ItemListToString(const std::vector<int>& items);  // "2,7,8,9,1"
Status CheckItemList(const std::vector<int>& items);

// ---- What a recorded configuration says (session.yaml devices.liberty) ----

// True when the item list carries an orientation (item 4, 5, 6 or 7).
bool HasOrientationItem(const std::vector<int>& items);

// The state a command list leaves the device in, from the device defaults (U0 inches, O*,2,4,1, R4 240 Hz,
// F0 ASCII); `^Y` (or byte 0x19) resets to them. Commands it does not model are ignored.
struct CommandState {
  Units units = Units::kInches;
  std::vector<int> items = {2, 4, 1};       // O* (every station)
  std::map<int, std::vector<int>> station_items;  // O<n> for one station, after the last O*
  double rate_hz = 240.0;
  bool binary = false;                      // F1
};
// InvalidArgument naming the command when one of U/O/R/F is malformed.
Result<CommandState> ApplyCommands(const std::vector<std::string>& commands);

// Checks that a recorded LIBERTY configuration can be parsed into poses: the item list has an orientation
// item (else every sample would get a silent identity orientation), and the commands (when recorded:
// an empty list is not checked) agree with the typed units / items / rate_hz (ASCII output, one item list
// for every station). The message says what disagrees; the caller adds the session and recording.
Status CheckRecordedConfiguration(const std::vector<std::string>& commands, const std::string& units,
                                  const std::vector<int>& items, double rate_hz);

// ---- Orientation conversions (radians inside; degrees only at the device I/O) ----

// R = Rz(azimuth) * Ry(elevation) * Rx(roll); returns transmitter_from_sensor.
Quat QuatFromAzElRoll(double azimuth_rad, double elevation_rad, double roll_rad);
// Inverse of QuatFromAzElRoll: (azimuth, elevation, roll) in radians, azimuth and
// roll in (-pi, pi], elevation in [-pi/2, pi/2]. At elevation = +-90 deg (gimbal
// lock) roll is set to 0 and azimuth absorbs the remaining rotation.
Vec3 AzElRollFromQuat(const Quat& transmitter_from_sensor);
inline Quat QuatFromAzElRollDeg(double az_deg, double el_deg, double roll_deg) {
  return QuatFromAzElRoll(az_deg * M_PI / 180.0, el_deg * M_PI / 180.0, roll_deg * M_PI / 180.0);
}
inline Vec3 AzElRollDegFromQuat(const Quat& q) { return AzElRollFromQuat(q) * (180.0 / M_PI); }

// ---- Formatter ----

// How the (real or simulated) device is configured.
struct Format {
  // Output item list (the `O*` command); device default O*,2,4,1.
  std::vector<int> items = {2, 4, 1};
  // U0 (inches) is the device default; the recorder sends U1.
  Units units = Units::kInches;
  // Which header variant to print; the parser accepts both.
  HeaderStyle header = HeaderStyle::kFiveByte;
  // Initiating command letter in the 5-byte header ('P' single frame, 'C' continuous).
  char command_letter = 'P';
  Status Check() const;
};

// What one station reports in one frame (ground truth for a simulator).
struct StationState {
  int station = 1;                     // 1..16
  Vec3 position_m = Vec3::Zero();      // transmitter frame, metres
  Quat orientation = Quat::Identity(); // transmitter_from_sensor
  uint32_t timestamp_ms = 0;           // raw device value (wraps at 2^32)
  uint32_t frame_count = 0;            // raw device value (wraps at 2^32)
  int stylus = 0;                      // 0/1
  int distortion = 0;                  // 0/1/2
  int sync = 0;                        // 0/1
  char error = ' ';                    // ' ' = no error, 'a'..'z' = sensor/source fault code
};

// Appends the bytes of one station record to `out`. Values are converted to the
// device units and rounded to the printed precision; quaternions are printed as
// given (normalise first), Euler angles and direction cosines are derived from
// `orientation`. Precondition: format.Check() is ok.
void AppendRecord(const Format& format, const StationState& state, std::string* out);
std::string FormatRecord(const Format& format, const StationState& state);

// One frame = the records of all active stations, in the given order (the device
// prints station 1 first). Equivalent to AppendRecord for each state.
void AppendFrame(const Format& format, const std::vector<StationState>& stations, std::string* out);
std::string FormatFrame(const Format& format, const std::vector<StationState>& stations);

// The value the parser will read back for a position component (metres) after
// the formatter printed it with `item` (2 or 3) in `units`: the printed decimal
// rounded to a double, times MetresPerUnit. For tests and simulators that want
// ground truth at the printed precision.
double PrintedPositionMetres(double position_m, int item, Units units);

}  // namespace closecap::liberty
