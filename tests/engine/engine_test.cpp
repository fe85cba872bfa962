// Engine tests with the small stages of test_stages.cpp: DAG construction and
// errors, execution order, cache hits and misses for each kind of change,
// failure isolation, resume after kill -9 of a real child run, --jobs 1 vs 2
// byte equality, reproduce, and config errors naming the key.
#include <gtest/gtest.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "pipeline/engine.h"
#include "pipeline/fs.h"
#include "pipeline/hash.h"
#include "tests/common/child_process.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;

class EngineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("cc_engine_" + std::to_string(::getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    for (const char* s : {"s01", "s02"}) {
      fs::create_directories(root_ / s / "takes");
      fs::create_directories(root_ / s / "objects");
      for (int t = 1; t <= 3; ++t) WriteRaw(s, "takes/t0" + std::to_string(t) + ".txt", std::string(s) + " take " + std::to_string(t));
      WriteRaw(s, "objects/cup.txt", "a cup");
      WriteRaw(s, "objects/pen.txt", "a pen");
    }
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(root_);
  }
  void WriteRaw(const std::string& s, const std::string& rel, const std::string& text) {
    std::ofstream(root_ / s / rel) << text;
  }
  fs::path WriteConfig(const std::string& pipeline, const std::string& extra_take_opts = "",
                       const std::string& name = "db.yaml", int sleep_ms = 0) {
    std::string y = "database: test\noutput: out\npipeline: " + pipeline + "\n";
    if (sleep_ms) y += "options: {t_ingest: {sleep_ms: " + std::to_string(sleep_ms) + "}}\n";
    y += "sessions:\n";
    for (const char* s : {"s01", "s02"}) {
      y += std::string("  - id: ") + s + "\n    path: " + s + "\n";
      y += "    objects:\n      - {id: cup, scan: cup, station: 13}\n      - {id: pen, scan: pen, station: 14}\n";
      y += "    takes:\n";
      // The extra options go to take t01 of session s01 only.
      y += "      - {id: t01, objects: [cup]" + (std::string(s) == "s01" ? extra_take_opts : "") + "}\n";
      y += "      - {id: t02, objects: [cup, pen]}\n";
      y += "      - {id: t03}\n";
    }
    fs::path p = root_ / name;
    std::ofstream(p) << y;
    return p;
  }
  static constexpr const char* kAll = "[t_ingest, t_object, t_take_obj, t_session_sum, t_db_index]";

  struct Loaded {
    DatabaseConfig cfg;
    Dag dag;
  };
  std::unique_ptr<Loaded> Load(const fs::path& cfg) {
    auto c = LoadDatabaseConfig(cfg);
    EXPECT_TRUE(c.ok()) << c.status().message();
    auto l = std::make_unique<Loaded>();
    l->cfg = std::move(c).value();
    auto d = BuildDag(l->cfg, StageRegistry::Global());
    EXPECT_TRUE(d.ok()) << d.status().message();
    if (d.ok()) l->dag = std::move(d).value();
    l->dag.config = &l->cfg;
    return l;
  }
  RunSummary Run(const fs::path& cfg, int jobs = 2, fs::path out = {}, std::vector<std::string> force = {}) {
    auto l = Load(cfg);
    RunOptions o;
    o.output = out.empty() ? root_ / "out" : out;
    o.jobs = jobs;
    o.progress = 0;
    o.quiet = true;
    o.force = force;
    o.log_json = root_ / "events.jsonl";
    auto r = RunDag(l->dag, o);
    EXPECT_TRUE(r.ok()) << r.status().message();
    return r.ok() ? *r : RunSummary{};
  }
  // Runs a command, returns exit status and captured stdout+stderr.
  static std::pair<int, std::string> Sh(const std::string& cmd) { return testing::Sh(cmd); }
  static std::string Bin() { return std::string(CLOSECAP_BIN_DIR) + "/closecap-teststages"; }

  fs::path root_;
};

TEST_F(EngineTest, BuildsNodesAndEdgesForEveryScope) {
  auto l = Load(WriteConfig(kAll));
  const Dag& d = l->dag;
  // 6 ingest + 4 objects + 4 take_obj (takes with objects) + 2 sessions + 1 database.
  ASSERT_EQ(d.nodes.size(), 17u);
  const Node& n = d.nodes[d.by_id.at("t_take_obj@s01/t02")];
  std::vector<std::string> deps;
  for (int i : n.deps) deps.push_back(d.nodes[i].id);
  std::sort(deps.begin(), deps.end());
  EXPECT_EQ(deps, (std::vector<std::string>{"t_ingest@s01/t02", "t_object@s01/obj:cup", "t_object@s01/obj:pen"}));
  EXPECT_EQ(d.nodes[d.by_id.at("t_session_sum@s02")].deps.size(), 3u);
  EXPECT_EQ(d.nodes[d.by_id.at("t_db_index@database")].deps.size(), 2u);
  EXPECT_EQ(d.by_id.count("t_take_obj@s01/t03"), 0u);  // AppliesTo: no objects
  // Topological order puts producers first.
  std::vector<int> pos(d.nodes.size());
  for (size_t i = 0; i < d.topo_order.size(); ++i) pos[d.topo_order[i]] = static_cast<int>(i);
  for (const Node& x : d.nodes)
    for (int dep : x.deps) EXPECT_LT(pos[dep], pos[x.index]) << x.id;
}

