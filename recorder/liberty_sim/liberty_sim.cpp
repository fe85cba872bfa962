// closecap-liberty-sim: a pseudo-terminal that behaves like a Polhemus LIBERTY
// on its serial port, so closecap-record can be tested without the device.
//
// It opens a pty (posix_openpt), prints the slave path on stdout (and into
// --path-file), and then answers the commands closecap-record sends:
//   ^V           identification text
//   F0/F1 U0/U1 R3/R4 O.. H.. Q0/Q1/Q2 ^U.. ^Y  configuration (F1 is refused:
//                only ASCII is simulated)
//   C            continuous output, one frame per device frame (240 or 120 Hz)
//   P            leave continuous mode and print the current frame once
// Records are printed by closecap_liberty's formatter, so the bytes are exactly
// what the parser expects from the device. Poses come from the scripted motion
// (scripted_motion.h, a pure function of station and frame count) or from a CSV.
//
// Device clock: the device frame counter advances at the update rate whether
// or not anything is printed; frame k is due at origin + k / rate on
// CLOCK_MONOTONIC, an absolute schedule, so pacing never drifts.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/fs.h"
#include "pipeline/liberty/liberty_format.h"
#include "recorder/liberty_sim/scripted_motion.h"

namespace {

using closecap::Quat;
using closecap::Vec3;
namespace lib = closecap::liberty;

volatile sig_atomic_t g_stop = 0;
void OnSignal(int) { g_stop = 1; }

int64_t NowNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

struct PoseTable {
  // frames[i][station] = pose; played in order, looping.
  std::vector<std::map<int, closecap::liberty_sim::ScriptedPose>> frames;
};

// CSV: header line, then "frame,station,x_m,y_m,z_m,qw,qx,qy,qz" rows grouped by frame.
bool LoadPoses(const std::string& path, PoseTable* table, std::vector<int>* stations, std::string* error) {
  std::ifstream in(path);
  if (!in) {
    *error = "cannot open pose file " + path + ": " + std::strerror(errno);
    return false;
  }
  std::string line;
  int line_no = 0;
  long last_frame = -1;
  std::map<int, bool> seen;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    if (line_no == 1 && line.find_first_of("0123456789-") != 0) continue;  // header
    std::stringstream ss(line);
    std::string cell;
    std::vector<double> v;
    while (std::getline(ss, cell, ',')) {
      char* end = nullptr;
      double d = std::strtod(cell.c_str(), &end);
      if (end == cell.c_str()) {
        *error = path + ":" + std::to_string(line_no) + ": bad number '" + cell + "'";
        return false;
      }
      v.push_back(d);
    }
    if (v.size() != 9) {
      *error = path + ":" + std::to_string(line_no) + ": expected frame,station,x_m,y_m,z_m,qw,qx,qy,qz";
      return false;
    }
    long frame = static_cast<long>(v[0]);
    int station = static_cast<int>(v[1]);
    if (station < 1 || station > 16) {
      *error = path + ":" + std::to_string(line_no) + ": station must be 1..16";
      return false;
    }
    if (frame != last_frame) {
      table->frames.emplace_back();
      last_frame = frame;
    }
    closecap::liberty_sim::ScriptedPose p;
    p.position_m = Vec3(v[2], v[3], v[4]);
    p.orientation = Quat(v[5], v[6], v[7], v[8]).normalized();
    table->frames.back()[station] = p;
    seen[station] = true;
  }
  if (table->frames.empty()) {
    *error = path + ": no poses";
    return false;
  }
  stations->clear();
  for (auto& [s, _] : seen) stations->push_back(s);
  return true;
}

class Device {
 public:
  Device(int master, std::vector<int> stations, const PoseTable* poses, lib::HeaderStyle header,
         double close_after_s, std::string identification)
      : master_(master), stations_(std::move(stations)), poses_(poses), close_after_s_(close_after_s),
        identification_(std::move(identification)) {
    format_.items = {2, 4, 1};  // device defaults: O*,2,4,1, inches, 240 Hz
    format_.units = lib::Units::kInches;
    format_.header = header;
    origin_ns_ = NowNs();
  }

