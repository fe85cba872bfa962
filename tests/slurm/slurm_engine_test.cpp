// The Slurm executor on the engine's test stages (tests/engine/test_stages.cpp) and a real single-node cluster
// (scripts/slurm_local.sh, started by the suite): a failing job fails its node with the job's log, its dependents
// are skipped and the rest is done, with the same bytes as a local run; a job killed with scancel mid-run leaves
// no cache entry and the rerun resubmits only what is missing; Ctrl-C of the driver cancels its jobs.
#include <gtest/gtest.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <sstream>

#include "tests/slurm/slurm_helpers.h"

namespace closecap {
namespace {

using namespace slurm_test;

class SlurmEngine : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (::geteuid() == 0) cluster_error_ = StartCluster();
  }
  void SetUp() override {
    if (::geteuid() != 0) GTEST_SKIP() << "the local Slurm cluster needs root";
    ASSERT_EQ(cluster_error_, "");
    root_ = fs::temp_directory_path() /
            ("cc_slurm_" + std::to_string(::getpid()) + "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    for (const char* s : {"s01", "s02"}) {
      fs::create_directories(root_ / s / "takes");
      fs::create_directories(root_ / s / "objects");
      for (int t = 1; t <= 3; ++t) Write(std::string(s) + "/takes/t0" + std::to_string(t) + ".txt", std::string(s) + " take " + std::to_string(t));
      Write(std::string(s) + "/objects/cup.txt", "a cup");
      Write(std::string(s) + "/objects/pen.txt", "a pen");
    }
  }
  void TearDown() override {
    if (!HasFailure() && !root_.empty()) fs::remove_all(root_);
  }
  void Write(const std::string& rel, const std::string& text) { std::ofstream(root_ / rel) << text; }
  // The engine test's database: 2 sessions x (3 takes, 2 objects); `t01_opts` are take s01/t01's options.
  fs::path Config(const std::string& pipeline, const std::string& t01_opts = "", const std::string& options = "") {
    std::string y = "database: test\noutput: out\npipeline: " + pipeline + "\n" + options + "sessions:\n";
    for (const char* s : {"s01", "s02"}) {
      y += std::string("  - id: ") + s + "\n    path: " + s + "\n";
      y += "    objects:\n      - {id: cup, scan: cup, station: 13}\n      - {id: pen, scan: pen, station: 14}\n";
      y += "    takes:\n";
      y += "      - {id: t01, objects: [cup]" + (std::string(s) == "s01" ? t01_opts : "") + "}\n";
      y += "      - {id: t02, objects: [cup, pen]}\n      - {id: t03}\n";
    }
    std::ofstream(root_ / "db.yaml") << y;
    return root_ / "db.yaml";
  }
  static std::string Bin() { return std::string(CLOSECAP_BIN_DIR) + "/closecap-teststages"; }
  std::string RunCmd(const fs::path& cfg, const std::string& out, const std::string& extra = "") {
    return Bin() + " run " + cfg.string() + " --output " + (root_ / out).string() + " --no-progress " + extra;
  }
  // A driver still running when a test ends (an assertion failed): interrupted, so it cancels its jobs.
  struct DriverGuard {
    pid_t pid = -1;
    ~DriverGuard() {
      if (pid <= 0 || ::waitpid(pid, nullptr, WNOHANG) == pid) return;
      ::kill(pid, SIGINT);
      for (int k = 0; k < 300 && ::waitpid(pid, nullptr, WNOHANG) != pid; ++k)
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      ::kill(pid, SIGKILL);
      ::waitpid(pid, nullptr, 0);
    }
  };
  // The driver as a child process (for signals and scancel while it runs).
  pid_t SpawnDriver(const fs::path& cfg, const std::string& out) {
    pid_t pid = ::fork();
    if (pid == 0) {
      int fd = ::open((root_ / (out + ".log")).c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(fd, 1);
      ::dup2(fd, 2);
      ::execl(Bin().c_str(), Bin().c_str(), "run", cfg.c_str(), "--output", (root_ / out).c_str(), "--executor",
              "slurm", "--no-progress", nullptr);
      std::perror(("cannot run " + Bin()).c_str());
      ::_exit(127);
    }
    return pid;
  }
  static int WaitExit(pid_t pid, double timeout_s) {
    for (int k = 0; k < timeout_s * 10; ++k) {
      int st = 0;
      if (::waitpid(pid, &st, WNOHANG) == pid) return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ::kill(pid, SIGKILL);
    ::waitpid(pid, nullptr, 0);
    return -1;
  }
  // Cache entries of `node` in an output (its manifests).
  static int EntriesOf(const fs::path& out, const std::string& node) {
    int n = 0;
    for (const auto& e : fs::directory_iterator(out / "cache")) {
      auto m = ReadFile(e.path() / "manifest.json");
      if (m.ok() && nlohmann::json::parse(*m).value("node", "") == node) ++n;
    }
    return n;
  }

  static std::string cluster_error_;
  fs::path root_;
};
std::string SlurmEngine::cluster_error_;

constexpr const char* kAll = "[t_ingest, t_object, t_take_obj, t_session_sum, t_db_index]";

TEST_F(SlurmEngine, FailingJobFailsItsNodeOthersGoOnAndBytesEqualALocalRun) {
  Write("s01/takes/t02.txt", "CORRUPT bytes");
  fs::path cfg = Config(kAll);
  auto [rc, out] = Sh(RunCmd(cfg, "slurm", "--executor slurm --max-jobs 4"));
  EXPECT_EQ(rc, 1) << out;
  // As locally (EngineTest.FailingTakeDoesNotStopIndependentWork): t_take_obj@s01/t02, t_session_sum@s01 and
  // t_db_index are skipped, the 13 others done.
  EXPECT_NE(out.find("summary: executed 13, cached 0, failed 1, skipped 3, warnings 0"), std::string::npos) << out;
  // The failure names the node, its scope, the cause, the job and its log.
  const size_t f = out.find("failed nodes:");
  ASSERT_NE(f, std::string::npos) << out;
  const std::string failure = out.substr(f, out.find('\n', out.find('\n', f) + 1) - f);
  EXPECT_NE(failure.find("t_ingest@s01/t02 (stage t_ingest, session s01, take t02)"), std::string::npos) << failure;
  EXPECT_NE(failure.find("s01/takes/t02.txt: corrupt recording"), std::string::npos) << failure;
  EXPECT_NE(failure.find("Slurm job "), std::string::npos) << failure;
  EXPECT_NE(failure.find("exit code 1"), std::string::npos) << failure;
  const size_t lp = failure.find("log /");
  ASSERT_NE(lp, std::string::npos) << failure;
  std::string log = failure.substr(lp + 4, failure.find(')', lp) - lp - 4);
  ASSERT_TRUE(fs::exists(log)) << log;
  EXPECT_NE(ReadFile(log)->find("corrupt recording"), std::string::npos) << *ReadFile(log);
  EXPECT_EQ(EntriesOf(root_ / "slurm", "t_ingest@s01/t02"), 0);
  // The same config run locally: the same cache entries, bytes and tree.
  std::tie(rc, out) = Sh(RunCmd(cfg, "local", "--jobs 2"));
  EXPECT_EQ(rc, 1) << out;
  auto diffs = CompareOutputs(root_ / "local", root_ / "slurm");
  EXPECT_TRUE(diffs.empty()) << diffs.size() << " differences, first: " << diffs.front();
  // Fixed: the rerun submits only the failed node and what it held back.
  Write("s01/takes/t02.txt", "fine bytes");
  std::tie(rc, out) = Sh(RunCmd(cfg, "slurm", "--executor slurm"));
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("summary: executed 4, cached 13, failed 0, skipped 0"), std::string::npos) << out;
  std::tie(rc, out) = Sh(Bin() + " verify " + (root_ / "slurm").string());
  EXPECT_EQ(rc, 0) << out;
}

// scancel of one job while its stage runs (and ignores SIGTERM, as CGAL's Poisson solver would: Slurm kills it
// after KillWait): the node fails naming the job, its dependents are skipped, nothing of it reaches the cache; the
// rerun submits only the failed and skipped nodes.
TEST_F(SlurmEngine, ScancelOfARunningJobLeavesNoEntryAndTheRerunResumes) {
  fs::path cfg = Config("[t_ingest, t_session_sum]", ", options: {t_ingest: {sleep_ms: 60000, ignore_cancel: true}}");
  pid_t driver = SpawnDriver(cfg, "slurm");
  DriverGuard guard{driver};
  const std::string job = WaitForRunningJob(root_ / "slurm", "t_ingest@s01/t01", 60, 1.0);
  ASSERT_NE(job, "") << "t_ingest@s01/t01 never ran as a Slurm job";
  auto [rc, out] = Sh("scancel " + job);
  ASSERT_EQ(rc, 0) << out;
  const int code = WaitExit(driver, 90);
  guard.pid = -1;
  EXPECT_EQ(code, 1) << *ReadFile(root_ / "slurm.log");
  std::string log = *ReadFile(root_ / "slurm.log");
  EXPECT_NE(log.find("summary: executed 6, cached 0, failed 1, skipped 1"), std::string::npos) << log;
  EXPECT_NE(log.find("t_ingest@s01/t01 (stage t_ingest, session s01, take t01): Slurm job " + job + " ended CANCELLED"),
            std::string::npos) << log;
  EXPECT_EQ(EntriesOf(root_ / "slurm", "t_ingest@s01/t01"), 0);
  std::tie(rc, out) = Sh(Bin() + " verify " + (root_ / "slurm").string());
  EXPECT_EQ(rc, 0) << out;
  // Resume with a short sleep for the take: only it and its session's sum run.
  cfg = Config("[t_ingest, t_session_sum]", ", options: {t_ingest: {sleep_ms: 1}}");
  std::tie(rc, out) = Sh(RunCmd(cfg, "slurm", "--executor slurm"));
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("summary: executed 2, cached 6, failed 0, skipped 0"), std::string::npos) << out;
  EXPECT_TRUE(fs::is_empty(root_ / "slurm" / "cache" / ".tmp"));
}

