// The sample database (configs/sample.yaml) through the Slurm executor on the local cluster, against a local run:
// one job is killed with scancel while it runs (the node fails naming the job, its dependents are skipped, nothing
// partial reaches the cache), the rerun resubmits only what is not cached, and the database is then byte-identical
// to the local run's (every cache entry, manifests but for host and times, and the tree).
//
// Cost: the sample once locally (~3.5 min of CPU) and once through Slurm; set CLOSECAP_SLURM_SAMPLE_KEEP=1 to keep
// the outputs in $TMPDIR/cc_slurm_sample/.
#include <gtest/gtest.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <regex>

#include "tests/slurm/slurm_helpers.h"

namespace closecap {
namespace {

using namespace slurm_test;

const fs::path kBuiltBin = fs::path(CLOSECAP_BIN_DIR) / "closecap";
const fs::path kConfig = fs::path(CLOSECAP_SOURCE_DIR) / "configs" / "sample.yaml";
// A long node (~21 s on one CPU) whose dependents are cheap (the session's skeleton_ik and export nodes, each
// under a second), so the resume stays cheap. (skeleton_ik@s02/t01 was the victim until issue 15 made it 0.6 s:
// too short to be caught running.)
const std::string kVictim = "actor_calibration@s02";
const std::string kVictimDescribed = kVictim + " (stage actor_calibration, session s02): ";

double Since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

int Count(const std::string& summary, const std::string& what) {
  std::smatch m;
  if (!std::regex_search(summary, m, std::regex(what + " (\\d+)"))) return -1;
  return std::stoi(m[1]);
}

TEST(SlurmSample, DatabaseThroughSlurmWithAScancelledJobEqualsALocalRun) {
  if (::geteuid() != 0) GTEST_SKIP() << "the local Slurm cluster needs root";
  ASSERT_TRUE(fs::exists(kConfig)) << kConfig;
  ASSERT_EQ(StartCluster(), "");
  const fs::path dir = fs::temp_directory_path() / "cc_slurm_sample";
  fs::remove_all(dir);
  fs::create_directories(dir);
  // One binary for every run and job of the test: a private copy, so that a rebuild of build/bin/closecap while
  // the test runs (another stage's Version() bumped) cannot make the local and the Slurm run differ.
  const std::string kBin = (dir / "closecap").string();
  fs::copy_file(kBuiltBin, kBin);

  // The reference: a local run. A node that fails there (a stage's QA) must fail the same way through Slurm: what
  // is compared is the executor, not the stages.
  auto t0 = std::chrono::steady_clock::now();
  auto [rc, out] = Sh(kBin + " run " + kConfig.string() + " --output " + (dir / "local").string() + " --jobs 2 -q");
  ASSERT_TRUE(rc == 0 || rc == 1) << out;
  const int local_rc = rc;
  const std::string sum0 = out.substr(out.rfind("summary:"));
  const int local_failed = Count(sum0, "failed"), local_skipped = Count(sum0, "skipped");
  std::printf("local run: %.1f s: %s", Since(t0), sum0.substr(0, sum0.find('\n') + 1).c_str());

  // Through Slurm; one job cancelled while it runs.
  t0 = std::chrono::steady_clock::now();
  pid_t driver = ::fork();
  if (driver == 0) {
    int fd = ::open((dir / "slurm1.log").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execl(kBin.c_str(), kBin.c_str(), "run", kConfig.c_str(), "--output", (dir / "slurm").c_str(), "--executor",
            "slurm", "--no-progress", nullptr);
    std::perror(("cannot run " + std::string(kBin)).c_str());
    ::_exit(127);
  }
  std::string seen;
  int st = -1;
  const std::string job = WaitForRunningJob(dir / "slurm", kVictim, 900, 3.0, &seen, driver, &st);
  out.clear();
  if (!job.empty()) std::tie(rc, out) = Sh("scancel " + job);
  if (job.empty() || rc != 0) {
    if (st == -1) {
      ::kill(driver, SIGTERM);  // the driver cancels its jobs
      ::waitpid(driver, nullptr, 0);
    }
    FAIL() << kVictim << " never ran as a Slurm job (" << seen << "), or scancel failed: " << out
           << *ReadFile(dir / "slurm1.log");
  }
  ::waitpid(driver, &st, 0);
  const double first = Since(t0);
  const std::string log1 = *ReadFile(dir / "slurm1.log");
  ASSERT_TRUE(WIFEXITED(st)) << log1;
  EXPECT_EQ(WEXITSTATUS(st), 1) << log1;
  const std::string sum1 = log1.substr(log1.rfind("summary:"));
  std::printf("slurm run with %s cancelled: %.1f s: %s", kVictim.c_str(), first, sum1.substr(0, sum1.find('\n') + 1).c_str());
  EXPECT_EQ(Count(sum1, "failed"), local_failed + 1) << log1;
  EXPECT_GT(Count(sum1, "skipped"), local_skipped) << log1;
  EXPECT_NE(log1.find(kVictimDescribed), std::string::npos) << log1;
  EXPECT_NE(log1.find("Slurm job " + job), std::string::npos) << log1;
  // Nothing partial: every entry verifies, none is the cancelled node's.
  std::tie(rc, out) = Sh(kBin + " verify " + (dir / "slurm").string());
  EXPECT_EQ(rc, 0) << out;
  EXPECT_FALSE(fs::exists(dir / "slurm" / "database" / "s02" / "actor_calibration"));

  // The rerun submits only the failed and skipped nodes.
  t0 = std::chrono::steady_clock::now();
  std::tie(rc, out) = Sh(kBin + " run " + kConfig.string() + " --output " + (dir / "slurm").string() +
                         " --executor slurm --no-progress -q");
  EXPECT_EQ(rc, local_rc) << out;
  const std::string sum2 = out.substr(out.rfind("summary:"));
  std::printf("slurm rerun: %.1f s: %s", Since(t0), sum2.substr(0, sum2.find('\n') + 1).c_str());
  // Only what the first run did not finish runs again (nodes that fail locally fail again).
  EXPECT_EQ(Count(sum2, "failed"), local_failed) << out;
  EXPECT_EQ(Count(sum2, "skipped"), local_skipped) << out;
  EXPECT_EQ(Count(sum2, "executed"), Count(sum1, "failed") + Count(sum1, "skipped") - local_failed - local_skipped) << out;
  EXPECT_EQ(Count(sum2, "cached"), Count(sum1, "executed") + Count(sum1, "cached")) << out;
  // The same warnings as locally.
  auto [lrc, lout] = Sh(kBin + " run " + kConfig.string() + " --output " + (dir / "local").string() + " -q");
  EXPECT_EQ(Count(lout.substr(lout.rfind("summary:")), "warnings"), Count(sum2, "warnings")) << lout << out;

  // Byte identity with the local run.
  auto diffs = CompareOutputs(dir / "local", dir / "slurm");
  for (size_t k = 0; k < diffs.size() && k < 20; ++k) ADD_FAILURE() << diffs[k];
  EXPECT_TRUE(diffs.empty()) << diffs.size() << " differences";
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir / "slurm" / "cache")) entries += e.path().filename() != ".tmp";
  std::printf("compared %d cache entries: %zu differences\n", entries, diffs.size());
  if (!HasFailure() && !std::getenv("CLOSECAP_SLURM_SAMPLE_KEEP")) fs::remove_all(dir);
}

}  // namespace
}  // namespace closecap
