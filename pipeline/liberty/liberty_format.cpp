#include "pipeline/liberty/liberty_format.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace closecap::liberty {

double MetresPerUnit(Units units) { return units == Units::kInches ? 0.0254 : 0.01; }

const char* UnitsName(Units units) { return units == Units::kInches ? "in" : "cm"; }

Result<Units> ParseUnits(std::string_view text) {
  std::string t;
  for (char c : text) t += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (t == "cm" || t == "centimetres" || t == "centimeters" || t == "u1") return Units::kCentimetres;
  if (t == "in" || t == "inch" || t == "inches" || t == "u0") return Units::kInches;
  return InvalidArgument("unknown LIBERTY units '" + std::string(text) +
                         "' (expected cm or in, U1 or U0)");
}

Status CheckItemList(const std::vector<int>& items) {
  if (items.empty()) return InvalidArgument("LIBERTY output item list is empty");
  for (size_t i = 0; i < items.size(); ++i) {
    if (items[i] < 0 || items[i] > kMaxItem)
      return InvalidArgument("LIBERTY output item " + std::to_string(items[i]) + " (position " +
                             std::to_string(i + 1) + ") is not in 0..12");
  }
  return Status::Ok();
}

bool HasOrientationItem(const std::vector<int>& items) {
  for (int i : items)
    if (i == kItemEuler || i == kItemEulerExt || i == kItemDirectionCosines || i == kItemQuaternion) return true;
  return false;
}

Result<CommandState> ApplyCommands(const std::vector<std::string>& commands) {
  CommandState st;
  for (const std::string& raw : commands) {
    std::string c = raw;
    while (!c.empty() && std::isspace(static_cast<unsigned char>(c.back()))) c.pop_back();
    while (!c.empty() && std::isspace(static_cast<unsigned char>(c.front()))) c.erase(c.begin());
    if (c.empty()) continue;
    if (c == "^Y" || c == "^y" || c[0] == '\x19') {  // reset (as text or the Ctrl-Y byte)
      st = CommandState{};
      continue;
    }
    const char letter = c[0];  // case matters: only U, R, F, O are modelled (lower-case letters are other commands)
    const std::string arg = c.substr(1);
    if (letter == 'U') {
      if (arg == "0") st.units = Units::kInches;
      else if (arg == "1") st.units = Units::kCentimetres;
      else return InvalidArgument("LIBERTY command '" + raw + "': expected U0 or U1");
    } else if (letter == 'R') {
      if (arg == "3") st.rate_hz = 120.0;
      else if (arg == "4") st.rate_hz = 240.0;
      else return InvalidArgument("LIBERTY command '" + raw + "': expected R3 or R4");
    } else if (letter == 'F') {
      if (arg == "0") st.binary = false;
      else if (arg == "1") st.binary = true;
      else return InvalidArgument("LIBERTY command '" + raw + "': expected F0 or F1");
    } else if (letter == 'O') {
      const size_t comma = arg.find(',');
      const std::string station = arg.substr(0, comma);
      auto items = ParseItemList(c);
      if (!items.ok()) return InvalidArgument("LIBERTY command '" + raw + "': " + items.status().message());
      if (station == "*") {
        st.items = *items;
        st.station_items.clear();
      } else {
        int n = 0;
        for (char d : station) {
          if (d < '0' || d > '9') return InvalidArgument("LIBERTY command '" + raw + "': station must be * or 1..16");
          n = n * 10 + (d - '0');
        }
        if (station.empty() || n < 1 || n > kMaxStation)
          return InvalidArgument("LIBERTY command '" + raw + "': station must be * or 1..16");
        st.station_items[n] = *items;
      }
    }
  }
  return st;
}

Status CheckRecordedConfiguration(const std::vector<std::string>& commands, const std::string& units,
                                  const std::vector<int>& items, double rate_hz) {
  CLOSECAP_RETURN_IF_ERROR(CheckItemList(items));
  if (!HasOrientationItem(items))
    return InvalidArgument("LIBERTY item list [" + ItemListToString(items) +
                           "] has no orientation item (4 Euler angles, 5 extended Euler, 6 direction cosines or 7 "
                           "quaternion): the sensors' orientation was not recorded");
  CLOSECAP_ASSIGN_OR_RETURN(Units u, ParseUnits(units));
  if (commands.empty()) return Status::Ok();  // not recorded: nothing to compare
  std::string sent;
  for (const auto& c : commands) sent += (sent.empty() ? "" : " ") + c;
  CLOSECAP_ASSIGN_OR_RETURN(CommandState st, ApplyCommands(commands));
  if (st.binary) return InvalidArgument("commands [" + sent + "] leave the LIBERTY in binary output (F1)");
  if (st.units != u)
    return InvalidArgument("commands [" + sent + "] set units " + UnitsName(st.units) + " but units is " + units);
  if (st.items != items)
    return InvalidArgument("commands [" + sent + "] set the item list " + ItemListToString(st.items) +
                           " but items is [" + ItemListToString(items) + "]");
  for (const auto& [station, own] : st.station_items)
    if (own != items)
      return InvalidArgument("commands [" + sent + "] give station " + std::to_string(station) + " the item list " +
                             ItemListToString(own) + ", not items [" + ItemListToString(items) + "]");
  if (rate_hz > 0 && st.rate_hz != rate_hz) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "%g Hz but rate_hz is %g", st.rate_hz, rate_hz);
    return InvalidArgument("commands [" + sent + "] set " + buf);
  }
  return Status::Ok();
}