TEST_F(EngineTest, PreviousTakeChainsTakesInConfigOrder) {
  auto l = Load(WriteConfig("[t_ingest, t_chain]"));
  const Dag& d = l->dag;
  auto deps_of = [&](const std::string& id) {
    std::vector<std::string> deps;
    for (int i : d.nodes[d.by_id.at(id)].deps) deps.push_back(d.nodes[i].id);
    std::sort(deps.begin(), deps.end());
    return deps;
  };
  EXPECT_EQ(deps_of("t_chain@s01/t01"), (std::vector<std::string>{"t_ingest@s01/t01"}));
  EXPECT_EQ(deps_of("t_chain@s01/t03"), (std::vector<std::string>{"t_chain@s01/t02", "t_ingest@s01/t03"}));
  EXPECT_EQ(deps_of("t_chain@s02/t02"), (std::vector<std::string>{"t_chain@s02/t01", "t_ingest@s02/t02"}));
  RunSummary r = Run(root_ / "db.yaml");
  EXPECT_EQ(r.failed, 0);
  auto text = ReadFile(root_ / "out/database/s02/takes/t03/t_chain/chain.txt");
  ASSERT_TRUE(text.ok()) << text.status().message();
  EXPECT_EQ(*text, "t01,t02,t03");
}

TEST_F(EngineTest, WarningsAreListedOnEveryRunCachedOrNot) {
  WriteRaw("s02", "takes/t02.txt", "s02 take 2 DUBIOUS");
  fs::path cfg = WriteConfig("[t_ingest]");
  const std::string expected = "t_ingest@s02/t02 (stage t_ingest, session s02, take t02): looks DUBIOUS second line";
  RunSummary first = Run(cfg);
  EXPECT_EQ(first.executed, 6);
  ASSERT_EQ(first.warnings, std::vector<std::string>{expected});
  RunSummary again = Run(cfg);
  EXPECT_EQ(again.cached, 6);
  EXPECT_EQ(again.warnings, std::vector<std::string>{expected});
  auto last = ReadFile(root_ / "out/logs/last_run.json");
  ASSERT_TRUE(last.ok());
  EXPECT_EQ(nlohmann::json::parse(*last)["warnings"]["t_ingest@s02/t02"][0], "looks DUBIOUS second line");
  auto manifest = ReadFile(root_ / "out/database/s02/takes/t02/t_ingest/manifest.json");
  ASSERT_TRUE(manifest.ok());
  EXPECT_EQ(nlohmann::json::parse(*manifest)["warnings"].size(), 1u);
  auto [code, out] = Sh(Bin() + " run " + cfg.string() + " --no-progress -q");
  EXPECT_EQ(code, 0) << out;
  EXPECT_NE(out.find("1 warning (look at these):\n  " + expected), std::string::npos) << out;
  EXPECT_NE(out.find("warnings 1"), std::string::npos) << out;
}

TEST_F(EngineTest, DagErrorsAreConfigErrors) {
  auto cfg = LoadDatabaseConfig(WriteConfig("[t_session_sum]"));
  ASSERT_TRUE(cfg.ok());
  auto d = BuildDag(*cfg, StageRegistry::Global());
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("reads t_ingest/data.txt but stage 't_ingest' is not in the pipeline"),
            std::string::npos) << d.status().message();

  cfg = LoadDatabaseConfig(WriteConfig("[t_cycle_a, t_cycle_b]"));
  d = BuildDag(*cfg, StageRegistry::Global());
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("cycle between stages: t_cycle_a, t_cycle_b"), std::string::npos)
      << d.status().message();

  cfg = LoadDatabaseConfig(WriteConfig("[t_ingest, t_nonsense]"));
  d = BuildDag(*cfg, StageRegistry::Global());
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("pipeline[1]: unknown stage 't_nonsense'"), std::string::npos);
}

TEST_F(EngineTest, OptionErrorsNameFileLineAndKeyPath) {
  auto cfg = LoadDatabaseConfig(WriteConfig(kAll, ", options: {t_ingest: {sufix: x}}"));
  ASSERT_TRUE(cfg.ok());
  auto d = BuildDag(*cfg, StageRegistry::Global());
  ASSERT_FALSE(d.ok());
  const std::string& m = d.status().message();
  EXPECT_NE(m.find("db.yaml:11:9:"), std::string::npos) << m;
  EXPECT_NE(m.find("sessions[0].takes[0].options.t_ingest.sufix: unknown option 'sufix'"), std::string::npos) << m;

  cfg = LoadDatabaseConfig(WriteConfig(kAll, ", options: {t_ingest: {sleep_ms: soon}}"));
  d = BuildDag(*cfg, StageRegistry::Global());
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("sleep_ms: expected an integer"), std::string::npos) << d.status().message();

  cfg = LoadDatabaseConfig(WriteConfig(kAll, ", options: {t_ingest: {sleep_ms: -5}}"));
  d = BuildDag(*cfg, StageRegistry::Global());
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("sleep_ms must be >= 0"), std::string::npos) << d.status().message();

  // Defaults files are checked too.
  fs::create_directories(root_ / "stages");
  std::ofstream(root_ / "stages" / "t_ingest.yaml") << "suffix: 3\n";
  cfg = LoadDatabaseConfig(WriteConfig(kAll));
  d = BuildDag(*cfg, StageRegistry::Global());
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("t_ingest.yaml: t_ingest.suffix: expected a string"), std::string::npos)
      << d.status().message();
}

