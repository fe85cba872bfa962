// End to end through the real serial path: the LIBERTY simulator on a
// pseudo-terminal, closecap-record writing a session, then `closecap run`
// importing the take, a cached second run, and `closecap reproduce`.
#include <gtest/gtest.h>

#include <fstream>
#include <map>

#include <nlohmann/json.hpp>

#include "pipeline/fs.h"
#include "stages/tracker_import/tracker_import.h"
#include "tests/common/child_process.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;
using testing::Child;
using testing::Spawn;
using testing::WaitFor;

const std::string kBin = CLOSECAP_BIN_DIR;

TEST(RecordAndProcess, TakeFromSimulatorIsImportedWithHostTimes) {
  fs::path dir = fs::temp_directory_path() / ("cc_e2e_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  fs::path pty_file = dir / "pty";
  Child sim = Spawn({kBin + "/closecap-liberty-sim", "--stations", "4", "--path-file", pty_file.string()}, dir / "sim");
  for (int i = 0; i < 500 && !fs::exists(pty_file); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  std::string pty = ReadFile(pty_file).ok() ? *ReadFile(pty_file) : "";
  while (!pty.empty() && pty.back() == '\n') pty.pop_back();
  ASSERT_FALSE(pty.empty()) << sim.Stderr();

  fs::path session = dir / "s01";
  Child rec = Spawn({kBin + "/closecap-record", "--session", session.string(), "--kind", "take", "--label", "t01",
                     "--liberty", pty, "--kinect", "none", "--duration", "2"},
                    dir / "rec");
  ASSERT_TRUE(WaitFor(&rec, 60)) << "closecap-record hung";
  ::kill(sim.pid, SIGTERM);
  WaitFor(&sim, 10);
  ASSERT_EQ(rec.ExitCode(), 0) << rec.Stderr();

  std::ofstream(dir / "db.yaml") << "database: e2e\npipeline: [tracker_import]\nsessions:\n  - id: s01\n    path: s01\n"
                                    "    takes:\n      - {id: t01}\n";
  Child run = Spawn({kBin + "/closecap", "run", (dir / "db.yaml").string(), "--output", (dir / "out").string(),
                     "--no-progress"},
                    dir / "run");
  ASSERT_TRUE(WaitFor(&run, 120));
  ASSERT_EQ(run.ExitCode(), 0) << run.Stdout() << run.Stderr();
  EXPECT_NE(run.Stdout().find("summary: executed 1, cached 0, failed 0, skipped 0"), std::string::npos) << run.Stdout();

  fs::path node = dir / "out" / "database" / "s01" / "takes" / "t01" / "tracker_import";
  auto csv = ReadFile(node / "tracker.csv");
  ASSERT_TRUE(csv.ok()) << csv.status().message();
  auto samples = tracker::ParseTrackerCsv(*csv, "tracker.csv");
  ASSERT_TRUE(samples.ok()) << samples.status().message();
  // 2 s at 240 Hz, 4 stations: no lost frame, consecutive frame numbers, evenly spaced host times.
  std::map<int, std::vector<const tracker::TrackerSample*>> by_station;
  for (const auto& s : *samples) by_station[s.station].push_back(&s);
  ASSERT_EQ(by_station.size(), 4u);
  for (const auto& [st, v] : by_station) {
    EXPECT_GE(v.size(), 440u) << "station " << st;
    for (size_t i = 1; i < v.size(); ++i) {
      ASSERT_EQ(v[i]->frame, v[i - 1]->frame + 1) << "station " << st << " sample " << i;
      double dt_ms = (v[i]->host_time_ns - v[i - 1]->host_time_ns) * 1e-6;
      ASSERT_NEAR(dt_ms, 1000.0 / 240, 0.05) << "station " << st << " sample " << i;
    }
  }
  auto qa = nlohmann::json::parse(*ReadFile(node / "qa.json"));
  EXPECT_EQ(qa["gaps"], 0);
  EXPECT_EQ(qa["bad_records"], 0);
  EXPECT_NEAR(qa["rate_hz"].get<double>(), 240.0, 1.0);
  // Chunk delays above the fitted envelope stay within serial buffering (tens of ms at worst on a loaded machine).
  EXPECT_LT(qa["clock_residual_p50_ms"].get<double>(), 20.0);
  std::printf("tracker_import: %zu samples, rate %.3f Hz, clock residual p50 %.2f ms p99 %.2f ms\n", samples->size(),
              qa["rate_hz"].get<double>(), qa["clock_residual_p50_ms"].get<double>(),
              qa["clock_residual_p99_ms"].get<double>());

  Child again = Spawn({kBin + "/closecap", "run", (dir / "db.yaml").string(), "--output", (dir / "out").string(), "-q"},
                      dir / "again");
  ASSERT_TRUE(WaitFor(&again, 60));
  EXPECT_NE(again.Stdout().find("summary: executed 0, cached 1, failed 0, skipped 0"), std::string::npos)
      << again.Stdout();

  Child rep = Spawn({kBin + "/closecap", "reproduce", (node / "manifest.json").string()}, dir / "rep");
  ASSERT_TRUE(WaitFor(&rep, 60));
  EXPECT_EQ(rep.ExitCode(), 0) << rep.Stdout() << rep.Stderr();
  EXPECT_NE(rep.Stdout().find("reproduced: all 2 outputs identical"), std::string::npos) << rep.Stdout();
  if (!HasFailure()) fs::remove_all(dir);
}

}  // namespace
}  // namespace closecap
