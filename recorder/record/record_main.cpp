// closecap-record: records one recording (LIBERTY stream and/or Kinect frames)
// into a raw session folder (docs/session_format.md).
//
//   closecap-record --session DIR --kind KIND --label LABEL [--liberty /dev/ttyUSB0]
//                   [--kinect freenect|openni2|replay:DIR|none] [--kinect-seconds S]
//                   [--duration S] [--items 2,7,8,9,1] [--notes TEXT]
//
// Stops on Enter (stdin a terminal), Ctrl-C, SIGTERM or after --duration,
// always flushing first. Exit status: 0 stopped as asked; 1 bad arguments or
// session; 2 device did not start; 3 disk full; 4 LIBERTY lost; 5 Kinect
// failure; 6 other I/O error.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/signalfd.h>
#include <time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/fs.h"
#include "pipeline/liberty/liberty_format.h"
#include "pipeline/liberty/liberty_parser.h"
#include "pipeline/log.h"
#include "pipeline/session/session.h"
#include "recorder/record/kinect.h"
#include "recorder/record/liberty_link.h"

namespace cs = closecap::session;
namespace rec = closecap::recorder;
using closecap::Status;

namespace {

enum Exit { kOk = 0, kUsage = 1, kStartFailed = 2, kDiskFull = 3, kDeviceLost = 4, kKinectFailed = 5, kIo = 6 };

struct Options {
  std::string session_dir;
  std::string kind;
  std::string label;
  std::string liberty_port;
  std::string kinect = "none";
  double kinect_seconds = -1;  // < 0: default for the kind
  double duration = 0;         // 0: until stopped
  std::string items = "2,7,8,9,1";
  std::string rate = "240";
  std::string hemisphere = "1,0,0";
  std::string notes;
  std::string session_id;
  int kinect_queue = 32;  // ~50 MB: absorbs a take's first second when the disk stalls
  int kinect_writers = 2;
};

// Set while the disk reserve file exists, so that Die() removes it.
std::string g_reserve_path;

[[noreturn]] void Die(int code, const std::string& message) {
  std::fprintf(stderr, "closecap-record: error: %s\n", message.c_str());
  if (!g_reserve_path.empty()) ::unlink(g_reserve_path.c_str());
  std::exit(code);
}

std::string IsoNowUtc() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

// A small preallocated file, deleted before the final session.yaml is
// written, so a full disk still leaves room to close the recording properly.
class DiskReserve {
 public:
  explicit DiskReserve(const closecap::fs::path& dir) : path_(dir / ".closecap-record-reserve") {
    int fd = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) {
      error_ = errno;
    } else {
      if (int e = posix_fallocate(fd, 0, kBytes); e != 0) {
        // No fallocate on this file system: write the bytes instead; a short write is a full disk.
        std::vector<char> zeros(kBytes, 0);
        const ssize_t n = ::write(fd, zeros.data(), zeros.size());
        if (n != static_cast<ssize_t>(zeros.size())) error_ = n < 0 ? errno : ENOSPC;
        if (e == ENOSPC || e == EDQUOT) error_ = e;
      }
      ::fsync(fd);
      ::close(fd);
    }
    g_reserve_path = path_.string();
  }
  // errno of a failed reservation (ENOSPC: the disk is already full), 0 when it holds.
  int error() const { return error_; }
  static constexpr size_t kBytes = 256 * 1024;
  void Release() {
    ::unlink(path_.c_str());
    g_reserve_path.clear();
  }
  ~DiskReserve() { Release(); }

 private:
  closecap::fs::path path_;
  int error_ = 0;
};