TEST_F(EngineTest, ExecutesInDependencyOrderAndCachesEverything) {
  fs::path cfg = WriteConfig(kAll);
  RunSummary a = Run(cfg);
  EXPECT_EQ(a.executed, 17);
  EXPECT_EQ(a.cached + a.failed + a.skipped, 0);
  // Every node's executed event comes after its producers'.
  auto l = Load(cfg);
  std::map<std::string, int> when;
  std::ifstream ev(root_ / "events.jsonl");
  std::string line;
  int k = 0;
  while (std::getline(ev, line)) {
    auto j = nlohmann::json::parse(line);
    if (j["event"] == "executed") when[j["node"]] = k++;
  }
  ASSERT_EQ(when.size(), 17u);
  for (const Node& n : l->dag.nodes)
    for (int d : n.deps) EXPECT_LT(when[l->dag.nodes[d].id], when[n.id]) << n.id;
  // The database tree refers into the cache.
  fs::path link = root_ / "out" / "database" / "s01" / "takes" / "t01" / "t_ingest";
  ASSERT_TRUE(fs::is_symlink(link));
  EXPECT_EQ(*ReadFile(link / "data.txt"), "S01 TAKE 1");
  EXPECT_TRUE(fs::exists(link / "manifest.json"));
  EXPECT_TRUE(fs::exists(root_ / "out" / "database" / "_database" / "t_db_index" / "index.txt"));
  EXPECT_TRUE(fs::exists(root_ / "out" / "database" / "s02" / "objects" / "pen" / "t_object" / "shape.txt"));

  RunSummary b = Run(cfg);
  EXPECT_EQ(b.executed, 0);
  EXPECT_EQ(b.cached, 17);
}

TEST_F(EngineTest, OneOptionOfOneTakeRerunsOnlyItsDependents) {
  Run(WriteConfig(kAll));
  RunSummary b = Run(WriteConfig(kAll, ", options: {t_ingest: {suffix: '!'}}"));
  // t_ingest@s01/t01, t_take_obj@s01/t01, t_session_sum@s01, t_db_index.
  EXPECT_EQ(b.executed, 4);
  EXPECT_EQ(b.cached, 13);
  // An option change that leaves the output bytes unchanged stops at that node:
  // downstream keys depend on content, not on upstream options.
  RunSummary c = Run(WriteConfig(kAll, ", options: {t_ingest: {suffix: '!', sleep_ms: 1}}"));
  EXPECT_EQ(c.executed, 1);
  EXPECT_EQ(c.cached, 16);
}

TEST_F(EngineTest, ChangedRawFileRerunsWhatReadsIt) {
  fs::path cfg = WriteConfig(kAll);
  Run(cfg);
  // Same size, new content: the stat cache must not hide it (mtime changes).
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  WriteRaw("s02", "objects/pen.txt", "a PEN");
  RunSummary b = Run(cfg);
  // t_object@s02/obj:pen and t_take_obj@s02/t02 only (no session stage reads objects).
  EXPECT_EQ(b.executed, 2);
  EXPECT_EQ(b.cached, 15);

  auto l = Load(cfg);
  WriteRaw("s02", "takes/t03.txt", "changed");
  auto states = PlanDag(l->dag, root_ / "out");
  ASSERT_TRUE(states.ok());
  const NodeState& s = (*states)[l->dag.by_id.at("t_ingest@s02/t03")];
  EXPECT_EQ(s.kind, NodeState::kStale);
  EXPECT_NE(s.reason.find("raw file changed: takes/t03.txt"), std::string::npos) << s.reason;
  EXPECT_EQ((*states)[l->dag.by_id.at("t_session_sum@s02")].kind, NodeState::kBlocked);
  EXPECT_EQ((*states)[l->dag.by_id.at("t_session_sum@s01")].kind, NodeState::kCached);
  // plan kept the new hash, so the next plan or status does not rehash the file.
  auto hashes = ReadFile(root_ / "out" / "state" / "raw_hashes.txt");
  ASSERT_TRUE(hashes.ok());
  auto sha = Sha256File(root_ / "s02" / "takes" / "t03.txt");
  ASSERT_TRUE(sha.ok());
  EXPECT_NE(hashes->find(*sha + " " + (root_ / "s02" / "takes" / "t03.txt").string()), std::string::npos) << *hashes;
}

TEST_F(EngineTest, PlanExplainsOptionChanges) {
  Run(WriteConfig(kAll));
  auto l = Load(WriteConfig(kAll, ", options: {t_ingest: {suffix: '?'}}"));
  auto states = PlanDag(l->dag, root_ / "out");
  ASSERT_TRUE(states.ok());
  const NodeState& s = (*states)[l->dag.by_id.at("t_ingest@s01/t01")];
  EXPECT_EQ(s.kind, NodeState::kStale);
  EXPECT_NE(s.reason.find("options changed: /suffix"), std::string::npos) << s.reason;
  int cached = 0;
  for (const auto& x : *states) cached += x.kind == NodeState::kCached;
  EXPECT_EQ(cached, 13);
}

TEST_F(EngineTest, FailingTakeDoesNotStopIndependentWork) {
  WriteRaw("s01", "takes/t02.txt", "CORRUPT bytes");
  RunSummary a = Run(WriteConfig(kAll));
  EXPECT_EQ(a.failed, 1);
  // t_take_obj@s01/t02, t_session_sum@s01 and t_db_index are skipped.
  EXPECT_EQ(a.skipped, 3);
  EXPECT_EQ(a.executed, 13);
  ASSERT_EQ(a.failures.size(), 1u);
  const std::string& f = a.failures[0];
  EXPECT_NE(f.find("t_ingest@s01/t02"), std::string::npos) << f;
  EXPECT_NE(f.find("session s01, take t02"), std::string::npos) << f;
  EXPECT_NE(f.find("s01/takes/t02.txt: corrupt recording"), std::string::npos) << f;
  // Nothing of the failed node reached the cache or the database tree.
  EXPECT_FALSE(fs::exists(root_ / "out" / "database" / "s01" / "takes" / "t02" / "t_ingest"));
  // A missing raw file fails only its node, naming the file.
  fs::remove(root_ / "s02" / "takes" / "t03.txt");
  RunSummary b = Run(WriteConfig(kAll));
  EXPECT_EQ(b.failed, 2);
  bool named = false;
  for (const auto& x : b.failures) named |= x.find("missing raw file") != std::string::npos && x.find("s02/takes/t03.txt") != std::string::npos;
  EXPECT_TRUE(named);
}

