#include "stages/field_calibration/field_calibration_csv.h"

#include <array>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <map>

#include "pipeline/fs.h"

namespace closecap::field_calibration {

namespace {

std::string Trim(std::string_view s) {
  size_t a = 0, b = s.size();
  while (a < b && (s[a] == ' ' || s[a] == '\t')) ++a;
  while (b > a && (s[b - 1] == ' ' || s[b - 1] == '\t' || s[b - 1] == '\r')) --b;
  return std::string(s.substr(a, b - a));
}

std::vector<std::string> Split(std::string_view line) {
  std::vector<std::string> out;
  size_t start = 0;
  while (true) {
    const size_t c = line.find(',', start);
    out.push_back(Trim(line.substr(start, c == std::string_view::npos ? std::string_view::npos : c - start)));
    if (c == std::string_view::npos) break;
    start = c + 1;
  }
  return out;
}

// Iterates the lines of a text with 1-based numbers, skipping blank lines.
struct Lines {
  std::string_view text;
  size_t pos = 0;
  int number = 0;
  bool Next(std::string_view* line) {
    while (pos < text.size()) {
      const size_t e = text.find('\n', pos);
      const size_t end = e == std::string_view::npos ? text.size() : e;
      *line = text.substr(pos, end - pos);
      pos = end + 1;
      ++number;
      if (!Trim(*line).empty()) return true;
    }
    return false;
  }
};

class Table {
 public:
  Table(std::string_view text, std::string source) : lines_{text}, source_(std::move(source)) {}

  Status ReadHeader(const std::vector<std::string>& required) {
    std::string_view line;
    if (!lines_.Next(&line)) return DataLoss(source_ + ": empty file (expected a header line)");
    header_ = Split(line);
    for (const auto& name : required) {
      int found = -1;
      for (size_t i = 0; i < header_.size(); ++i)
        if (header_[i] == name) found = static_cast<int>(i);
      if (found < 0) {
        std::string all;
        for (const auto& r : required) all += (all.empty() ? "" : ",") + r;
        return DataLoss(source_ + ":" + std::to_string(lines_.number) + ": header lacks column '" + name +
                        "' (expected " + all + ")");
      }
      col_[name] = found;
    }
    return Status::Ok();
  }

  // False at the end; `status` set on a malformed row.
  bool NextRow(Status* status) {
    std::string_view line;
    if (!lines_.Next(&line)) return false;
    fields_ = Split(line);
    if (fields_.size() != header_.size()) {
      *status = DataLoss(Where() + "expected " + std::to_string(header_.size()) + " fields, got " +
                         std::to_string(fields_.size()));
    }
    return true;
  }

  std::string Where() const { return source_ + ":" + std::to_string(lines_.number) + ": "; }
  int line() const { return lines_.number; }
  const std::string& Text(const std::string& name) const { return fields_[col_.at(name)]; }

  Status Number(const std::string& name, double* out) const {
    const std::string& s = Text(name);
    const char* b = s.data();
    const char* e = b + s.size();
    if (b != e && *b == '+') ++b;
    auto r = std::from_chars(b, e, *out);
    if (s.empty() || r.ec != std::errc() || r.ptr != e || !std::isfinite(*out))
      return DataLoss(Where() + "column '" + name + "': '" + s + "' is not a finite number");
    return Status::Ok();
  }

  Status Integer(const std::string& name, int* out) const {
    const std::string& s = Text(name);
    auto r = std::from_chars(s.data(), s.data() + s.size(), *out);
    if (s.empty() || r.ec != std::errc() || r.ptr != s.data() + s.size() || *out < 0)
      return DataLoss(Where() + "column '" + name + "': '" + s + "' is not a non-negative integer");
    return Status::Ok();
  }