std::vector<int> StationsFromMask(uint32_t mask) {
  std::vector<int> s;
  for (int i = 1; i <= 16; ++i)
    if (mask & (1u << i)) s.push_back(i);
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  // Signals are taken synchronously through a signalfd by the main loop; every
  // thread inherits the mask, so no thread is interrupted mid-write. Blocked
  // first thing, so a SIGTERM that arrives while the arguments are parsed (a
  // loaded machine) stays pending for the main loop instead of killing us.
  sigset_t sigs;
  sigemptyset(&sigs);
  sigaddset(&sigs, SIGINT);
  sigaddset(&sigs, SIGTERM);
  sigaddset(&sigs, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &sigs, nullptr);
  signal(SIGPIPE, SIG_IGN);
  closecap::InitLogging();
  Options o;
  CLI::App app{"closecap-record: record one LIBERTY + Kinect recording into a raw session folder"};
  app.add_option("--session", o.session_dir, "session folder (created if missing)")->required();
  app.add_option("--kind", o.kind, "field_calibration | landmarks | world_scan | object_scan | take | camera_calibration | actor_calibration")->required();
  app.add_option("--label", o.label, "recording label, unique in the session (letters, digits, _ - .)")->required();
  app.add_option("--liberty", o.liberty_port, "LIBERTY serial port, e.g. /dev/ttyUSB0 (omit for none)");
  app.add_option("--kinect", o.kinect, "freenect | openni2 | replay:DIR | none");
  app.add_option("--kinect-seconds", o.kinect_seconds,
                 "record the Kinect only for the first S seconds (default: 3 for a take, the whole recording "
                 "otherwise; 0 = whole recording)");
  app.add_option("--duration", o.duration, "stop after S seconds (default: on Enter / Ctrl-C / SIGTERM)");
  app.add_option("--items", o.items, "LIBERTY output item list (the O command)");
  app.add_option("--rate", o.rate, "LIBERTY update rate in Hz: 240 (R4) or 120 (R3)")->check(CLI::IsMember({"240", "120"}));
  app.add_option("--hemisphere", o.hemisphere, "LIBERTY hemisphere vector (the H command)");
  app.add_option("--notes", o.notes, "operator notes stored in session.yaml");
  app.add_option("--session-id", o.session_id, "session id for a new session (default: the folder name)");
  app.add_option("--kinect-queue", o.kinect_queue, "Kinect frames buffered before dropping");
  app.add_option("--kinect-writers", o.kinect_writers, "PNG writer threads");
  CLI11_PARSE(app, argc, argv);

  // ---- arguments
  auto kind = cs::ParseRecordingKind(o.kind);
  if (!kind.ok()) Die(kUsage, kind.status().message());
  if (Status st = cs::CheckLabel(o.label); !st.ok()) Die(kUsage, st.message());
  auto items = closecap::liberty::ParseItemList(o.items);
  if (!items.ok()) Die(kUsage, "--items: " + items.status().message());
  std::array<int, 3> hemi{};
  if (std::sscanf(o.hemisphere.c_str(), "%d,%d,%d", &hemi[0], &hemi[1], &hemi[2]) != 3)
    Die(kUsage, "--hemisphere: expected three integers like 1,0,0, got '" + o.hemisphere + "'");
  if (o.duration < 0) Die(kUsage, "--duration must be >= 0");
  if (o.liberty_port.empty() && o.kinect == "none") Die(kUsage, "nothing to record: give --liberty and/or --kinect");
  double kinect_seconds = o.kinect_seconds;
  if (kinect_seconds < 0) kinect_seconds = *kind == cs::RecordingKind::kTake ? 3.0 : 0.0;
  rec::KinectWriterOptions kopt;
  kopt.queue_frames = o.kinect_queue;
  kopt.writers = o.kinect_writers;
  if (Status st = kopt.Check(); !st.ok()) Die(kUsage, st.message());

  int sfd = signalfd(-1, &sigs, SFD_CLOEXEC | SFD_NONBLOCK);

  // ---- session
  const closecap::fs::path dir = o.session_dir;
  std::error_code ec;
  closecap::fs::create_directories(dir, ec);
  if (ec) Die(kUsage, "cannot create session folder " + dir.string() + ": " + ec.message());
  // One recorder per session folder: a second one would read the same session.yaml, and the last to write it
  // would drop the other's recording (its files orphaned, its label lost). The lock is held until exit (the
  // kernel releases it whatever the exit); the empty lock file stays, unlinking it would race a waiting recorder.
  {
    const closecap::fs::path lock = dir / ".closecap-record.lock";
    const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0)
      Die(errno == ENOSPC || errno == EDQUOT ? kDiskFull : kIo, "cannot create " + lock.string() + ": " + std::strerror(errno));
    if (::flock(fd, LOCK_EX | LOCK_NB) != 0)
      Die(kUsage, "session " + dir.string() + " is in use by another closecap-record (" + lock.string() +
                      " is locked): one recorder per session folder");
  }
  const closecap::fs::path yaml = cs::SessionYamlPath(dir);
  cs::Session session;
  if (closecap::fs::exists(yaml)) {
    auto s = cs::ReadSessionYaml(yaml);
    if (!s.ok()) Die(kUsage, s.status().message());
    session = std::move(s).value();
    if (session.FindRecording(o.label))
      Die(kUsage, "session " + dir.string() + " already has a recording '" + o.label +
                      "': recordings are never overwritten, choose another label");
  } else {
    session.id = o.session_id.empty() ? closecap::fs::absolute(dir).lexically_normal().filename().string() : o.session_id;
    if (session.id.empty()) session.id = closecap::fs::absolute(dir).parent_path().filename().string();
    session.date = IsoNowUtc();
  }
  if (!o.notes.empty()) session.notes = session.notes.empty() ? o.notes : session.notes + "\n" + o.notes;
  for (const char* sub : {"liberty", "kinect"}) closecap::fs::create_directories(dir / sub, ec);
  if (closecap::fs::exists(cs::LibertyTxtPath(dir, o.label)) || closecap::fs::exists(cs::KinectDir(dir, o.label)))
    Die(kUsage, "files for label '" + o.label + "' already exist in " + dir.string() + " (left by a failed start?)");
  DiskReserve reserve(dir);
  // A disk already full at start is a full disk (exit 3, docs/recorder.md), found before the device is opened, so
  // nothing is recorded and the label stays free.
  if (reserve.error() != 0)
    Die(reserve.error() == ENOSPC || reserve.error() == EDQUOT ? kDiskFull : kIo,
        "cannot reserve " + std::to_string(DiskReserve::kBytes / 1024) + " KB in " + dir.string() +
            " to close recordings safely: " + std::strerror(reserve.error()));

  // ---- LIBERTY: open, identify, configure (before anything is written)
  std::unique_ptr<rec::LibertyLink> link;
  cs::LibertyDevice ldev;
  if (!o.liberty_port.empty()) {
    auto l = rec::LibertyLink::Open(o.liberty_port);
    if (!l.ok()) Die(kStartFailed, l.status().message());
    link = std::move(l).value();
    auto ident = link->Identify();
    if (!ident.ok()) Die(kStartFailed, ident.status().message());
    ldev.port = o.liberty_port;
    ldev.identification = *ident;
    ldev.units = "cm";
    ldev.items = *items;
    ldev.rate_hz = o.rate == "120" ? 120.0 : 240.0;
    ldev.hemisphere = hemi;
    ldev.commands = {"F0", "U1", o.rate == "120" ? "R3" : "R4", "O*," + closecap::liberty::ItemListToString(*items),
                     "H*," + std::to_string(hemi[0]) + "," + std::to_string(hemi[1]) + "," + std::to_string(hemi[2]),
                     "Q0"};
    auto answers = link->SendConfiguration(ldev.commands);
    if (!answers.ok()) Die(kStartFailed, answers.status().message());
    if (!answers->empty()) {
      std::string shown;
      for (char c : *answers) shown += (c == '\r') ? std::string("\\r") : (c == '\n') ? std::string("\\n") : std::string(1, c);
      Die(kStartFailed, "the LIBERTY on " + o.liberty_port + " answered the configuration with '" + shown +
                            "' (a command was refused)");
    }
    ldev.commands.push_back("C");
    if (session.liberty) {
      const auto& d = *session.liberty;
      if (d.items != ldev.items || d.units != ldev.units || d.rate_hz != ldev.rate_hz || d.hemisphere != ldev.hemisphere)
        Die(kUsage, "session " + dir.string() +
                        " was recorded with another LIBERTY configuration (items/units/rate/hemisphere); start a "
                        "new session for this one");
      ldev.stations = d.stations;
    }
    if (session.liberty && session.liberty->identification != ldev.identification)
      spdlog::warn("the LIBERTY identification differs from the one recorded in {}; keeping the first", yaml.string());
    if (!session.liberty) session.liberty = ldev;
  }

  // ---- Kinect: open the source
  std::unique_ptr<rec::KinectRecorder> kinect;
  std::unique_ptr<rec::KinectSource> ksource;
  if (o.kinect != "none") {
    auto src = rec::OpenKinectSource(o.kinect);
    if (!src.ok()) Die(kStartFailed, src.status().message());
    ksource = std::move(src).value();
    cs::KinectDevice kd = ksource->Describe();
    if (!session.kinect) session.kinect = kd;
    const auto ipath = cs::IntrinsicsPath(dir);
    if (!closecap::fs::exists(ipath)) {
      cs::KinectIntrinsics k;
      if (auto ki = ksource->Intrinsics()) {
        k = *ki;
      } else {
        spdlog::warn("Kinect source gives no intrinsics; writing the Kinect v1 defaults (fx=fy=525, cx=319.5, "
                     "cy=239.5) to {}", ipath.string());
        k.width = kd.depth_width;
        k.height = kd.depth_height;
      }
      if (Status st = cs::WriteIntrinsicsYaml(ipath, k); !st.ok()) Die(kIo, st.message());
    }
  }

  // ---- a stop asked for while the devices were being identified and configured: the recording never started,
  // so it records nothing and keeps no label (it used to become a 0-second `complete: true` recording).
  {
    sigset_t pending;
    sigpending(&pending);
    for (int sig : {SIGINT, SIGTERM, SIGHUP})
      if (sigismember(&pending, sig)) {
        std::fprintf(stderr, "closecap-record: stopped (%s) before recording '%s' started: nothing recorded, the label "
                     "stays free\n", strsignal(sig), o.label.c_str());
        reserve.Release();
        std::exit(kOk);
      }
  }

  // ---- the recording entry, written before any data
  cs::Recording r;
  r.label = o.label;
  r.kind = *kind;
  r.complete = false;
  if (link) r.files = {"liberty/" + o.label + ".txt", "liberty/" + o.label + ".idx"};
  if (ksource) r.files.push_back("kinect/" + o.label + "/frames.csv");
  session.recordings.push_back(r);
  auto write_session = [&](const cs::Recording& rr) {
    session.recordings.back() = rr;
    return cs::WriteSessionYaml(yaml, session);
  };

  const int64_t start_ns = rec::MonotonicNs();
  r.start_host_ns = start_ns;
  r.start_wall_ns = rec::WallNs();
  if (Status st = write_session(r); !st.ok()) Die(kIo, st.message());

  if (link) {
    Status st = link->StartCapture(cs::LibertyTxtPath(dir, o.label).string(), cs::LibertyIdxPath(dir, o.label).string());
    if (!st.ok()) Die(kStartFailed, st.message());
  }
  if (ksource) {
    kinect = std::make_unique<rec::KinectRecorder>(std::move(ksource), cs::KinectDir(dir, o.label), kopt);
    Status st = kinect->Start(kinect_seconds);
    if (!st.ok()) {
      if (link) (void)link->StopCapture();
      Die(kStartFailed, st.message());
    }
  }
  // Enter stops only a foreground recorder: a background one reading the
  // terminal would be stopped by SIGTTIN.
  // (tcgetpgrp fails for a terminal that is not our controlling one: no SIGTTIN then.)
  const pid_t foreground = isatty(0) ? tcgetpgrp(0) : -1;
  const bool tty = isatty(0) && (foreground < 0 || foreground == getpgrp());
  std::fprintf(stderr, "closecap-record: recording '%s' (%s) into %s%s\n", o.label.c_str(), o.kind.c_str(),
               dir.string().c_str(),
               o.duration > 0 ? (" for " + std::to_string(o.duration) + " s").c_str()
                              : (tty ? "; press Enter or Ctrl-C to stop" : "; send SIGTERM or Ctrl-C to stop"));

  // ---- wait for a stop
  std::string reason;
  int exit_code = kOk;
  std::string failure;
  int64_t last_index_flush = start_ns;
  bool kinect_closed = false;
  while (reason.empty()) {
    pollfd pfds[2];
    int n = 0;
    pfds[n++] = {sfd, POLLIN, 0};
    if (tty) pfds[n++] = {0, POLLIN, 0};
    int pr = poll(pfds, n, 50);
    const int64_t now = rec::MonotonicNs();
    if (pr > 0 && (pfds[0].revents & POLLIN)) {
      signalfd_siginfo si;
      (void)!::read(sfd, &si, sizeof(si));
      reason = "signal";
      std::fprintf(stderr, "closecap-record: %s received, stopping\n", strsignal(static_cast<int>(si.ssi_signo)));
      break;
    }
    if (tty && pr > 0 && (pfds[1].revents & (POLLIN | POLLHUP))) {
      char buf[256];
      ssize_t got = ::read(0, buf, sizeof(buf));
      if (got <= 0 || std::memchr(buf, '\n', static_cast<size_t>(got))) {
        reason = "enter";
        break;
      }
    }
    if (o.duration > 0 && now - start_ns >= static_cast<int64_t>(o.duration * 1e9)) {
      reason = "duration";
      break;
    }
    if (link && link->failure() != rec::Failure::kNone) {
      failure = link->failure_message();
      reason = link->failure() == rec::Failure::kDeviceLost ? "device_lost"
               : link->failure() == rec::Failure::kDiskFull ? "disk_full" : "io_error";
      exit_code = link->failure() == rec::Failure::kDeviceLost ? kDeviceLost
                  : link->failure() == rec::Failure::kDiskFull ? kDiskFull : kIo;
      break;
    }
    if (kinect && kinect->failed()) {
      failure = kinect->failure_message();
      reason = kinect->disk_full() ? "disk_full" : "kinect_error";
      exit_code = kinect->disk_full() ? kDiskFull : kKinectFailed;
      break;
    }
    if (kinect && !kinect_closed && kinect->capture_finished()) {
      // Kinect window over (take) or source ended: close its files now.
      Status st = kinect->Stop();
      kinect_closed = true;
      if (!st.ok()) {
        failure = st.message();
        reason = "disk_full";
        exit_code = kDiskFull;
        break;
      }
    }
    if (kinect && !kinect_closed && now - last_index_flush >= 1000000000LL) {
      last_index_flush = now;
      if (Status st = kinect->FlushIndex(); !st.ok()) {
        failure = st.message();
        reason = "disk_full";
        exit_code = kDiskFull;
        break;
      }
    }
  }
  const int64_t stop_ns = rec::MonotonicNs();
  if (kinect) kinect->RequestStop(stop_ns);
  if (!failure.empty())
    std::fprintf(stderr, "closecap-record: error: %s%s; stopping cleanly\n", reason == "disk_full" ? "disk full: " : "",
                 failure.c_str());

  // ---- stop: flush everything, then close the recording entry
  if (link) {
    Status st = link->StopCapture();
    if (!st.ok()) {
      std::fprintf(stderr, "closecap-record: error: %s\n", st.message().c_str());
      if (exit_code == kOk) exit_code = kIo;
    }
    // A stop for another reason may still have hit a full disk at the end.
    if (exit_code == kOk && link->failure() == rec::Failure::kDiskFull) {
      exit_code = kDiskFull;
      reason = "disk_full";
      std::fprintf(stderr, "closecap-record: error: %s\n", link->failure_message().c_str());
    }
  }
  if (kinect) {
    Status st = kinect->Stop();
    if (!st.ok() && exit_code == kOk) {
      exit_code = kDiskFull;
      reason = "disk_full";
      std::fprintf(stderr, "closecap-record: error: %s\n", st.message().c_str());
    }
    r.kinect_frames_offered = kinect->offered();
    r.kinect_frames_written = kinect->written();
    r.kinect_frames_dropped = kinect->dropped();
  }
  reserve.Release();

  std::string summary;
  if (link) {
    r.liberty_bytes = static_cast<int64_t>(link->bytes());
    closecap::liberty::ParserOptions po;
    po.items = *items;
    po.units = closecap::liberty::Units::kCentimetres;
    po.rate_hz = ldev.rate_hz;
    auto stats = closecap::liberty::ParseFile(cs::LibertyTxtPath(dir, o.label), po, nullptr);
    if (stats.ok()) {
      std::vector<int> stations = StationsFromMask(stats->station_mask);
      if (session.liberty->stations.empty()) session.liberty->stations = stations;
      else if (stations != session.liberty->stations) r.stations = stations;
      summary += "LIBERTY: " + std::to_string(link->bytes()) + " bytes in " + std::to_string(link->chunks()) +
                 " reads; " + closecap::liberty::SummaryText(*stats, po) + "\n";
    } else {
      summary += "LIBERTY: " + std::to_string(link->bytes()) + " bytes; parse: " + stats.status().message() + "\n";
    }
  }
  if (kinect) {
    summary += "Kinect: " + std::to_string(r.kinect_frames_written) + " of " + std::to_string(r.kinect_frames_offered) +
               " frames written, " + std::to_string(r.kinect_frames_dropped) + " dropped (writer queue full, or a write failed; disk or CPU " +
               "too slow); " + std::to_string(kinect->mean_write_ms()).substr(0, 6) + " ms per frame per writer\n";
  }
  r.stop_host_ns = stop_ns;
  r.stop_reason = reason;
  r.complete = true;
  if (Status st = write_session(r); !st.ok()) {
    std::fprintf(stderr, "closecap-record: error: cannot close the recording in %s: %s (it stays marked incomplete)\n",
                 yaml.string().c_str(), st.message().c_str());
    if (exit_code == kOk) exit_code = kIo;
  }
  std::fprintf(stderr, "closecap-record: stopped (%s) after %.2f s\n%s", reason.c_str(), (stop_ns - start_ns) * 1e-9,
               summary.c_str());
  return exit_code;
}