std::map<std::string, std::string> TreeHashes(const fs::path& out) {
  std::map<std::string, std::string> h;
  for (auto it = fs::recursive_directory_iterator(out / "cache"); it != fs::recursive_directory_iterator(); ++it)
    if (it->is_regular_file() && it->path().filename() != "manifest.json" && it->path().filename() != "outputs.sha256")
      h[fs::relative(it->path(), out).string()] = *Sha256File(it->path());
  return h;
}

TEST_F(EngineTest, JobsOneAndTwoGiveIdenticalBytes) {
  fs::path cfg = WriteConfig(kAll);
  Run(cfg, 1, root_ / "out1");
  Run(cfg, 2, root_ / "out2");
  auto a = TreeHashes(root_ / "out1"), b = TreeHashes(root_ / "out2");
  EXPECT_EQ(a.size(), 17u);  // one output per node
  EXPECT_EQ(a, b);
}

TEST_F(EngineTest, ReproduceVerifiesAndDetectsTampering) {
  fs::path cfg = WriteConfig("[t_ingest, t_object, t_take_obj, t_session_sum, t_clock]");
  Run(cfg);
  fs::path m = root_ / "out" / "database" / "s01" / "takes" / "t02" / "t_take_obj" / "manifest.json";
  auto [rc, out] = Sh(Bin() + " reproduce " + m.string());
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("reproduced: all 1 outputs identical"), std::string::npos) << out;

  // A non-deterministic stage is caught.
  fs::path mc = root_ / "out" / "database" / "s01" / "t_clock" / "manifest.json";
  std::tie(rc, out) = Sh(Bin() + " reproduce " + mc.string());
  EXPECT_EQ(rc, 1) << out;
  EXPECT_NE(out.find("NOT reproduced: 1 of 1 outputs differ"), std::string::npos) << out;
  EXPECT_NE(out.find("now.txt"), std::string::npos) << out;

  // A tampered manifest (recorded hash edited) is caught.
  fs::path entry = fs::canonical(m.parent_path());
  std::string text = *ReadFile(entry / "manifest.json");
  auto j = nlohmann::json::parse(text);
  j["outputs"][0]["sha256"] = std::string(64, '0');
  fs::permissions(entry / "manifest.json", fs::perms::owner_write, fs::perm_options::add);
  ASSERT_TRUE(WriteFileAtomic(entry / "manifest.json", j.dump(2)).ok());
  std::tie(rc, out) = Sh(Bin() + " reproduce " + (entry / "manifest.json").string());
  EXPECT_EQ(rc, 1) << out;
  EXPECT_NE(out.find("combined.txt"), std::string::npos) << out;

  // A changed input is refused by name.
  fs::path mi = root_ / "out" / "database" / "s01" / "takes" / "t01" / "t_ingest" / "manifest.json";
  WriteRaw("s01", "takes/t01.txt", "tampered");
  std::tie(rc, out) = Sh(Bin() + " reproduce " + mi.string());
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("s01/takes/t01.txt (content changed)"), std::string::npos) << out;
}

// Writes `j` as the manifest of its (write-protected) cache entry.
void RewriteManifest(const fs::path& entry, const nlohmann::json& j) {
  fs::permissions(entry / "manifest.json", fs::perms::owner_write, fs::perm_options::add);
  ASSERT_TRUE(WriteFileAtomic(entry / "manifest.json", j.dump(2)).ok());
}

TEST_F(EngineTest, ReproduceRefusesMalformedManifestsAndNeverTouchesForeignFolders) {
  Run(WriteConfig("[t_ingest]"));
  fs::path entry = fs::canonical(root_ / "out/database/s01/takes/t01/t_ingest");
  const nlohmann::json good = nlohmann::json::parse(*ReadFile(entry / "manifest.json"));
  fs::create_directories(root_ / "victim");
  std::ofstream(root_ / "victim" / "keep.txt") << "precious";
  fs::create_directories(root_ / "tmp");
  // TMPDIR: the default scratch folder must not outlive the command.
  const std::string cmd = "TMPDIR=" + (root_ / "tmp").string() + " " + Bin() + " reproduce " +
                          (entry / "manifest.json").string();
  auto expect_refused = [&](const nlohmann::json& m, const std::string& why, const std::string& extra = "") {
    RewriteManifest(entry, m);
    auto [rc, out] = Sh(cmd + extra);
    EXPECT_EQ(rc, 2) << why << ": " << out;
    EXPECT_NE(out.find(why), std::string::npos) << out;
    EXPECT_TRUE(fs::exists(root_ / "victim" / "keep.txt")) << why;
    EXPECT_TRUE(fs::is_empty(root_ / "tmp")) << why;
  };
  nlohmann::json m = good;
  m["key"] = (root_ / "victim").string();
  expect_refused(m, "field 'key': expected a SHA-256", " --scratch " + root_.string());
  m["key"] = "../victim";
  expect_refused(m, "field 'key': expected a SHA-256", " --scratch " + (root_ / "tmp").string());
  m = good;
  m.erase("seed");
  expect_refused(m, "missing field 'seed'");
  m = good;
  m["version"] = "1";
  expect_refused(m, "field 'version': expected an integer");
  m = good;
  m["outputs"][0]["file"] = "../../../victim/keep.txt";
  expect_refused(m, "field 'outputs[0].file': expected a relative path");
  m = good;
  m["inputs"][0]["path"] = (root_ / "victim" / "keep.txt").string();  // raw paths come from the config
  RewriteManifest(entry, m);
  auto [rc, out] = Sh(cmd);
  EXPECT_EQ(rc, 0) << out;

  // An existing scratch entry is refused, not emptied; a fresh one is kept for inspection.
  RewriteManifest(entry, good);
  fs::create_directories(root_ / "scratch" / good["key"].get<std::string>());
  std::ofstream(root_ / "scratch" / good["key"].get<std::string>() / "mine.txt") << "mine";
  std::tie(rc, out) = Sh(cmd + " --scratch " + (root_ / "scratch").string());
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("it exists"), std::string::npos) << out;
  EXPECT_TRUE(fs::exists(root_ / "scratch" / good["key"].get<std::string>() / "mine.txt"));
  std::tie(rc, out) = Sh(cmd + " --scratch " + (root_ / "scratch2").string());
  EXPECT_EQ(rc, 0) << out;
  EXPECT_TRUE(fs::exists(root_ / "scratch2" / good["key"].get<std::string>() / "data.txt"));
  EXPECT_TRUE(fs::is_empty(root_ / "tmp"));
}