  // Reads prefix x,y,z,qw,qx,qy,qz as a pose (positions scaled to metres);
  // `printed`, if given, gets the seven numbers as read (file units, quaternion
  // not normalised).
  Status Pose(const std::string& prefix, double metres_per_unit, Rigid3* out,
              std::array<double, 7>* printed = nullptr) const {
    std::array<double, 7> v;
    const char* names[7] = {"x", "y", "z", "qw", "qx", "qy", "qz"};
    for (int i = 0; i < 7; ++i) CLOSECAP_RETURN_IF_ERROR(Number(prefix + names[i], &v[i]));
    if (printed) *printed = v;
    const Quat q(v[3], v[4], v[5], v[6]);
    const double n = q.norm();
    if (std::abs(n - 1.0) > 0.01) {
      char b[64];
      std::snprintf(b, sizeof b, "%.4f", n);
      return DataLoss(Where() + "quaternion " + prefix + "qw.." + prefix + "qz has norm " + b + ", expected 1");
    }
    *out = Rigid3(q, Vec3(v[0], v[1], v[2]) * metres_per_unit);
    return Status::Ok();
  }

 private:
  Lines lines_;
  std::string source_;
  std::vector<std::string> header_, fields_;
  std::map<std::string, int> col_;
};

// Repeated rows of one (position, sensor) repeat its surveyed true pose, so
// they are compared as printed, number by number (positions in the file's
// units), not as parsed poses: the angle between two parsed quaternions goes
// through acos near 1, where one rounding of the dot product is already
// 1.7e-6 deg, so byte-identical rows "differed" by more than the old 1e-6 deg.
// The tolerances are half a unit in the last place of closecap's own pose CSVs
// (field-correct prints positions with 6 decimals, quaternions with 8): two
// distinct values printed with at most that many decimals differ by at least
// twice the tolerance, so a real difference is never accepted, while parsing
// rounds ~1e-16 relative, far below it. q and -q are the same rotation.
constexpr double kPrintedPositionTolerance = 0.5e-6;    // file units
constexpr double kPrintedQuaternionTolerance = 0.5e-8;  // per component

bool SamePrintedPose(const std::array<double, 7>& a, const std::array<double, 7>& b) {
  for (int i = 0; i < 3; ++i)
    if (std::abs(a[i] - b[i]) > kPrintedPositionTolerance) return false;
  bool same = true, opposite = true;
  for (int i = 3; i < 7; ++i) {
    same = same && std::abs(a[i] - b[i]) <= kPrintedQuaternionTolerance;
    opposite = opposite && std::abs(a[i] + b[i]) <= kPrintedQuaternionTolerance;
  }
  return same || opposite;
}

}  // namespace

Result<double> MetresPerUnit(const std::string& units) {
  if (units == "m") return 1.0;
  if (units == "cm") return 0.01;
  if (units == "mm") return 0.001;
  if (units == "in") return 0.0254;
  return InvalidArgument("unknown units '" + units + "' (expected m, cm, mm or in)");
}

Result<CalibrationCsv> ParseCalibrationCsv(std::string_view text, const std::string& source,
                                           double metres_per_unit, const AveragingOptions& averaging) {
  Table table(text, source);
  CLOSECAP_RETURN_IF_ERROR(table.ReadHeader(
      {"position", "sensor", "true_x", "true_y", "true_z", "true_qw", "true_qx", "true_qy", "true_qz", "meas_x",
       "meas_y", "meas_z", "meas_qw", "meas_qx", "meas_qy", "meas_qz"}));
  struct Stream {
    CalibrationPoint point;
    int first_line = 0;
    std::vector<Rigid3> samples;
    std::array<double, 7> true_printed;  // the first row's true_* numbers
  };
  std::vector<Stream> streams;
  std::map<std::pair<std::string, int>, size_t> index;
  CalibrationCsv out;
  Status st;
  while (table.NextRow(&st)) {
    CLOSECAP_RETURN_IF_ERROR(st);
    CalibrationPoint p;
    p.position = table.Text("position");
    if (p.position.empty()) return DataLoss(table.Where() + "empty 'position'");
    CLOSECAP_RETURN_IF_ERROR(table.Integer("sensor", &p.sensor));
    std::array<double, 7> true_printed;
    CLOSECAP_RETURN_IF_ERROR(table.Pose("true_", metres_per_unit, &p.true_pose, &true_printed));
    CLOSECAP_RETURN_IF_ERROR(table.Pose("meas_", metres_per_unit, &p.measured_pose));
    ++out.num_rows;
    auto [it, inserted] = index.emplace(std::make_pair(p.position, p.sensor), streams.size());
    if (inserted) {
      streams.push_back({p, table.line(), {p.measured_pose}, true_printed});
    } else {
      Stream& s = streams[it->second];
      if (!SamePrintedPose(s.true_printed, true_printed))
        return DataLoss(table.Where() + "true pose of position '" + p.position + "' sensor " +
                        std::to_string(p.sensor) + " differs from line " + std::to_string(s.first_line));
      s.samples.push_back(p.measured_pose);
    }
  }
  if (streams.empty()) return DataLoss(source + ": no data rows");
  for (Stream& s : streams) {
    if (s.samples.size() > 1) {
      auto avg = AveragePoses(s.samples, averaging);
      if (!avg.ok())
        return avg.status().WithContext(source + ": position '" + s.point.position + "' sensor " +
                                        std::to_string(s.point.sensor) + " (first at line " +
                                        std::to_string(s.first_line) + ")");
      s.point.measured_pose = avg->pose;
      out.num_rejected += avg->num_rejected;
    }
    out.points.push_back(s.point);
  }
  return out;
}

Result<CalibrationCsv> ReadCalibrationCsv(const std::string& path, double metres_per_unit,
                                          const AveragingOptions& averaging) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  return ParseCalibrationCsv(text, path, metres_per_unit, averaging);
}

