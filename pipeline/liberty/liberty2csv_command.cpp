// `closecap liberty2csv FILE [--session session.yaml | --items L --units U] -o OUT.csv [--summary]`
//
// Converts a raw LIBERTY ASCII recording to CSV (frame,station,timestamp_ms,
// x,y,z,qw,qx,qy,qz; metres, transmitter_from_sensor quaternion) and reports
// frames, stations, rate, gaps, duplicates and bad records on stderr.
#include <yaml-cpp/yaml.h>

#include <unistd.h>

#include <charconv>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <map>

#include "pipeline/cli.h"
#include "pipeline/fs.h"
#include "pipeline/liberty/liberty_parser.h"
#include "pipeline/status.h"

namespace closecap::liberty {
namespace {

// Reads devices.liberty.{items,units,stations,rate_hz} from a session.yaml.
Status ReadSessionYaml(const fs::path& path, ParserOptions* opt) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path.string());
  } catch (const YAML::BadFile&) {
    return NotFound("cannot open session file " + path.string());
  } catch (const YAML::Exception& e) {
    return InvalidArgument(path.string() + ": not valid YAML: " + e.what());
  }
  auto where = [&](const YAML::Node& n, const std::string& key) {
    std::string s = path.string();
    if (n.IsDefined() && n.Mark().line >= 0) s += ":" + std::to_string(n.Mark().line + 1);
    return s + ": " + key;
  };
  YAML::Node lib = root["devices"] ? root["devices"]["liberty"] : YAML::Node();
  if (!lib || !lib.IsMap()) return InvalidArgument(path.string() + ": no devices.liberty entry");
  try {
    YAML::Node items = lib["items"];
    if (!items || !items.IsSequence() || items.size() == 0)
      return InvalidArgument(where(lib, "devices.liberty.items") + " must be a non-empty list of item ids 0..12");
    opt->items.clear();
    for (const auto& it : items) opt->items.push_back(it.as<int>());
    Status st = CheckItemList(opt->items);
    if (!st.ok()) return InvalidArgument(where(items, "devices.liberty.items") + ": " + st.message());
    YAML::Node units = lib["units"];
    if (!units) return InvalidArgument(where(lib, "devices.liberty.units") + " is missing (cm or in)");
    Result<Units> u = ParseUnits(units.as<std::string>());
    if (!u.ok()) return InvalidArgument(where(units, "devices.liberty.units") + ": " + u.status().message());
    opt->units = *u;
    if (YAML::Node stations = lib["stations"]) {
      opt->stations.clear();
      for (const auto& s : stations) opt->stations.push_back(s.as<int>());
    }
    if (YAML::Node rate = lib["rate_hz"]) opt->rate_hz = rate.as<double>();
  } catch (const YAML::Exception& e) {
    return InvalidArgument(path.string() + ":" + std::to_string(e.mark.line + 1) +
                           ": bad devices.liberty entry: " + e.msg);
  }
  return Status::Ok();
}

// Writes the CSV through a temporary sibling, renamed into place at the end.
class CsvWriter : public Sink {
 public:
  Status Open(const fs::path& path) {
    path_ = path;
    std::error_code ec;
    if (!path.parent_path().empty()) fs::create_directories(path.parent_path(), ec);
    tmp_ = TempSiblingPath(path);
    f_ = std::fopen(tmp_.c_str(), "wb");
    if (!f_) return IoError("cannot create " + path.string() + ": " + std::strerror(errno));
    std::fputs("frame,station,timestamp_ms,x,y,z,qw,qx,qy,qz\n", f_);
    return Status::Ok();
  }
  ~CsvWriter() override {
    if (f_) {
      std::fclose(f_);
      ::unlink(tmp_.c_str());
    }
  }
  void OnSample(const Sample& s) override {
    if (!f_) return;
    char* p = line_;
    char* end = line_ + sizeof(line_);
    p = std::to_chars(p, end, s.frame).ptr;
    *p++ = ',';
    p = std::to_chars(p, end, s.station).ptr;
    *p++ = ',';
    if (s.has_timestamp) p = std::to_chars(p, end, s.timestamp_ms).ptr;
    for (int i = 0; i < 3; ++i) {
      *p++ = ',';
      if (s.has_position) p = std::to_chars(p, end, s.position_m[i], std::chars_format::fixed, 8).ptr;
    }
    const double q[4] = {s.orientation.w(), s.orientation.x(), s.orientation.y(), s.orientation.z()};
    for (double v : q) {
      *p++ = ',';
      if (s.has_orientation) p = std::to_chars(p, end, v, std::chars_format::fixed, 9).ptr;
    }
    *p++ = '\n';
    if (std::fwrite(line_, 1, static_cast<size_t>(p - line_), f_) != static_cast<size_t>(p - line_))
      write_failed_ = true;
  }
  void OnEvent(const Event& e) override {
    int& n = shown_[e.kind];
    if (++n <= kMaxShown) std::cerr << e.message << "\n";
    else if (n == kMaxShown + 1)
      std::cerr << opt_source_ << ": more " << EventKindName(e.kind) << " events not shown\n";
  }
  void set_source(const std::string& s) { opt_source_ = s; }
  Status Commit() {
    bool bad = write_failed_ || std::fflush(f_) != 0 || ::fsync(::fileno(f_)) != 0;
    int err = errno;
    bad = (std::fclose(f_) != 0) || bad;
    f_ = nullptr;
    if (bad) {
      ::unlink(tmp_.c_str());
      return IoError("cannot write " + path_.string() + ": " + std::strerror(err));
    }
    if (::rename(tmp_.c_str(), path_.c_str()) != 0) {
      err = errno;
      ::unlink(tmp_.c_str());
      return IoError("cannot rename into " + path_.string() + ": " + std::strerror(err));
    }
    FsyncDir(path_.parent_path().empty() ? fs::path(".") : path_.parent_path());
    return Status::Ok();
  }
  void Discard() {
    if (f_) std::fclose(f_);
    f_ = nullptr;
    ::unlink(tmp_.c_str());
  }