TEST_F(EngineTest, VerifyAndReproduceCheckStoredOutputsAndTheKey) {
  fs::path cfg = WriteConfig(kAll);
  Run(cfg);
  auto [rc, out] = Sh(Bin() + " verify " + (root_ / "out").string());
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("verify: 17 entries, 17 files hashed: OK"), std::string::npos) << out;

  // One changed byte in a stored output (same size).
  fs::path entry = fs::canonical(root_ / "out/database/s01/takes/t02/t_ingest");
  const std::string key = entry.filename().string();
  fs::permissions(entry / "data.txt", fs::perms::owner_write, fs::perm_options::add);
  std::ofstream(entry / "data.txt") << "S01 TAKE 9";
  std::tie(rc, out) = Sh(Bin() + " verify " + (root_ / "out").string());
  EXPECT_EQ(rc, 1) << out;
  EXPECT_NE(out.find("cache/" + key + " (t_ingest@s01/t02): data.txt: content differs from its recorded SHA-256"),
            std::string::npos) << out;
  std::tie(rc, out) = Sh(Bin() + " reproduce " + (entry / "manifest.json").string());
  EXPECT_EQ(rc, 1) << out;
  EXPECT_NE(out.find("stored data.txt: content differs"), std::string::npos) << out;
  // A plain run only makes the cheap check (the entry stays cached); --verify
  // hashes cached outputs and recomputes the damaged entry.
  std::tie(rc, out) = Sh(Bin() + " run " + cfg.string() + " -q");
  EXPECT_NE(out.find("summary: executed 0, cached 17"), std::string::npos) << out;
  std::tie(rc, out) = Sh(Bin() + " run " + cfg.string() + " -q --verify");
  EXPECT_NE(out.find("summary: executed 1, cached 16"), std::string::npos) << out;
  EXPECT_EQ(*ReadFile(entry / "data.txt"), "S01 TAKE 2");

  // An edited manifest no longer matches its key.
  const nlohmann::json good = nlohmann::json::parse(*ReadFile(entry / "manifest.json"));
  nlohmann::json m = good;
  m["key_parts"]["options"]["suffix"] = "!";
  m["options"]["suffix"] = "!";
  RewriteManifest(entry, m);
  std::tie(rc, out) = Sh(Bin() + " reproduce " + (entry / "manifest.json").string());
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("is not the SHA-256 of key_parts"), std::string::npos) << out;
  std::tie(rc, out) = Sh(Bin() + " verify " + (root_ / "out").string());
  EXPECT_EQ(rc, 1) << out;
  EXPECT_NE(out.find("is not the SHA-256 of key_parts"), std::string::npos) << out;
  m = good;
  m["seed"] = good["seed"].get<uint64_t>() + 1;
  RewriteManifest(entry, m);
  std::tie(rc, out) = Sh(Bin() + " reproduce " + (entry / "manifest.json").string());
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("seed is not the one derived from the key"), std::string::npos) << out;
  RewriteManifest(entry, good);

  // An emptied outputs.sha256 or a deleted output: run recomputes the entry
  // (cheap check), plan says why, and the consumers still run.
  fs::permissions(entry / "outputs.sha256", fs::perms::owner_write, fs::perm_options::add);
  ASSERT_TRUE(WriteFileAtomic(entry / "outputs.sha256", "").ok());
  auto l = Load(cfg);
  auto states = PlanDag(l->dag, root_ / "out");
  ASSERT_TRUE(states.ok());
  const NodeState& s = (*states)[l->dag.by_id.at("t_ingest@s01/t02")];
  EXPECT_EQ(s.kind, NodeState::kStale);
  EXPECT_NE(s.reason.find("damaged, will be recomputed"), std::string::npos) << s.reason;
  RunSummary r = Run(cfg);
  EXPECT_EQ(r.failed, 0);
  EXPECT_EQ(r.executed, 1);
  EXPECT_EQ(r.cached, 16);
  fs::path again = fs::canonical(root_ / "out/database/s01/takes/t02/t_ingest");
  fs::permissions(again / "data.txt", fs::perms::owner_write, fs::perm_options::add);
  fs::remove(again / "data.txt");
  r = Run(cfg);
  EXPECT_EQ(r.failed, 0);
  EXPECT_EQ(r.executed, 1);
  std::tie(rc, out) = Sh(Bin() + " verify " + (root_ / "out").string());
  EXPECT_EQ(rc, 0) << out;
}

TEST_F(EngineTest, CheckRefusesLabelsThatAreNotRecordingsOfTheSession) {
  // A real session folder lists its recordings in session.yaml.
  const fs::path s01 = fs::path(CLOSECAP_SOURCE_DIR) / "sample_sessions" / "s01";
  std::string y = "database: test\noutput: out\npipeline: [t_ingest]\nsessions:\n  - id: s01\n    path: " +
                  s01.string() + "\n    world_scan: no_such_scan\n    objects:\n      - {id: pole, scan: fieldcal_r0c0}\n" +
                  "    takes:\n      - {id: t01, recording: fieldcal_r0c1}\n      - {id: t02, recording: missing_take}\n";
  std::ofstream(root_ / "labels.yaml") << y;
  for (const char* cmd : {" check ", " plan ", " run "}) {
    auto [rc, out] = Sh(Bin() + cmd + (root_ / "labels.yaml").string());
    EXPECT_EQ(rc, 2) << cmd << out;
    EXPECT_NE(out.find("labels.yaml:7:17: sessions[0].world_scan: 'no_such_scan' is not a recording of session s01"),
              std::string::npos) << out;
    EXPECT_NE(out.find("sessions[0].takes[1].recording: 'missing_take' is not a recording of session s01"),
              std::string::npos) << out;
    EXPECT_EQ(out.find("fieldcal_r0c"), std::string::npos) << out;
  }
  EXPECT_FALSE(fs::exists(root_ / "out"));
}