  int Run() {
    std::string line;
    while (!g_stop && !closed_) {
      int64_t now = NowNs();
      int timeout_ms = 200;
      if (continuous_) {
        int64_t due = FrameTimeNs(next_frame_);
        if (due <= now) {
          EmitFrame(next_frame_, 'C');
          ++next_frame_;
          if (close_after_s_ > 0 && (now - continuous_start_ns_) * 1e-9 >= close_after_s_) {
            std::fprintf(stderr, "closecap-liberty-sim: closing the pty after %.1f s of output (simulated unplug)\n",
                         close_after_s_);
            ::close(master_);
            closed_ = true;
            break;
          }
          continue;
        }
        // Sleep until the frame is due or a command arrives (absolute deadline).
        timespec ts;
        int64_t wait = due - now;
        ts.tv_sec = wait / 1000000000LL;
        ts.tv_nsec = wait % 1000000000LL;
        pollfd pfd{master_, POLLIN, 0};
        int r = ppoll(&pfd, 1, &ts, nullptr);
        if (r > 0) ReadCommands(&line);
        continue;
      }
      pollfd pfd{master_, POLLIN, 0};
      int r = poll(&pfd, 1, timeout_ms);
      if (r > 0) ReadCommands(&line);
    }
    std::fprintf(stderr, "closecap-liberty-sim: %llu frames printed, %llu bytes, %llu write stalls\n",
                 static_cast<unsigned long long>(frames_out_), static_cast<unsigned long long>(bytes_out_),
                 static_cast<unsigned long long>(stalls_));
    return 0;
  }

 private:
  int64_t FrameTimeNs(uint64_t k) const {
    return origin_ns_ + static_cast<int64_t>((k - origin_frame_) * 1000000000ULL / rate_hz_);
  }
  uint64_t CurrentFrame(int64_t now) const {
    return origin_frame_ + static_cast<uint64_t>((now - origin_ns_) * rate_hz_ / 1000000000LL);
  }

  void ReadCommands(std::string* line) {
    char buf[1024];
    ssize_t n = ::read(master_, buf, sizeof(buf));
    if (n < 0) {
      if (errno == EAGAIN || errno == EINTR) return;
      if (errno == EIO) {  // no slave open right now; wait for one
        usleep(20000);
        return;
      }
      std::fprintf(stderr, "closecap-liberty-sim: read: %s\n", std::strerror(errno));
      g_stop = 1;
      return;
    }
    for (ssize_t i = 0; i < n; ++i) {
      char c = buf[i];
      if (c == 0x16) {  // ^V who am I
        Write(identification_);
        continue;
      }
      if (c == 0x19) {  // ^Y reset
        Reset();
        continue;
      }
      if (line->empty() && (c == 'P' || c == 'p')) {  // P takes no CR
        if (continuous_) {
          // Leave continuous mode without skipping a frame count: print what is
          // due (a loaded host may have fallen behind), then P prints the next.
          int64_t now = NowNs();
          while (FrameTimeNs(next_frame_) <= now) EmitFrame(next_frame_++, 'C');
          continuous_ = false;
          EmitFrame(next_frame_, 'P');
        } else {
          EmitFrame(CurrentFrame(NowNs()), 'P');
        }
        continue;
      }
      if (c == '\r' || c == '\n') {
        if (!line->empty()) Command(*line);
        line->clear();
        continue;
      }
      if (line->size() < 256) line->push_back(c);
    }
  }

  void Reset() {
    continuous_ = false;
    format_.items = {2, 4, 1};
    format_.units = lib::Units::kInches;
    rate_hz_ = 240;
    SetOrigin(NowNs(), 0);
    timestamp_origin_ns_ = origin_ns_;
  }

  void SetOrigin(int64_t ns, uint64_t frame) {
    origin_ns_ = ns;
    origin_frame_ = frame;
  }

  void Error(const std::string& cmd, const std::string& why) {
    // The device answers a bad command with an error record; mimic it in a
    // readable form and on stderr.
    std::fprintf(stderr, "closecap-liberty-sim: command '%s': %s\n", cmd.c_str(), why.c_str());
    Write("00" + std::string(1, cmd.empty() ? '?' : cmd[0]) + "E Invalid command: " + why + "\r\n");
  }