Result<std::vector<int>> ParseItemList(std::string_view text) {
  std::string_view t = text;
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.front()))) t.remove_prefix(1);
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.back()))) t.remove_suffix(1);
  // "O*,2,4,1" or "O3,2,4,1": drop the command letter and the station field.
  if (!t.empty() && (t.front() == 'O' || t.front() == 'o')) {
    size_t comma = t.find(',');
    if (comma == std::string_view::npos)
      return InvalidArgument("LIBERTY O command '" + std::string(text) + "' has no item list");
    t.remove_prefix(comma + 1);
  }
  std::vector<int> items;
  size_t pos = 0;
  while (pos <= t.size()) {
    size_t comma = t.find(',', pos);
    std::string_view tok = t.substr(pos, comma == std::string_view::npos ? std::string_view::npos : comma - pos);
    while (!tok.empty() && std::isspace(static_cast<unsigned char>(tok.front()))) tok.remove_prefix(1);
    while (!tok.empty() && std::isspace(static_cast<unsigned char>(tok.back()))) tok.remove_suffix(1);
    if (tok.empty() || tok.size() > 2)
      return InvalidArgument("bad LIBERTY item list '" + std::string(text) + "': item '" +
                             std::string(tok) + "' is not a number 0..12");
    int v = 0;
    for (char c : tok) {
      if (c < '0' || c > '9')
        return InvalidArgument("bad LIBERTY item list '" + std::string(text) + "': item '" +
                               std::string(tok) + "' is not a number 0..12");
      v = v * 10 + (c - '0');
    }
    items.push_back(v);
    if (comma == std::string_view::npos) break;
    pos = comma + 1;
  }
  CLOSECAP_RETURN_IF_ERROR(CheckItemList(items));
  return items;
}

std::string ItemListToString(const std::vector<int>& items) {
  std::string s;
  for (size_t i = 0; i < items.size(); ++i) {
    if (i) s += ',';
    s += std::to_string(items[i]);
  }
  return s;
}

Quat QuatFromAzElRoll(double azimuth_rad, double elevation_rad, double roll_rad) {
  Quat q = Eigen::AngleAxisd(azimuth_rad, Vec3::UnitZ()) *
           Eigen::AngleAxisd(elevation_rad, Vec3::UnitY()) *
           Eigen::AngleAxisd(roll_rad, Vec3::UnitX());
  return q.normalized();
}

Vec3 AzElRollFromQuat(const Quat& transmitter_from_sensor) {
  // Columns: X = (CA*CE, SA*CE, -SE), Y(3) = CE*SR, Z(3) = CE*CR.
  Mat3 r = transmitter_from_sensor.normalized().toRotationMatrix();
  double se = -r(2, 0);
  if (se > 1.0) se = 1.0;
  if (se < -1.0) se = -1.0;
  double el = std::asin(se);
  double ce_sq = r(0, 0) * r(0, 0) + r(1, 0) * r(1, 0);
  double az, roll;
  if (ce_sq > 1e-18) {
    az = std::atan2(r(1, 0), r(0, 0));
    roll = std::atan2(r(2, 1), r(2, 2));
  } else {
    // Gimbal lock: only az - roll (el = +90) or az + roll (el = -90) is defined; put it all in azimuth.
    roll = 0.0;
    // With roll = 0, column Y = (-SA, CA, 0).
    az = std::atan2(-r(0, 1), r(1, 1));
  }
  return Vec3(az, el, roll);
}

Status Format::Check() const {
  CLOSECAP_RETURN_IF_ERROR(CheckItemList(items));
  if (header == HeaderStyle::kFiveByte && !(command_letter >= 'A' && command_letter <= 'Z'))
    return InvalidArgument(std::string("LIBERTY header command letter '") + command_letter +
                           "' must be an upper-case letter");
  return Status::Ok();
}