// Ctrl-C (SIGINT) of the driver cancels its jobs: it exits 130 with the summary, no job of the run stays queued,
// and a rerun resubmits only what is not cached.
TEST_F(SlurmEngine, InterruptingTheDriverCancelsItsJobs) {
  fs::path cfg = Config("[t_ingest, t_session_sum]", "", "options: {t_ingest: {sleep_ms: 60000}}\n");
  pid_t driver = SpawnDriver(cfg, "slurm");
  DriverGuard guard{driver};
  const std::string job = WaitForRunningJob(root_ / "slurm", "t_ingest@s01/t01", 60, 0.5);
  ASSERT_NE(job, "") << *ReadFile(root_ / "slurm.log");
  ::kill(driver, SIGINT);
  const int code = WaitExit(driver, 60);
  guard.pid = -1;
  EXPECT_EQ(code, 130) << *ReadFile(root_ / "slurm.log");
  std::string log = *ReadFile(root_ / "slurm.log");
  EXPECT_NE(log.find("summary: executed 0, cached 0"), std::string::npos) << log;
  // Every job of the run has ended (cancelled): squeue lists none of them as pending, running or completing
  // (a task that wrote its result may take a moment to leave COMPLETING).
  const std::string array = job.substr(0, job.find('_'));
  auto [rc, out] = Sh("squeue --noheader --array --me --format=%i:%T");
  for (int k = 0; k < 100 && out.find(array + "_") != std::string::npos; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    std::tie(rc, out) = Sh("squeue --noheader --array --me --format=%i:%T");
  }
  EXPECT_EQ(out.find(array + "_"), std::string::npos) << out;
  EXPECT_EQ(out.find(array + ":"), std::string::npos) << out;
  EXPECT_EQ(EntriesOf(root_ / "slurm", "t_ingest@s01/t01"), 0);
  cfg = Config("[t_ingest, t_session_sum]");
  std::tie(rc, out) = Sh(RunCmd(cfg, "slurm", "--executor slurm"));
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("summary: executed 8, cached 0, failed 0, skipped 0"), std::string::npos) << out;
}