TEST_F(EngineTest, MarkerLayoutDictionaryFileIsInTheKeys) {
  // world_alignment, scan_fusion and template_alignment read the layout's
  // dictionary_file: changing it must make every node of the session stale.
  std::ofstream(root_ / "layout.yaml") << "dictionary_file: dict.yml\nmarker_size: 0.1\nmarkers: []\n";
  std::ofstream(root_ / "dict.yml") << "nmarkers: 1\nmarkersize: 4\nmarker_0: \"1010101010101010\"\n";
  std::string y = *ReadFile(WriteConfig("[t_ingest, t_session_sum]"));
  y.replace(y.find("    path: s01\n"), 14, "    path: s01\n    marker_layout: layout.yaml\n");
  std::ofstream(root_ / "db.yaml") << y;
  const fs::path cfg = root_ / "db.yaml";
  Run(cfg);
  auto [rc, out] = Sh(Bin() + " plan " + cfg.string());
  EXPECT_NE(out.find("plan: 8 nodes: 8 cached, 0 stale"), std::string::npos) << out;
  std::ofstream(root_ / "dict.yml") << "nmarkers: 1\nmarkersize: 4\nmarker_0: \"0101010101010101\"\n";
  std::tie(rc, out) = Sh(Bin() + " plan " + cfg.string());
  EXPECT_EQ(rc, 0) << out;
  // s01's 3 takes and its session node; s02 has no layout.
  EXPECT_NE(out.find("plan: 8 nodes: 4 cached, 3 stale, 1 pending"), std::string::npos) << out;
  EXPECT_NE(out.find("stale  t_ingest@s01/t01  (config changed: /marker_layout_dictionary/sha256)"), std::string::npos)
      << out;
}