namespace {

// printf-style fixed field: "%*.*f" with the sign next to the digits, and no "-0.000".
void AppendFixed(double v, int width, int decimals, std::string* out) {
  char buf[64];
  double scale = std::pow(10.0, decimals);
  if (std::round(std::fabs(v) * scale) == 0.0) v = 0.0;  // avoid "-0.000"
  int n = std::snprintf(buf, sizeof(buf), "%*.*f ", width, decimals, v);
  out->append(buf, static_cast<size_t>(n));
}

// "Sx.xxxxxxESxxxB": sign byte (' ' or '-'), 7 significant digits, 3-digit exponent.
void AppendExtended(double v, std::string* out) {
  char buf[64];
  if (!std::isfinite(v)) v = 0.0;
  std::snprintf(buf, sizeof(buf), "%.6E", std::fabs(v));  // "1.608200E+01"
  char* e = std::strchr(buf, 'E');
  int exp = std::atoi(e + 1);
  bool negative = std::signbit(v) && std::fabs(v) != 0.0;
  if (std::atof(buf) == 0.0) { negative = false; exp = 0; }
  out->push_back(negative ? '-' : ' ');
  out->append(buf, static_cast<size_t>(e - buf));
  char tail[16];
  int n = std::snprintf(tail, sizeof(tail), "E%c%03d ", exp < 0 ? '-' : '+', std::abs(exp));
  out->append(tail, static_cast<size_t>(n));
}

void AppendUnsigned(uint32_t v, std::string* out) {
  char buf[16];
  int n = std::snprintf(buf, sizeof(buf), "%u ", v);
  out->append(buf, static_cast<size_t>(n));
}

char Flag(int v, int max) {
  if (v < 0) v = 0;
  if (v > max) v = max;
  return static_cast<char>('0' + v);
}

}  // namespace

void AppendRecord(const Format& format, const StationState& s, std::string* out) {
  int st = s.station;
  out->push_back(static_cast<char>('0' + (st / 10) % 10));
  out->push_back(static_cast<char>('0' + st % 10));
  if (format.header == HeaderStyle::kFiveByte) out->push_back(format.command_letter);
  out->push_back(s.error);
  out->push_back(' ');

  const double per_unit = MetresPerUnit(format.units);
  Vec3 pos = s.position_m / per_unit;
  Quat q = s.orientation.normalized();
  for (int item : format.items) {
    switch (item) {
      case kItemSpace: out->push_back(' '); break;
      case kItemCrLf: out->append("\r\n"); break;
      case kItemPosition:
        for (int i = 0; i < 3; ++i) AppendFixed(pos[i], 8, 3, out);
        break;
      case kItemPositionExt:
        for (int i = 0; i < 3; ++i) AppendExtended(pos[i], out);
        break;
      case kItemEuler: {
        Vec3 e = AzElRollDegFromQuat(q);
        for (int i = 0; i < 3; ++i) AppendFixed(e[i], 8, 3, out);
        break;
      }
      case kItemEulerExt: {
        Vec3 e = AzElRollDegFromQuat(q);
        for (int i = 0; i < 3; ++i) AppendExtended(e[i], out);
        break;
      }
      case kItemDirectionCosines: {
        Mat3 r = q.toRotationMatrix();
        for (int row = 0; row < 3; ++row) {  // row k = sensor axis k = column k of R
          for (int i = 0; i < 3; ++i) AppendFixed(r(i, row), 8, 5, out);
          out->append("\r\n");
        }
        break;
      }
      case kItemQuaternion:
        AppendFixed(q.w(), 8, 5, out);
        AppendFixed(q.x(), 8, 5, out);
        AppendFixed(q.y(), 8, 5, out);
        AppendFixed(q.z(), 8, 5, out);
        break;
      case kItemTimestamp: AppendUnsigned(s.timestamp_ms, out); break;
      case kItemFrameCount: AppendUnsigned(s.frame_count, out); break;
      case kItemStylus: out->push_back(Flag(s.stylus, 1)); break;
      case kItemDistortion: out->push_back(Flag(s.distortion, 2)); break;
      case kItemSync: out->push_back(Flag(s.sync, 1)); break;
      default: break;  // excluded by Format::Check
    }
  }
}

std::string FormatRecord(const Format& format, const StationState& state) {
  std::string out;
  AppendRecord(format, state, &out);
  return out;
}

void AppendFrame(const Format& format, const std::vector<StationState>& stations, std::string* out) {
  for (const StationState& s : stations) AppendRecord(format, s, out);
}

std::string FormatFrame(const Format& format, const std::vector<StationState>& stations) {
  std::string out;
  AppendFrame(format, stations, &out);
  return out;
}

double PrintedPositionMetres(double position_m, int item, Units units) {
  std::string field;
  const double per_unit = MetresPerUnit(units);
  if (item == kItemPositionExt)
    AppendExtended(position_m / per_unit, &field);
  else
    AppendFixed(position_m / per_unit, 8, 3, &field);
  return std::strtod(field.c_str(), nullptr) * per_unit;
}

}  // namespace closecap::liberty
