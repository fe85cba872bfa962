// End-to-end tests of closecap-record against closecap-liberty-sim (a pty that
// behaves like the LIBERTY) and a replayed Kinect frame folder.
//
// Ground truth: the simulator prints ScriptedMotion(station, frame count), so
// every parsed record can be checked against the value the device would print.
#include <fcntl.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "pipeline/fs.h"
#include "pipeline/liberty/liberty_format.h"
#include "pipeline/liberty/liberty_parser.h"
#include "pipeline/session/session.h"
#include "tests/common/child_process.h"
#include "recorder/liberty_sim/scripted_motion.h"

#include <random>

namespace fs = std::filesystem;
namespace cs = closecap::session;
namespace lib = closecap::liberty;

namespace {

const std::string kBin = CLOSECAP_BIN_DIR;

using closecap::testing::Child;
using closecap::testing::MonoNs;
using closecap::testing::Spawn;
using closecap::testing::Wait;
using closecap::testing::WaitFor;

class Simulator {
 public:
  explicit Simulator(const fs::path& dir, std::vector<std::string> extra = {}) {
    fs::path path_file = dir / "pty_path";
    std::vector<std::string> args = {kBin + "/closecap-liberty-sim", "--stations", "16", "--path-file", path_file.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    child_ = Spawn(args, dir / "sim");
    for (int i = 0; i < 250 && !fs::exists(path_file); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    auto p = closecap::ReadFile(path_file);
    if (p.ok()) {
      path_ = *p;
      while (!path_.empty() && path_.back() == '\n') path_.pop_back();
    }
  }
  ~Simulator() { Stop(); }
  void Stop() {
    if (child_.pid > 0) {
      kill(child_.pid, SIGTERM);
      WaitFor(&child_, 5);
    }
  }
  const std::string& path() const { return path_; }
  Child& child() { return child_; }

 private:
  Child child_;
  std::string path_;
};

fs::path MakeTempDir(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("closecap_rec_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// A replay folder at 30 fps: the Redwood RGB-D frames of tests/data, converted
// to PNG (they ship with the repository: missing frames are a failure).
fs::path MakeFrameFolder(const fs::path& dir, std::string* what) {
  fs::path f = dir / "frames";
  fs::create_directories(f / "color");
  fs::create_directories(f / "depth");
  std::vector<cs::FrameRow> rows;
  const fs::path redwood = fs::path(CLOSECAP_SHARED_DATA) / "rgbd_redwood";
  *what = "Redwood RGB-D frames (tests/data), converted to PNG";
  for (int i = 0; i < 5; ++i) {
    char name[32], src[32];
    std::snprintf(name, sizeof(name), "%06d.png", i);
    std::snprintf(src, sizeof(src), "%05d", i);
    const fs::path color_path = redwood / "color" / (std::string(src) + ".jpg");
    const fs::path depth_path = redwood / "depth" / (std::string(src) + ".png");
    const cv::Mat color = cv::imread(color_path.string(), cv::IMREAD_COLOR);
    const cv::Mat depth = cv::imread(depth_path.string(), cv::IMREAD_UNCHANGED);
    EXPECT_FALSE(color.empty()) << "test data missing or unreadable: " << color_path;
    EXPECT_FALSE(depth.empty()) << "test data missing or unreadable: " << depth_path;
    cv::imwrite((f / "color" / name).string(), color);
    cv::imwrite((f / "depth" / name).string(), depth);
    rows.push_back({i, i * 33333, int64_t(i) * 33333333, std::string("color/") + name, std::string("depth/") + name});
  }
  EXPECT_TRUE(cs::WriteFramesCsv(f / "frames.csv", rows).ok());
  cs::KinectIntrinsics k;  // PrimeSense values of the Redwood data
  EXPECT_TRUE(cs::WriteIntrinsicsYaml(f / "intrinsics.yaml", k).ok());
  return f;
}

struct Collect : lib::Sink {
  std::vector<lib::Sample> samples;
  std::vector<lib::Event> events;
  void OnSample(const lib::Sample& s) override { samples.push_back(s); }
  void OnEvent(const lib::Event& e) override { events.push_back(e); }
};

lib::ParserOptions Options() {
  lib::ParserOptions po;
  po.items = {2, 7, 8, 9, 1};
  po.units = lib::Units::kCentimetres;
  return po;
}

// Every parsed value equals what the device prints for the scripted truth.
void ExpectSamplesMatchScript(const Collect& c, int* checked) {
  int bad = 0;
  for (const auto& s : c.samples) {
    auto truth = closecap::liberty_sim::ScriptedMotion(s.station, s.frame, 240.0);
    for (int i = 0; i < 3; ++i) {
      double printed = lib::PrintedPositionMetres(truth.position_m[i], 2, lib::Units::kCentimetres);
      if (std::fabs(s.position_m[i] - printed) > 1e-12 && bad++ < 5)
        ADD_FAILURE() << "station " << s.station << " frame " << s.frame << " axis " << i << ": parsed "
                      << s.position_m[i] << " printed " << printed;
    }
    const auto& q = truth.orientation;
    closecap::Quat p(std::round(q.w() * 1e5) / 1e5, std::round(q.x() * 1e5) / 1e5, std::round(q.y() * 1e5) / 1e5,
                     std::round(q.z() * 1e5) / 1e5);
    p.normalize();  // the parser normalises the printed quaternion
    const double dq = (s.orientation.coeffs() - p.coeffs()).cwiseAbs().maxCoeff();
    if (dq > 1e-12 && bad++ < 5)
      ADD_FAILURE() << "station " << s.station << " frame " << s.frame << ": quaternion off by " << dq;
    // Device timestamp: ms since Q0 of frame k at 240 Hz.
    const uint64_t ts = (s.frame * 1000000000ULL / 240) / 1000000ULL;
    if (s.timestamp_ms != ts && bad++ < 5)
      ADD_FAILURE() << "frame " << s.frame << ": timestamp " << s.timestamp_ms << " expected " << ts;
    ++*checked;
  }
  EXPECT_EQ(bad, 0);
}

}  // namespace

// 10 s, 16 stations at 240 Hz, Kinect replay at 30 fps: nothing lost, every value exact.
TEST(Recorder, TenSecondsSixteenStationsWithKinect) {
  fs::path dir = MakeTempDir("ten");
  std::string frames_what;
  fs::path frames = MakeFrameFolder(dir, &frames_what);
  Simulator sim(dir);
  ASSERT_FALSE(sim.path().empty()) << "simulator did not start: " << sim.child().Stderr();
  fs::path session = dir / "session";
  Child rec = Spawn({kBin + "/closecap-record", "--session", session.string(), "--kind", "object_scan", "--label",
                     "scan_01", "--liberty", sim.path(), "--kinect", "replay:" + frames.string(), "--duration", "10",
                     "--notes", "recorder integration test"},
                    dir / "rec");
  ASSERT_TRUE(WaitFor(&rec, 60)) << "closecap-record hung";
  ASSERT_EQ(rec.ExitCode(), 0) << rec.Stderr();

  auto s = cs::OpenSession(session);  // session.yaml + every listed file present
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_EQ(s->recordings.size(), 1u);
  const cs::Recording& r = s->recordings[0];
  EXPECT_TRUE(r.complete);
  EXPECT_EQ(r.stop_reason, "duration");
  EXPECT_EQ(s->notes, "recorder integration test");
  ASSERT_TRUE(s->liberty.has_value());
  EXPECT_EQ(s->liberty->commands,
            (std::vector<std::string>{"F0", "U1", "R4", "O*,2,7,8,9,1", "H*,1,0,0", "Q0", "C"}));
  EXPECT_NE(s->liberty->identification.find("LIBERTY"), std::string::npos);
  std::vector<int> all16;
  for (int i = 1; i <= 16; ++i) all16.push_back(i);
  EXPECT_EQ(s->liberty->stations, all16);
  const double duration_s = (r.stop_host_ns - r.start_host_ns) * 1e-9;
  EXPECT_NEAR(duration_s, 10.0, 0.2);

  // Tracker: parse back; the frame counter must be continuous.
  Collect c;
  auto stats = lib::ParseFile(cs::LibertyTxtPath(session, "scan_01"), Options(), &c);
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  for (const auto& e : c.events) ADD_FAILURE() << "parser event: " << e.message;
  EXPECT_EQ(stats->gaps, 0u);
  EXPECT_EQ(stats->duplicate_frames, 0u);
  EXPECT_EQ(stats->bad_records, 0u);
  EXPECT_EQ(stats->incomplete_frames, 0u);
  EXPECT_EQ(stats->last_frame - stats->first_frame + 1, stats->frames);
  EXPECT_EQ(stats->records, stats->frames * 16);
  // 240 Hz for the ~10 s between C and P (the pacing has no drift).
  EXPECT_NEAR(static_cast<double>(stats->frames), duration_s * 240.0, 0.02 * 2400);
  EXPECT_EQ(static_cast<int64_t>(stats->bytes), r.liberty_bytes);
  int checked = 0;
  ExpectSamplesMatchScript(c, &checked);
  EXPECT_EQ(checked, static_cast<int>(stats->records));

  // .idx: one line per read, covering the file, host times inside the recording.
  auto idx = cs::ReadIdx(cs::LibertyIdxPath(session, "scan_01"));
  ASSERT_TRUE(idx.ok()) << idx.status().ToString();
  EXPECT_FALSE(idx->truncated_tail);
  ASSERT_GT(idx->entries.size(), 100u);
  EXPECT_EQ(idx->entries.front().byte_offset, 0u);
  EXPECT_LT(idx->entries.back().byte_offset, static_cast<uint64_t>(r.liberty_bytes));
  EXPECT_GE(idx->entries.front().host_monotonic_ns, r.start_host_ns);
  EXPECT_LE(idx->entries.back().host_monotonic_ns, r.stop_host_ns + 1500000000LL);
  // Pacing drift: host arrival time minus device timestamp, at its minimum
  // (the least-delayed read) over the first and over the last 2 s. Absolute
  // sleeps in the simulator mean the two minima agree to a few ms.
  double min_lag_first = 1e18, min_lag_last = 1e18;
  const uint64_t ts0 = stats->first_timestamp_ms, ts1 = stats->last_timestamp_ms;
  for (const auto& smp : c.samples) {
    int64_t chunk = cs::ChunkOfByte(idx->entries, smp.byte_offset);
    ASSERT_GE(chunk, 0);
    const double lag_ms = idx->entries[chunk].host_monotonic_ns * 1e-6 - static_cast<double>(smp.timestamp_ms);
    if (smp.timestamp_ms < ts0 + 2000) min_lag_first = std::min(min_lag_first, lag_ms);
    if (smp.timestamp_ms + 2000 > ts1) min_lag_last = std::min(min_lag_last, lag_ms);
  }
  const double drift_ms = min_lag_last - min_lag_first;
  EXPECT_LT(std::fabs(drift_ms), 10.0) << "device clock drifts against the host clock";

  // Kinect: honest counters, every listed frame on disk and lossless.
  auto rows = cs::ReadFramesCsv(cs::KinectDir(session, "scan_01") / "frames.csv");
  ASSERT_TRUE(rows.ok()) << rows.status().ToString();
  EXPECT_EQ(static_cast<int64_t>(rows->size()), r.kinect_frames_written);
  EXPECT_EQ(r.kinect_frames_offered, r.kinect_frames_written + r.kinect_frames_dropped);
  EXPECT_NEAR(static_cast<double>(r.kinect_frames_offered), duration_s * 30.0, 0.05 * 300);
  EXPECT_GT(r.kinect_frames_written, 0);
  cv::Mat src_depth = cv::imread((frames / "depth" / "000000.png").string(), cv::IMREAD_UNCHANGED);
  for (const auto& row : *rows) {
    cv::Mat color = cv::imread((cs::KinectDir(session, "scan_01") / row.color_file).string(), cv::IMREAD_UNCHANGED);
    cv::Mat depth = cv::imread((cs::KinectDir(session, "scan_01") / row.depth_file).string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(color.type(), CV_8UC3) << row.color_file;
    ASSERT_EQ(depth.type(), CV_16UC1) << row.depth_file;
    EXPECT_EQ(depth.cols, 640);
    EXPECT_GE(row.host_timestamp, r.start_host_ns);
    EXPECT_LE(row.host_timestamp, r.stop_host_ns);
    if (row.index % 5 == 0) EXPECT_EQ(cv::norm(depth, src_depth, cv::NORM_INF), 0.0) << row.depth_file;
  }
  auto intr = cs::ReadIntrinsicsYaml(cs::IntrinsicsPath(session));
  ASSERT_TRUE(intr.ok()) << intr.status().ToString();
  EXPECT_EQ(intr->fx, 525.0);

  const double cpu = rec.CpuSeconds();
  std::printf("[ figures  ] recorder CPU %.2f s over %.2f s wall (%.1f%% of one core; includes start-up and the "
              "final parse); load average now %s\n",
              cpu, rec.wall_s, 100.0 * cpu / rec.wall_s,
              closecap::ReadFile("/proc/loadavg").ok() ? closecap::ReadFile("/proc/loadavg")->substr(0, 14).c_str() : "?");
  std::printf("[ figures  ] Kinect (%s): %lld offered (%.1f/s), %lld written (%.1f/s), %lld dropped\n",
              frames_what.c_str(), static_cast<long long>(r.kinect_frames_offered), r.kinect_frames_offered / duration_s,
              static_cast<long long>(r.kinect_frames_written), r.kinect_frames_written / duration_s,
              static_cast<long long>(r.kinect_frames_dropped));
  std::printf("[ figures  ] LIBERTY: %llu frames x 16 stations, %lld bytes, %zu reads, 0 lost; pacing drift "
              "%.2f ms over %.1f s\n",
              static_cast<unsigned long long>(stats->frames), static_cast<long long>(r.liberty_bytes),
              idx->entries.size(), drift_ms, (ts1 - ts0) * 1e-3);
  std::printf("[ recorder ] %s", rec.Stderr().c_str());
  ::testing::Test::RecordProperty("recorder_cpu_percent", std::to_string(100.0 * cpu / rec.wall_s));
  ::testing::Test::RecordProperty("kinect_written_per_s", std::to_string(r.kinect_frames_written / duration_s));
  fs::remove_all(dir);
}

// kill -9: the session stays readable, the recording is marked incomplete, and
// at most ~1 s of tracker data is missing at the end.
TEST(Recorder, KillNineLeavesReadableIncompleteRecording) {
  fs::path dir = MakeTempDir("kill");
  std::string frames_what;
  fs::path frames = MakeFrameFolder(dir, &frames_what);
  Simulator sim(dir);
  ASSERT_FALSE(sim.path().empty());
  fs::path session = dir / "session";
  Child rec = Spawn({kBin + "/closecap-record", "--session", session.string(), "--kind", "take", "--label", "t1",
                     "--liberty", sim.path(), "--kinect", "replay:" + frames.string(), "--kinect-seconds", "0"},
                    dir / "rec");
  // Wait until data flows, then record ~3 s more and kill.
  fs::path txt = cs::LibertyTxtPath(session, "t1");
  for (int i = 0; i < 500 && (!fs::exists(txt) || fs::file_size(txt) == 0); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_TRUE(fs::exists(txt)) << rec.Stderr();
  std::this_thread::sleep_for(std::chrono::seconds(3));
  const int64_t kill_ns = MonoNs();
  kill(rec.pid, SIGKILL);
  Wait(&rec);
  EXPECT_EQ(rec.ExitCode(), 128 + SIGKILL);

  auto s = cs::OpenSession(session);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_EQ(s->recordings.size(), 1u);
  EXPECT_FALSE(s->recordings[0].complete);
  EXPECT_EQ(s->recordings[0].stop_host_ns, 0);
  auto idx = cs::ReadIdx(cs::LibertyIdxPath(session, "t1"));
  ASSERT_TRUE(idx.ok()) << idx.status().ToString();
  ASSERT_FALSE(idx->entries.empty());
  Collect c;
  auto stats = lib::ParseFile(txt, Options(), &c);
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  EXPECT_EQ(stats->gaps, 0u);
  EXPECT_LE(stats->bad_records, 1u);  // at most a record cut at the end
  // Frames that were due between the first chunk and the kill, minus 1 s.
  const double span = (kill_ns - idx->entries.front().host_monotonic_ns) * 1e-9;
  EXPECT_GE(static_cast<double>(stats->frames), (span - 1.0) * 240.0)
      << "frames " << stats->frames << " over " << span << " s";
  int checked = 0;
  ExpectSamplesMatchScript(c, &checked);
  auto rows = cs::ReadFramesCsv(cs::KinectDir(session, "t1") / "frames.csv");
  ASSERT_TRUE(rows.ok()) << rows.status().ToString();
  for (const auto& row : *rows)
    EXPECT_FALSE(cv::imread((cs::KinectDir(session, "t1") / row.depth_file).string(), cv::IMREAD_UNCHANGED).empty());
  std::printf("[ figures  ] kill -9 after %.2f s of data: %llu frames kept (%.2f s), %zu Kinect frames listed\n", span,
              static_cast<unsigned long long>(stats->frames), stats->frames / 240.0, rows->size());
  fs::remove_all(dir);
}

namespace {

// A 2 MB file system: tmpfs, else a loop-mounted ext2 image. Empty = impossible (reason set).
fs::path MountSmallFs(const fs::path& dir, std::string* reason, bool* loop) {
  fs::path mnt = dir / "small";
  fs::create_directories(mnt);
  *loop = false;
  if (mount("tmpfs", mnt.c_str(), "tmpfs", 0, "size=2m") == 0) return mnt;
  std::string tmpfs_error = std::strerror(errno);
  fs::path img = dir / "small.img";
  std::string cmd = "truncate -s 2M " + img.string() + " && mkfs.ext2 -q -F " + img.string() +
                    " >/dev/null 2>&1 && mount -o loop " + img.string() + " " + mnt.string() + " 2>/dev/null";
  if (std::system(cmd.c_str()) == 0) {
    *loop = true;
    return mnt;
  }
  *reason = "cannot mount a 2 MB tmpfs (" + tmpfs_error + ") nor a loop file system (needs root and loop devices)";
  return {};
}

}  // namespace

// Disk full: clear message, clean stop, valid files, non-zero exit.
TEST(Recorder, DiskFullStopsCleanly) {
  fs::path dir = MakeTempDir("full");
  std::string reason;
  bool loop = false;
  fs::path mnt = MountSmallFs(dir, &reason, &loop);
  if (mnt.empty()) {
    fs::remove_all(dir);
    GTEST_SKIP() << reason;
  }
  Simulator sim(dir);
  ASSERT_FALSE(sim.path().empty());
  fs::path session = mnt / "session";
  Child rec = Spawn({kBin + "/closecap-record", "--session", session.string(), "--kind", "landmarks", "--label", "lm",
                     "--liberty", sim.path(), "--duration", "40"},
                    dir / "rec");
  bool finished = WaitFor(&rec, 60);
  const std::string err = rec.Stderr();
  EXPECT_TRUE(finished);
  EXPECT_EQ(rec.ExitCode(), 3) << err;
  EXPECT_NE(err.find("No space left on device"), std::string::npos) << err;
  auto s = cs::ReadSessionYaml(cs::SessionYamlPath(session));
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_EQ(s->recordings.size(), 1u);
  EXPECT_EQ(s->recordings[0].stop_reason, "disk_full");
  EXPECT_TRUE(s->recordings[0].complete) << "the disk reserve should leave room to close the recording";
  auto idx = cs::ReadIdx(cs::LibertyIdxPath(session, "lm"));
  EXPECT_TRUE(idx.ok()) << idx.status().ToString();
  Collect c;
  auto stats = lib::ParseFile(cs::LibertyTxtPath(session, "lm"), Options(), &c);
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  EXPECT_GT(stats->frames, 240u);  // about 6 s fit in 2 MB
  EXPECT_EQ(stats->gaps, 0u);
  EXPECT_LE(stats->bad_records, 1u);
  std::printf("[ figures  ] disk full (%s) after %llu frames, exit %d\n", loop ? "loop ext2" : "tmpfs",
              static_cast<unsigned long long>(stats->frames), rec.ExitCode());
  sim.Stop();
  umount2(mnt.c_str(), MNT_DETACH);
  fs::remove_all(dir);
}

// The disk already full when the recorder starts: exit 3 (disk full, docs/recorder.md; it was 6, "other I/O
// error"), before the device is opened, with no recording in session.yaml and the label still free.
TEST(Recorder, DiskFullAtStartIsExit3AndRecordsNothing) {
  fs::path dir = MakeTempDir("fullstart");
  std::string reason;
  bool loop = false;
  fs::path mnt = MountSmallFs(dir, &reason, &loop);
  if (mnt.empty()) {
    fs::remove_all(dir);
    GTEST_SKIP() << reason;
  }
  fs::path session = mnt / "session";
  fs::create_directories(session / "liberty");
  fs::create_directories(session / "kinect");
  {
    // Fill the file system to its last byte.
    std::FILE* f = std::fopen((mnt / "filler").c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::vector<char> block(64 * 1024, 'x');
    while (std::fwrite(block.data(), 1, block.size(), f) == block.size()) {
    }
    std::vector<char> byte(1, 'x');
    while (std::fwrite(byte.data(), 1, 1, f) == 1 && std::fflush(f) == 0) {
    }
    std::fclose(f);
  }
  Simulator sim(dir);
  ASSERT_FALSE(sim.path().empty());
  Child rec = Spawn({kBin + "/closecap-record", "--session", session.string(), "--kind", "landmarks", "--label", "lm",
                     "--liberty", sim.path(), "--duration", "5"},
                    dir / "rec");
  ASSERT_TRUE(WaitFor(&rec, 30));
  const std::string err = rec.Stderr();
  EXPECT_EQ(rec.ExitCode(), 3) << err;
  EXPECT_NE(err.find("No space left on device"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(cs::SessionYamlPath(session))) << "nothing recorded, no session.yaml written";
  EXPECT_FALSE(fs::exists(cs::LibertyTxtPath(session, "lm")));
  EXPECT_FALSE(fs::exists(session / ".closecap-record-reserve"));
  sim.Stop();
  umount2(mnt.c_str(), MNT_DETACH);
  fs::remove_all(dir);
}

// Disk full hit by the Kinect writers first (PNGs are large): same clean stop;
// frames.csv lists only frames whose PNGs are complete.
TEST(Recorder, DiskFullFromKinectStopsCleanly) {
  fs::path dir = MakeTempDir("fullk");
  std::string reason;
  bool loop = false;
  fs::path mnt = MountSmallFs(dir, &reason, &loop);
  if (mnt.empty()) {
    fs::remove_all(dir);
    GTEST_SKIP() << reason;
  }
  std::string frames_what;
  fs::path frames = MakeFrameFolder(dir, &frames_what);
  Simulator sim(dir);
  ASSERT_FALSE(sim.path().empty());
  fs::path session = mnt / "session";
  Child rec = Spawn({kBin + "/closecap-record", "--session", session.string(), "--kind", "object_scan", "--label",
                     "obj", "--liberty", sim.path(), "--kinect", "replay:" + frames.string(), "--duration", "30"},
                    dir / "rec");
  ASSERT_TRUE(WaitFor(&rec, 45));
  const std::string err = rec.Stderr();
  EXPECT_EQ(rec.ExitCode(), 3) << err;
  EXPECT_NE(err.find("No space left on device"), std::string::npos) << err;
  auto s = cs::ReadSessionYaml(cs::SessionYamlPath(session));
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  const auto& r = s->recordings[0];
  EXPECT_EQ(r.stop_reason, "disk_full");
  EXPECT_TRUE(r.complete);
  EXPECT_EQ(r.kinect_frames_offered, r.kinect_frames_written + r.kinect_frames_dropped);
  auto rows = cs::ReadFramesCsv(cs::KinectDir(session, "obj") / "frames.csv");
  ASSERT_TRUE(rows.ok()) << rows.status().ToString();
  EXPECT_EQ(static_cast<int64_t>(rows->size()), r.kinect_frames_written);
  for (const auto& row : *rows)
    EXPECT_EQ(cv::imread((cs::KinectDir(session, "obj") / row.depth_file).string(), cv::IMREAD_UNCHANGED).type(),
              CV_16UC1);
  Collect c;
  auto stats = lib::ParseFile(cs::LibertyTxtPath(session, "obj"), Options(), &c);
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  EXPECT_EQ(stats->gaps, 0u);
  EXPECT_LE(stats->bad_records, 1u);
  sim.Stop();
  umount2(mnt.c_str(), MNT_DETACH);
  fs::remove_all(dir);
}

// Unplugging (the pty closes): clear message, valid files, exit 4.
TEST(Recorder, DeviceLostStopsCleanly) {
  fs::path dir = MakeTempDir("lost");
  Simulator sim(dir, {"--close-after", "2"});
  ASSERT_FALSE(sim.path().empty());
  fs::path session = dir / "session";
  Child rec = Spawn({kBin + "/closecap-record", "--session", session.string(), "--kind", "world_scan", "--label",
                     "w", "--liberty", sim.path(), "--duration", "30"},
                    dir / "rec");
  ASSERT_TRUE(WaitFor(&rec, 40));
  const std::string err = rec.Stderr();
  EXPECT_EQ(rec.ExitCode(), 4) << err;
  EXPECT_NE(err.find("disconnected"), std::string::npos) << err;
  auto s = cs::ReadSessionYaml(cs::SessionYamlPath(session));
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->recordings[0].stop_reason, "device_lost");
  EXPECT_TRUE(s->recordings[0].complete);
  Collect c;
  auto stats = lib::ParseFile(cs::LibertyTxtPath(session, "w"), Options(), &c);
  ASSERT_TRUE(stats.ok());
  EXPECT_NEAR(static_cast<double>(stats->frames), 2.0 * 240, 0.1 * 480);
  EXPECT_EQ(stats->gaps, 0u);
  std::printf("[ figures  ] tracker only (16 stations, 240 Hz): recorder CPU %.2f s over %.2f s wall (%.1f%%)\n",
              rec.CpuSeconds(), rec.wall_s, 100.0 * rec.CpuSeconds() / rec.wall_s);
  fs::remove_all(dir);
}

// SIGTERM while the LIBERTY is being identified and configured (the simulator answers ^V in 0.3-0.6 s): the
// recording never started, so it records nothing and the label stays free (it used to leave a 0-second
// `complete: true` recording that kept the label for good).
TEST(Recorder, SigtermDuringIdentificationRecordsNothingAndKeepsNoLabel) {
  fs::path dir = MakeTempDir("sigident");
  Simulator sim(dir);
  ASSERT_FALSE(sim.path().empty());
  fs::path session = dir / "session";
  std::vector<std::string> args = {kBin + "/closecap-record", "--session", session.string(), "--kind", "landmarks",
                                   "--label", "lm", "--liberty", sim.path(), "--duration", "1"};
  Child rec = Spawn(args, dir / "rec");
  // Wait until the recorder has blocked SIGTERM (its first statement; /proc/PID/status SigBlk, bit 15 - 1):
  // on a loaded machine, exec and the dynamic loader alone can take longer than a fixed sleep, and a SIGTERM
  // before main() kills any process. Identification then takes 0.3-0.6 s, so 50 ms later it is under way.
  for (int i = 0; i < 400; ++i) {
    std::ifstream st("/proc/" + std::to_string(rec.pid) + "/status");
    std::string line;
    unsigned long long blocked = 0;
    while (std::getline(st, line))
      if (line.rfind("SigBlk:", 0) == 0) blocked = std::stoull(line.substr(7), nullptr, 16);
    if (blocked & (1ull << (SIGTERM - 1))) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  kill(rec.pid, SIGTERM);
  ASSERT_TRUE(WaitFor(&rec, 20));
  EXPECT_EQ(rec.ExitCode(), 0) << rec.Stderr();
  EXPECT_NE(rec.Stderr().find("nothing recorded"), std::string::npos) << rec.Stderr();
  if (fs::exists(cs::SessionYamlPath(session))) {
    auto s = cs::ReadSessionYaml(cs::SessionYamlPath(session));
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    EXPECT_EQ(s->FindRecording("lm"), nullptr) << "the label was taken by a recording that never started";
  }
  EXPECT_FALSE(fs::exists(cs::LibertyTxtPath(session, "lm")));
  // The label is free: the same command records.
  Child again = Spawn(args, dir / "again");
  ASSERT_TRUE(WaitFor(&again, 30));
  EXPECT_EQ(again.ExitCode(), 0) << again.Stderr();
  auto s = cs::ReadSessionYaml(cs::SessionYamlPath(session));
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_NE(s->FindRecording("lm"), nullptr);
  EXPECT_TRUE(s->FindRecording("lm")->complete);
  sim.Stop();
  fs::remove_all(dir);
}

// Two recorders on one session folder: the second is refused at once (exit 1) and the first's recording is the
// only one in session.yaml (before, both ran, and session.yaml ended up listing one of them).
TEST(Recorder, SecondRecorderOnTheSameSessionIsRefused) {
  fs::path dir = MakeTempDir("twice");
  Simulator sim(dir);
  ASSERT_FALSE(sim.path().empty());
  fs::create_directories(dir / "second");
  Simulator sim2(dir / "second");
  ASSERT_FALSE(sim2.path().empty());
  fs::path session = dir / "session";
  Child first = Spawn({kBin + "/closecap-record", "--session", session.string(), "--kind", "landmarks", "--label",
                       "a", "--liberty", sim.path(), "--duration", "2"},
                      dir / "first");
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  Child second = Spawn({kBin + "/closecap-record", "--session", session.string(), "--kind", "landmarks", "--label",
                        "b", "--liberty", sim2.path(), "--duration", "1"},
                       dir / "second");
  ASSERT_TRUE(WaitFor(&second, 20));
  EXPECT_EQ(second.ExitCode(), 1) << second.Stderr();
  EXPECT_NE(second.Stderr().find("in use by another closecap-record"), std::string::npos) << second.Stderr();
  ASSERT_TRUE(WaitFor(&first, 30));
  EXPECT_EQ(first.ExitCode(), 0) << first.Stderr();
  auto s = cs::ReadSessionYaml(cs::SessionYamlPath(session));
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_EQ(s->recordings.size(), 1u);
  EXPECT_EQ(s->recordings[0].label, "a");
  EXPECT_FALSE(fs::exists(cs::LibertyTxtPath(session, "b")));
  sim.Stop();
  sim2.Stop();
  fs::remove_all(dir);
}

// A take keeps the Kinect for --kinect-seconds only; SIGTERM stops cleanly
// (exit 0); a second recording with the same label is refused.
TEST(Recorder, TakeKinectWindowSigtermAndLabelReuse) {
  fs::path dir = MakeTempDir("take");
  std::string frames_what;
  fs::path frames = MakeFrameFolder(dir, &frames_what);
  Simulator sim(dir);
  ASSERT_FALSE(sim.path().empty());
  fs::path session = dir / "session";
  std::vector<std::string> args = {kBin + "/closecap-record", "--session", session.string(), "--kind", "take",
                                   "--label", "take_1", "--liberty", sim.path(), "--kinect",
                                   "replay:" + frames.string(), "--kinect-seconds", "1"};
  Child rec = Spawn(args, dir / "rec");
  fs::path txt = cs::LibertyTxtPath(session, "take_1");
  for (int i = 0; i < 500 && (!fs::exists(txt) || fs::file_size(txt) == 0); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  std::this_thread::sleep_for(std::chrono::milliseconds(2500));
  kill(rec.pid, SIGTERM);
  ASSERT_TRUE(WaitFor(&rec, 20));
  EXPECT_EQ(rec.ExitCode(), 0) << rec.Stderr();
  auto s = cs::ReadSessionYaml(cs::SessionYamlPath(session));
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  const auto& r = s->recordings[0];
  EXPECT_TRUE(r.complete);
  EXPECT_EQ(r.stop_reason, "signal");
  EXPECT_EQ(r.kind, cs::RecordingKind::kTake);
  EXPECT_NEAR(static_cast<double>(r.kinect_frames_offered), 30.0, 3.0);
  auto rows = cs::ReadFramesCsv(cs::KinectDir(session, "take_1") / "frames.csv");
  ASSERT_TRUE(rows.ok());
  for (const auto& row : *rows) EXPECT_LT(row.host_timestamp - r.start_host_ns, 1500000000LL);

  Child again = Spawn(args, dir / "again");
  ASSERT_TRUE(WaitFor(&again, 20));
  EXPECT_EQ(again.ExitCode(), 1);
  EXPECT_NE(again.Stderr().find("already has a recording 'take_1'"), std::string::npos) << again.Stderr();
  // The refused run changed nothing.
  auto s2 = cs::ReadSessionYaml(cs::SessionYamlPath(session));
  ASSERT_TRUE(s2.ok());
  EXPECT_EQ(s2->recordings.size(), 1u);
  fs::remove_all(dir);
}

// The simulator plays a pose CSV, answers R3 with 120 Hz and prints the 4-byte
// header; the recorder stops on Enter when stdin is a terminal.
TEST(Recorder, PoseFileAt120HzAndStopOnEnter) {
  fs::path dir = MakeTempDir("poses");
  // 7 frames of 3 stations (2, 5, 9), seeded random poses.
  std::mt19937 rng(12345);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::map<std::pair<int, int>, closecap::liberty_sim::ScriptedPose> truth;
  std::string csv = "frame,station,x_m,y_m,z_m,qw,qx,qy,qz\n";
  for (int f = 0; f < 7; ++f)
    for (int st : {2, 5, 9}) {
      closecap::liberty_sim::ScriptedPose p;
      p.position_m = closecap::Vec3(0.4 + 0.3 * u(rng), 0.3 * u(rng), 0.3 * u(rng));
      p.orientation = closecap::Quat(u(rng), u(rng), u(rng), u(rng)).normalized();
      truth[{f, st}] = p;
      char line[256];
      std::snprintf(line, sizeof(line), "%d,%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", f, st, p.position_m.x(),
                    p.position_m.y(), p.position_m.z(), p.orientation.w(), p.orientation.x(), p.orientation.y(),
                    p.orientation.z());
      csv += line;
    }
  ASSERT_TRUE(closecap::WriteFileAtomic(dir / "poses.csv", csv).ok());
  Simulator sim(dir, {"--poses", (dir / "poses.csv").string(), "--header-bytes", "4"});
  ASSERT_FALSE(sim.path().empty()) << sim.child().Stderr();

  // A pty as the recorder's stdin, so that it sees a terminal.
  int master = posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(grantpt(master), 0);
  ASSERT_EQ(unlockpt(master), 0);
  std::string tty = ptsname(master);
  fs::path session = dir / "session";
  Child rec = Spawn({kBin + "/closecap-record", "--session", session.string(), "--kind", "field_calibration",
                     "--label", "pos_a1", "--liberty", sim.path(), "--rate", "120"},
                    dir / "rec", tty);
  fs::path txt = cs::LibertyTxtPath(session, "pos_a1");
  for (int i = 0; i < 500 && (!fs::exists(txt) || fs::file_size(txt) == 0); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  std::this_thread::sleep_for(std::chrono::seconds(2));
  ASSERT_EQ(write(master, "\n", 1), 1);
  bool done = WaitFor(&rec, 20);
  close(master);
  ASSERT_TRUE(done);
  EXPECT_EQ(rec.ExitCode(), 0) << rec.Stderr();

  auto s = cs::ReadSessionYaml(cs::SessionYamlPath(session));
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->recordings[0].stop_reason, "enter");
  EXPECT_EQ(s->liberty->rate_hz, 120.0);
  EXPECT_EQ(s->liberty->commands[2], "R3");
  EXPECT_EQ(s->liberty->stations, (std::vector<int>{2, 5, 9}));
  const double duration_s = (s->recordings[0].stop_host_ns - s->recordings[0].start_host_ns) * 1e-9;

  lib::ParserOptions po = Options();
  po.rate_hz = 120;
  Collect c;
  auto stats = lib::ParseFile(txt, po, &c);
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  EXPECT_EQ(stats->gaps, 0u);
  EXPECT_EQ(stats->bad_records, 0u);
  EXPECT_EQ(stats->last_frame - stats->first_frame + 1, stats->frames);
  EXPECT_NEAR(static_cast<double>(stats->frames), duration_s * 120.0, 0.03 * duration_s * 120.0);
  int bad = 0;
  for (const auto& smp : c.samples) {
    const auto& p = truth.at({static_cast<int>(smp.frame % 7), smp.station});
    for (int i = 0; i < 3; ++i)
      if (std::fabs(smp.position_m[i] - lib::PrintedPositionMetres(p.position_m[i], 2, lib::Units::kCentimetres)) >
          1e-12)
        ++bad;
    if ((smp.orientation.coeffs() - p.orientation.coeffs()).cwiseAbs().maxCoeff() > 1e-5) ++bad;  // 5 decimals
    if (smp.timestamp_ms != (smp.frame * 1000000000ULL / 120) / 1000000ULL) ++bad;
  }
  EXPECT_EQ(bad, 0) << "of " << c.samples.size() << " samples";
  EXPECT_EQ(c.samples.size(), stats->frames * 3);
  fs::remove_all(dir);
}