  void Command(const std::string& cmd) {
    char op = static_cast<char>(std::toupper(static_cast<unsigned char>(cmd[0])));
    std::string arg = cmd.substr(1);
    if (static_cast<unsigned char>(cmd[0]) == 0x15) return;  // ^U station enable: accepted
    switch (op) {
      case 'F':
        if (arg == "0") return;
        return Error(cmd, "only ASCII output (F0) is simulated");
      case 'U':
        if (arg == "0") format_.units = lib::Units::kInches;
        else if (arg == "1") format_.units = lib::Units::kCentimetres;
        else Error(cmd, "expected U0 or U1");
        return;
      case 'R':
        if (arg == "3" || arg == "4") {
          int64_t now = NowNs();
          uint64_t k = CurrentFrame(now);
          rate_hz_ = arg == "3" ? 120 : 240;
          SetOrigin(now, k);
        } else {
          Error(cmd, "expected R3 or R4");
        }
        return;
      case 'O': {
        auto items = lib::ParseItemList(cmd);
        if (!items.ok()) return Error(cmd, items.status().message());
        format_.items = *items;
        return;
      }
      case 'H':
      case 'X':
      case 'Y':
      case 'B':
        return;  // accepted; the scripted motion is already in the chosen hemisphere
      case 'Q': {
        int64_t now = NowNs();
        uint64_t k = CurrentFrame(now);
        if (arg == "0" || arg == "1" || arg.empty()) {
          SetOrigin(FrameTimeNs(k), 0);  // the frame due now becomes frame 0
        }
        if (arg == "0" || arg == "2" || arg.empty()) timestamp_origin_ns_ = origin_ns_;
        if (arg != "0" && arg != "1" && arg != "2" && !arg.empty()) Error(cmd, "expected Q0, Q1 or Q2");
        return;
      }
      case 'C': {
        int64_t now = NowNs();
        continuous_ = true;
        continuous_start_ns_ = now;
        next_frame_ = CurrentFrame(now) + 1;
        return;
      }
      default:
        return Error(cmd, "unknown command");
    }
  }

  void EmitFrame(uint64_t k, char letter) {
    format_.command_letter = letter;
    states_.clear();
    const double rate = static_cast<double>(rate_hz_);
    int64_t t_ns = FrameTimeNs(k);
    for (int s : stations_) {
      lib::StationState st;
      st.station = s;
      closecap::liberty_sim::ScriptedPose pose;
      if (poses_) {
        const auto& f = poses_->frames[k % poses_->frames.size()];
        auto it = f.find(s);
        if (it == f.end()) continue;
        pose = it->second;
      } else {
        pose = closecap::liberty_sim::ScriptedMotion(s, k, rate);
      }
      st.position_m = pose.position_m;
      st.orientation = pose.orientation;
      st.frame_count = static_cast<uint32_t>(k);
      st.timestamp_ms = static_cast<uint32_t>((t_ns - timestamp_origin_ns_) / 1000000LL);
      states_.push_back(st);
    }
    out_.clear();
    lib::AppendFrame(format_, states_, &out_);
    Write(out_);
    ++frames_out_;
  }

  // Like a UART with a small hardware buffer, but patient: a pty holds only a
  // few KB, and a loaded test machine may not schedule the reader for a while.
  // Waits up to 2 s for room, then drops the rest (the host is not reading).
  void Write(const std::string& data) {
    size_t off = 0;
    // After one give-up, drop at once until the host reads again, so commands
    // (P, ^V) are still served while nobody drains the output.
    int64_t give_up = NowNs() + (dropping_ ? 0 : 2000000000LL);
    bool stalled = false;
    while (off < data.size() && !g_stop) {
      ssize_t n = ::write(master_, data.data() + off, data.size() - off);
      if (n > 0) {
        off += static_cast<size_t>(n);
        continue;
      }
      if (n < 0 && errno != EAGAIN && errno != EINTR && errno != EIO) {
        std::fprintf(stderr, "closecap-liberty-sim: write: %s\n", std::strerror(errno));
        g_stop = 1;
        return;
      }
      if (!stalled) ++stalls_;
      stalled = true;
      if (NowNs() > give_up) {
        if (!dropping_)
          std::fprintf(stderr, "closecap-liberty-sim: host not reading for 2 s, dropping output\n");
        dropping_ = true;
        bytes_dropped_ += data.size() - off;
        return;
      }
      pollfd pfd{master_, POLLOUT, 0};
      poll(&pfd, 1, 10);
    }
    bytes_out_ += off;
    if (off == data.size()) dropping_ = false;
  }