TEST_F(EngineTest, RawFilesAreRehashedWhenCtimeChangesAndOnForce) {
  fs::path cfg = WriteConfig("[t_ingest, t_session_sum]");
  Run(cfg);
  // Same size, same inode, mtime restored: only ctime tells the file changed.
  const fs::path raw = root_ / "s01" / "takes" / "t01.txt";
  struct stat before;
  ASSERT_EQ(::stat(raw.c_str(), &before), 0);
  {
    std::fstream f(raw, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(0);
    f << "S";  // "s01 take 1" -> "S01 take 1"
  }
  const timespec times[2] = {before.st_atim, before.st_mtim};
  ASSERT_EQ(::utimensat(AT_FDCWD, raw.c_str(), times, 0), 0);
  struct stat after;
  ASSERT_EQ(::stat(raw.c_str(), &after), 0);
  ASSERT_EQ(after.st_ino, before.st_ino);
  ASSERT_EQ(after.st_size, before.st_size);
  auto l = Load(cfg);
  auto states = PlanDag(l->dag, root_ / "out");
  ASSERT_TRUE(states.ok());
  const NodeState& s = (*states)[l->dag.by_id.at("t_ingest@s01/t01")];
  EXPECT_EQ(s.kind, NodeState::kStale);
  EXPECT_NE(s.reason.find("raw file changed: takes/t01.txt"), std::string::npos) << s.reason;
  RunSummary r = Run(cfg);
  // t_ingest@s01/t01 only: it upper-cases, so its output and everything downstream is unchanged.
  EXPECT_EQ(r.executed, 1);
  EXPECT_EQ(r.cached, 7);

  // A lying stat cache (here: a wrong hash with matching stat fields) is what
  // --force corrects: the forced node hashes its raw files again.
  const std::string sha = *Sha256File(raw);
  const fs::path state = root_ / "out" / "state" / "raw_hashes.txt";
  std::string text = *ReadFile(state);
  ASSERT_NE(text.find(sha + " " + raw.string()), std::string::npos) << text;
  text.replace(text.find(sha + " " + raw.string()), 64, std::string(64, 'f'));
  ASSERT_TRUE(WriteFileAtomic(state, text).ok());
  r = Run(cfg, 2, {}, {"t_ingest@s01/t01"});
  EXPECT_EQ(r.failed, 0);
  EXPECT_NE(ReadFile(state)->find(sha + " " + raw.string()), std::string::npos);
  auto m = nlohmann::json::parse(*ReadFile(root_ / "out/database/s01/takes/t01/t_ingest/manifest.json"));
  EXPECT_EQ(m["inputs"][0]["sha256"], sha);
}

TEST_F(EngineTest, OneKeyNeverHoldsTwoDifferentOutputs) {
  fs::path cfg = WriteConfig("[t_ingest, t_clock]");
  Run(cfg);
  fs::path entry = fs::canonical(root_ / "out/database/s01/t_clock");
  const std::string before = *ReadFile(entry / "now.txt");
  RunSummary r = Run(cfg, 2, {}, {"t_clock@s01"});
  EXPECT_EQ(r.failed, 1);
  ASSERT_EQ(r.failures.size(), 1u);
  EXPECT_NE(r.failures[0].find("not deterministic: the rerun wrote other bytes than cache entry " +
                               entry.filename().string() + " holds for the same key (now.txt); the entry is kept"),
            std::string::npos) << r.failures[0];
  EXPECT_EQ(*ReadFile(entry / "now.txt"), before);
  // A deterministic forced node replaces its entry with the same bytes.
  r = Run(cfg, 2, {}, {"t_ingest@*"});
  EXPECT_EQ(r.failed, 0);
  EXPECT_EQ(r.executed, 6);
}

TEST_F(EngineTest, KillNineMidRunLeavesNoPartialArtifactAndResumes) {
  // 12 slow take nodes on one thread: the kill lands mid-run.
  fs::path cfg = WriteConfig("[t_ingest, t_session_sum]", "", "db.yaml", 150);
  pid_t pid = ::fork();
  if (pid == 0) {
    int fd = ::open("/dev/null", O_WRONLY);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execl(Bin().c_str(), Bin().c_str(), "run", cfg.c_str(), "--jobs", "1", "--no-progress", nullptr);
    ::_exit(127);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  int st = 0;
  ::waitpid(pid, &st, 0);
  ASSERT_TRUE(WIFSIGNALED(st));
  // Every cache entry is complete: its manifest lists exactly its files, with matching hashes.
  int complete = 0;
  for (auto& e : fs::directory_iterator(root_ / "out" / "cache")) {
    if (e.path().filename() == ".tmp") continue;
    ASSERT_TRUE(fs::exists(e.path() / "manifest.json")) << e.path();
    auto j = nlohmann::json::parse(*ReadFile(e.path() / "manifest.json"));
    for (const auto& o : j["outputs"])
      EXPECT_EQ(*Sha256File(e.path() / o["file"].get<std::string>()), o["sha256"].get<std::string>());
    ++complete;
  }
  EXPECT_GT(complete, 0);
  EXPECT_LT(complete, 8);
  auto [rc, out] = Sh(Bin() + " run " + cfg.string() + " --no-progress");
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("summary: executed " + std::to_string(8 - complete) + ", cached " + std::to_string(complete) +
                     ", failed 0, skipped 0"),
            std::string::npos)
      << out;
  EXPECT_TRUE(fs::is_empty(root_ / "out" / "cache" / ".tmp"));
}

TEST_F(EngineTest, CtrlCStopsCleanlyWithStatus130) {
  fs::path cfg = WriteConfig("[t_ingest, t_session_sum]", "", "db.yaml", 200);
  pid_t pid = ::fork();
  if (pid == 0) {
    int fd = ::open((root_ / "child.log").c_str(), O_WRONLY | O_CREAT, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execl(Bin().c_str(), Bin().c_str(), "run", cfg.c_str(), "--jobs", "1", "--no-progress", nullptr);
    ::_exit(127);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  ::kill(pid, SIGINT);
  int st = 0;
  ::waitpid(pid, &st, 0);
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 130) << *ReadFile(root_ / "child.log");
  std::string log = *ReadFile(root_ / "child.log");
  EXPECT_NE(log.find("summary: executed"), std::string::npos) << log;
  EXPECT_TRUE(fs::is_empty(root_ / "out" / "cache" / ".tmp"));
  auto [rc, out] = Sh(Bin() + " run " + cfg.string() + " --no-progress");
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("failed 0, skipped 0"), std::string::npos) << out;
}

// A node that does not check for cancellation (sleeps 20 s ignoring Ctrl-C): the first Ctrl-C waits for it, the
// second ends the run at once with 130 (it used to wait for the node: 34 s with Poisson); the next run cleans the
// temporary folder, re-runs the unfinished node, and every entry verifies.
TEST_F(EngineTest, SecondCtrlCEndsTheRunAtOnceAndTheCacheStaysConsistent) {
  fs::path cfg = WriteConfig("[t_ingest]", ", options: {t_ingest: {sleep_ms: 20000, ignore_cancel: true}}");
  pid_t pid = ::fork();
  if (pid == 0) {
    int fd = ::open((root_ / "child.log").c_str(), O_WRONLY | O_CREAT, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execl(Bin().c_str(), Bin().c_str(), "run", cfg.c_str(), "--jobs", "1", "--no-progress", nullptr);
    ::_exit(127);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  ::kill(pid, SIGINT);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto t0 = std::chrono::steady_clock::now();
  ::kill(pid, SIGINT);
  int st = 0;
  ::waitpid(pid, &st, 0);
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 130) << *ReadFile(root_ / "child.log");
  EXPECT_LT(waited, 5.0) << "the second Ctrl-C waited for the node";  // the node had ~19 s left
  EXPECT_NE(ReadFile(root_ / "child.log")->find("second interrupt"), std::string::npos) << *ReadFile(root_ / "child.log");
  // Resume with a short sleep: the unfinished nodes run, nothing is corrupt.
  fs::path cfg2 = WriteConfig("[t_ingest]", "", "db.yaml", 1);
  auto [rc, out] = Sh(Bin() + " run " + cfg2.string() + " --no-progress");
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("failed 0, skipped 0"), std::string::npos) << out;
  EXPECT_TRUE(fs::is_empty(root_ / "out" / "cache" / ".tmp"));
  std::tie(rc, out) = Sh(Bin() + " verify " + (root_ / "out").string());
  EXPECT_EQ(rc, 0) << out;
}

// Keys hold each stage's Version(), not the build (docs/engine.md, "Trust model"): plan names the cached entries
// another build made, so an upgrade that changed shared code is visible (it was silent).
TEST_F(EngineTest, PlanNamesEntriesMadeByAnotherBuild) {
  fs::path cfg = WriteConfig("[t_ingest]");
  auto [rc, out] = Sh(Bin() + " run " + cfg.string() + " -q");
  ASSERT_EQ(rc, 0) << out;
  std::tie(rc, out) = Sh(Bin() + " plan " + cfg.string());
  EXPECT_EQ(out.find("another build"), std::string::npos) << out;
  // Pretend one entry was made by an older closecap.
  fs::path manifest;
  for (const auto& e : fs::directory_iterator(root_ / "out" / "cache"))
    if (fs::exists(e.path() / "manifest.json")) manifest = e.path() / "manifest.json";
  ASSERT_FALSE(manifest.empty());
  auto m = nlohmann::json::parse(*ReadFile(manifest));
  m["tool_version"] = "0.0.1-old";
  fs::permissions(manifest, fs::perms::owner_write, fs::perm_options::add);
  std::ofstream(manifest) << m.dump(2);
  std::tie(rc, out) = Sh(Bin() + " plan " + cfg.string());
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("made by another build: closecap 0.0.1-old"), std::string::npos) << out;
  EXPECT_NE(out.find("plan: 1 cached entries were made by another build"), std::string::npos) << out;
  EXPECT_NE(out.find("6 cached, 0 stale"), std::string::npos) << out;  // still cached: reported, not recomputed
}