 private:
  static constexpr int kMaxShown = 50;
  fs::path path_, tmp_;
  std::FILE* f_ = nullptr;
  bool write_failed_ = false;
  char line_[512];
  std::map<EventKind, int> shown_;
  std::string opt_source_;
};

// Reports only (for --summary).
class ReportSink : public Sink {
 public:
  void OnEvent(const Event& e) override {
    int& n = shown_[e.kind];
    if (++n <= 50) std::cerr << e.message << "\n";
  }
  std::map<EventKind, int> shown_;
};

[[noreturn]] void Fail(const Status& st) {
  std::cerr << "closecap liberty2csv: error: " << st.message() << "\n";
  ExitWith(st.code() == StatusCode::kInvalidArgument ? 2 : 1);
}

struct Args {
  std::string file, session, items, units, output;
  bool summary = false;
};

void Run(const Args& a) {
  ParserOptions opt;
  opt.source_name = a.file;
  fs::path session = a.session;
  if (session.empty() && a.items.empty()) {
    // A recording inside a session folder: <session>/liberty/<rec>.txt.
    fs::path guess = fs::path(a.file).parent_path().parent_path() / "session.yaml";
    if (fs::path(a.file).parent_path().filename() == "liberty" && fs::exists(guess)) session = guess;
  }
  if (!session.empty()) {
    Status st = ReadSessionYaml(session, &opt);
    if (!st.ok()) Fail(st);
  } else {
    if (a.items.empty())
      Fail(InvalidArgument("the item list is unknown: pass --session session.yaml or --items (e.g. --items 2,7,8,9,1 --units cm)"));
    Result<std::vector<int>> items = ParseItemList(a.items);
    if (!items.ok()) Fail(InvalidArgument("--items: " + items.status().message()));
    opt.items = *items;
    if (a.units.empty()) Fail(InvalidArgument("--units is required with --items (cm or in)"));
    Result<Units> u = ParseUnits(a.units);
    if (!u.ok()) Fail(InvalidArgument("--units: " + u.status().message()));
    opt.units = *u;
  }
  if (!a.summary && a.output.empty()) Fail(InvalidArgument("-o OUT.csv is required (or --summary)"));
  if (!fs::is_regular_file(a.file)) Fail(NotFound("LIBERTY recording " + a.file + " does not exist or is not a file"));

  Result<Stats> stats = Stats();
  if (a.summary) {
    ReportSink sink;
    stats = ParseFile(a.file, opt, &sink);
  } else {
    CsvWriter csv;
    csv.set_source(a.file);
    Status st = csv.Open(a.output);
    if (!st.ok()) Fail(st);
    stats = ParseFile(a.file, opt, &csv);
    if (stats.ok() && stats->records == 0) {
      csv.Discard();
    } else if (stats.ok()) {
      st = csv.Commit();
      if (!st.ok()) Fail(st);
    }
  }
  if (!stats.ok()) Fail(stats.status());
  std::cerr << SummaryText(*stats, opt) << "\n";
  if (stats->records == 0)
    Fail(DataLoss(a.file + ": no valid LIBERTY record found (wrong item list " + ItemListToString(opt.items) +
                  " or units? not an ASCII recording?)" + (a.summary ? "" : "; no CSV written")));
}

void AddLiberty2CsvCommand(CLI::App& app) {
  auto args = std::make_shared<Args>();
  CLI::App* c = app.add_subcommand("liberty2csv",
                                   "Convert a raw Polhemus LIBERTY ASCII recording to CSV "
                                   "(frame,station,timestamp_ms,x,y,z,qw,qx,qy,qz; metres)");
  c->add_option("file", args->file, "raw LIBERTY recording (liberty/<recording>.txt)")->required();
  auto* s = c->add_option("--session", args->session,
                          "session.yaml giving devices.liberty.items and .units "
                          "(found automatically for <session>/liberty/*.txt)");
  auto* i = c->add_option("--items", args->items, "output item list the device used, e.g. 2,7,8,9,1");
  auto* u = c->add_option("--units", args->units, "position units of the recording: cm or in");
  s->excludes(i);
  s->excludes(u);
  c->add_option("-o,--output", args->output, "output CSV (written atomically)");
  c->add_flag("--summary", args->summary, "parse and report only, write no CSV");
  c->callback([args]() { Run(*args); });
}

}  // namespace
}  // namespace closecap::liberty

namespace {
using closecap::liberty::AddLiberty2CsvCommand;
CLOSECAP_REGISTER_COMMAND(AddLiberty2CsvCommand);
}  // namespace