  int master_;
  std::vector<int> stations_;
  const PoseTable* poses_;
  double close_after_s_;
  std::string identification_;
  lib::Format format_;
  int64_t rate_hz_ = 240;
  int64_t origin_ns_ = 0;
  uint64_t origin_frame_ = 0;
  int64_t timestamp_origin_ns_ = 0;
  bool continuous_ = false;
  int64_t continuous_start_ns_ = 0;
  uint64_t next_frame_ = 0;
  bool closed_ = false;
  std::vector<lib::StationState> states_;
  std::string out_;
  uint64_t frames_out_ = 0, bytes_out_ = 0, stalls_ = 0, bytes_dropped_ = 0;
  bool dropping_ = false;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"closecap-liberty-sim: a pseudo-terminal that behaves like a Polhemus LIBERTY (ASCII mode)"};
  int num_stations = 16;
  std::string path_file, poses_file;
  int header_bytes = 5;
  double close_after = 0;
  app.add_option("--stations", num_stations, "number of active stations 1..16 (stations 1..N)")
      ->check(CLI::Range(1, 16));
  app.add_option("--path-file", path_file, "also write the slave path to this file (atomically)");
  app.add_option("--poses", poses_file,
                 "CSV of poses (frame,station,x_m,y_m,z_m,qw,qx,qy,qz), played in a loop, instead of the "
                 "scripted motion");
  app.add_option("--header-bytes", header_bytes, "record header: 5 (station, command, error, blank) or 4")
      ->check(CLI::IsMember({4, 5}));
  app.add_option("--close-after", close_after,
                 "close the pty after this many seconds of continuous output (simulates unplugging); 0 = never");
  CLI11_PARSE(app, argc, argv);

  PoseTable poses;
  std::vector<int> stations;
  for (int s = 1; s <= num_stations; ++s) stations.push_back(s);
  if (!poses_file.empty()) {
    std::string error;
    if (!LoadPoses(poses_file, &poses, &stations, &error)) {
      std::fprintf(stderr, "closecap-liberty-sim: %s\n", error.c_str());
      return 2;
    }
  }

  int master = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
  if (master < 0 || grantpt(master) != 0 || unlockpt(master) != 0) {
    std::fprintf(stderr, "closecap-liberty-sim: cannot open a pseudo-terminal: %s\n", std::strerror(errno));
    return 1;
  }
  const char* slave_name = ptsname(master);
  if (!slave_name) {
    std::fprintf(stderr, "closecap-liberty-sim: ptsname: %s\n", std::strerror(errno));
    return 1;
  }
  std::string slave = slave_name;
  // Hold the slave open ourselves, raw: the master then never sees EIO between
  // clients, and no echo or CR/LF translation happens before a client sets raw mode.
  int slave_fd = ::open(slave.c_str(), O_RDWR | O_NOCTTY);
  if (slave_fd < 0) {
    std::fprintf(stderr, "closecap-liberty-sim: cannot open %s: %s\n", slave.c_str(), std::strerror(errno));
    return 1;
  }
  termios tio{};
  tcgetattr(slave_fd, &tio);
  cfmakeraw(&tio);
  cfsetispeed(&tio, B115200);
  cfsetospeed(&tio, B115200);
  tcsetattr(slave_fd, TCSANOW, &tio);

  struct sigaction sa{};
  sa.sa_handler = OnSignal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);

  std::printf("%s\n", slave.c_str());
  std::fflush(stdout);
  if (!path_file.empty()) {
    closecap::Status st = closecap::WriteFileAtomic(path_file, slave + "\n");
    if (!st.ok()) {
      std::fprintf(stderr, "closecap-liberty-sim: %s\n", st.ToString().c_str());
      return 1;
    }
  }

  std::string ident =
      "00V  Polhemus LIBERTY " + std::to_string(num_stations > 8 ? 16 : 8) +
      " sensor system (closecap-liberty-sim)\r\n"
      "     IO CPU firmware: closecap-sim 1.0\r\n"
      "     DSP firmware: closecap-sim 1.0\r\n"
      "     Active stations: " + std::to_string(stations.size()) + "\r\n";
  Device dev(master, stations, poses_file.empty() ? nullptr : &poses,
             header_bytes == 5 ? lib::HeaderStyle::kFiveByte : lib::HeaderStyle::kFourByte, close_after, ident);
  int rc = dev.Run();
  ::close(slave_fd);
  return rc;
}