Result<std::string> CorrectTrackerCsv(const FieldCorrection& correction, std::string_view text,
                                      const std::string& source, double metres_per_unit,
                                      CorrectCsvStats* stats) {
  if (!correction.valid()) return FailedPrecondition("no field correction loaded");
  Table table(text, source);
  CLOSECAP_RETURN_IF_ERROR(
      table.ReadHeader({"frame", "station", "timestamp_ms", "x", "y", "z", "qw", "qx", "qy", "qz"}));
  std::string out = "frame,station,timestamp_ms,x,y,z,qw,qx,qy,qz,extrapolated\n";
  CorrectCsvStats s;
  Status st;
  char buf[256];
  while (table.NextRow(&st)) {
    CLOSECAP_RETURN_IF_ERROR(st);
    Rigid3 pose;
    CLOSECAP_RETURN_IF_ERROR(table.Pose("", metres_per_unit, &pose));
    const CorrectedPose c = correction.Apply(pose);
    const Vec3 p = c.pose.translation / metres_per_unit;
    const Quat& q = c.pose.rotation;
    std::snprintf(buf, sizeof buf, ",%.6f,%.6f,%.6f,%.8f,%.8f,%.8f,%.8f,%d\n", p.x(), p.y(), p.z(), q.w(), q.x(),
                  q.y(), q.z(), c.extrapolated ? 1 : 0);
    out += table.Text("frame") + "," + table.Text("station") + "," + table.Text("timestamp_ms") + buf;
    ++s.rows;
    s.extrapolated += c.extrapolated;
  }
  if (stats) *stats = s;
  return out;
}

Status CorrectTrackerCsvFile(const FieldCorrection& correction, const std::string& in_path,
                             const std::string& out_path, double metres_per_unit, CorrectCsvStats* stats) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(in_path));
  CLOSECAP_ASSIGN_OR_RETURN(std::string out, CorrectTrackerCsv(correction, text, in_path, metres_per_unit, stats));
  return WriteFileAtomic(out_path, out);
}

}  // namespace closecap::field_calibration