// --group-seconds: once a stage's first nodes have run, its small nodes share tasks (one run-node runs them one
// after the other); the bytes are still those of a local run.
TEST_F(SlurmEngine, GroupedSmallNodesShareAJobAndWriteTheSameBytes) {
  fs::path cfg = Config("[t_ingest, t_session_sum]");
  auto [rc, out] = Sh(RunCmd(cfg, "slurm", "--executor slurm --max-jobs 2 --group-seconds 60"));
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("summary: executed 8, cached 0, failed 0, skipped 0"), std::string::npos) << out;
  std::map<std::string, int> per_task;
  for (const auto& e : fs::directory_iterator(root_ / "slurm" / "logs")) {
    if (e.path().extension() != ".log") continue;
    std::istringstream in(*ReadFile(e.path()));
    for (std::string line; std::getline(in, line);)
      if (size_t p = line.find(" as Slurm job "); p != std::string::npos) ++per_task[line.substr(p + 14)];
  }
  int most = 0;
  for (const auto& [task, n] : per_task) most = std::max(most, n);
  EXPECT_GE(most, 2) << "no task ran more than one node";
  EXPECT_LT(per_task.size(), 8u);
  std::tie(rc, out) = Sh(RunCmd(cfg, "local", "--jobs 2"));
  EXPECT_EQ(rc, 0) << out;
  auto diffs = CompareOutputs(root_ / "local", root_ / "slurm");
  EXPECT_TRUE(diffs.empty()) << diffs.size() << " differences, first: " << diffs.front();
}

TEST_F(SlurmEngine, BadArgumentsAreErrorsBeforeAnythingRuns) {
  fs::path cfg = Config("[t_ingest]");
  auto [rc, out] = Sh(RunCmd(cfg, "slurm", "--executor slurm --sbatch-args \"--comment 'open\""));
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("unterminated quote in --sbatch-args"), std::string::npos) << out;
  std::tie(rc, out) = Sh(RunCmd(cfg, "slurm", "--executor slurm --partition no_such_partition"));
  EXPECT_EQ(rc, 1) << out;
  EXPECT_NE(out.find("cannot submit the Slurm job: sbatch failed"), std::string::npos) << out;
  EXPECT_NE(out.find("no_such_partition"), std::string::npos) << out;
}

}  // namespace
}  // namespace closecap