TEST_F(EngineTest, CliSummaryOnlyForceAndExitStatus) {
  fs::path cfg = WriteConfig(kAll);
  auto [rc, out] = Sh(Bin() + " run " + cfg.string() + " --only 't_take_obj@s01/*' --no-progress");
  EXPECT_EQ(rc, 0) << out;
  // 2 take_obj + their 2 ingest + 2 objects.
  EXPECT_NE(out.find("summary: executed 6, cached 0, failed 0, skipped 0"), std::string::npos) << out;
  EXPECT_NE(out.find("outputs: "), std::string::npos);
  EXPECT_NE(out.find("logs: "), std::string::npos);
  // Forced objects re-execute; their unchanged bytes leave the 2 take_obj nodes cached.
  std::tie(rc, out) = Sh(Bin() + " run " + cfg.string() + " --force 't_object@*' -q");
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("summary: executed 13, cached 4, failed 0, skipped 0"), std::string::npos) << out;
  std::tie(rc, out) = Sh(Bin() + " check " + cfg.string());
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("2 sessions, 4 objects, 6 takes, 17 nodes; OK"), std::string::npos) << out;
  std::tie(rc, out) = Sh(Bin() + " plan " + cfg.string());
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("plan: 17 nodes: 17 cached, 0 stale"), std::string::npos) << out;
  std::tie(rc, out) = Sh(Bin() + " status " + cfg.string());
  EXPECT_NE(out.find("t_take_obj"), std::string::npos) << out;

  WriteRaw("s01", "takes/t03.txt", "CORRUPT");
  std::tie(rc, out) = Sh(Bin() + " run " + cfg.string() + " -q");
  EXPECT_EQ(rc, 1) << out;
  EXPECT_NE(out.find("failed 1, skipped 2"), std::string::npos) << out;
  std::tie(rc, out) = Sh(Bin() + " status " + cfg.string());
  EXPECT_NE(out.find("failed t_ingest@s01/t03"), std::string::npos) << out;

  std::ofstream(root_ / "bad.yaml") << "database: x\nsessions:\n  - id: s01\n    pth: s01\n";
  std::tie(rc, out) = Sh(Bin() + " check " + (root_ / "bad.yaml").string());
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("bad.yaml:4:5: sessions[0].pth: unknown key 'pth'"), std::string::npos) << out;
}

TEST_F(EngineTest, ProgressBarShowsDoneTotalRunningAndEta) {
  fs::path cfg = WriteConfig("[t_ingest, t_session_sum]", "", "db.yaml", 150);
  auto [rc, out] = Sh(Bin() + " run " + cfg.string() + " --jobs 1 --progress");
  EXPECT_EQ(rc, 0) << out;
  // The bar redraws in place (carriage return) with done/total, running nodes, elapsed and ETA.
  EXPECT_NE(out.find("] 8/8"), std::string::npos) << out;
  EXPECT_NE(out.find("running 1: t_ingest@"), std::string::npos) << out;
  EXPECT_NE(out.find("ETA 00:0"), std::string::npos) << out;
  EXPECT_NE(out.find("\r"), std::string::npos);
  EXPECT_NE(out.find("summary: executed 8, cached 0, failed 0, skipped 0"), std::string::npos) << out;
}

TEST_F(EngineTest, CleanDropsOnlyUnreferencedEntries) {
  Run(WriteConfig(kAll));
  fs::path cfg2 = WriteConfig(kAll, ", options: {t_ingest: {suffix: '#'}}");
  Run(cfg2);
  auto l = Load(cfg2);
  auto s = CleanCache(l->dag, root_ / "out", false);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->removed, 4);  // the superseded entries of the 4 rerun nodes
  EXPECT_EQ(s->kept, 17);
  RunSummary r = Run(cfg2);
  EXPECT_EQ(r.cached, 17);
}

TEST_F(EngineTest, CleanTakesTheRunLock) {
  fs::path cfg = WriteConfig(kAll);
  Run(cfg);
  Run(WriteConfig(kAll, ", options: {t_ingest: {suffix: '#'}}"));
  size_t entries = 0;
  for (auto& e : fs::directory_iterator(root_ / "out" / "cache")) entries += e.path().filename() != ".tmp";
  // A run in progress (here: its lock) stops clean before it reads anything.
  int fd = ::open((root_ / "out" / ".lock").c_str(), O_RDWR);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX), 0);
  auto l = Load(cfg);
  auto s = CleanCache(l->dag, root_ / "out", false);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("is in use by another closecap run"), std::string::npos) << s.status().message();
  auto [rc, out] = Sh(Bin() + " clean " + cfg.string());
  EXPECT_EQ(rc, 2) << out;
  size_t after = 0;
  for (auto& e : fs::directory_iterator(root_ / "out" / "cache")) after += e.path().filename() != ".tmp";
  EXPECT_EQ(after, entries);
  ::close(fd);
  std::tie(rc, out) = Sh(Bin() + " clean " + cfg.string());
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("clean: removed 4 entries"), std::string::npos) << out;
}

}  // namespace
}  // namespace closecap
