// `closecap publish` on a small fake database (fake_database.h): the release's
// layout and catalogue, `sha256sum -c SHA256SUMS`, byte-identical releases from
// the same database, re-publishing after one take changed (only that take's
// files and the catalogue files are rewritten; the other files keep their
// inodes), stale files removed, and the errors (no export, a non-release
// folder). Also the ES-module bundler's refusal of forms it does not handle. Always --no-previews (the
// rendered thumbnails and videos are checked by publish_site_test, e2e).
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <nlohmann/json.hpp>

#include <regex>
#include <set>
#include <sstream>

#include "pipeline/fs.h"
#include "stages/publish/js_bundle.h"
#include "tests/common/child_process.h"
#include "tests/publish/fake_database.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;
using testing::Child;
using testing::FakeDatabase;
using testing::Spawn;
using testing::WaitFor;

const std::string kBin = std::string(CLOSECAP_BIN_DIR) + "/closecap";

struct PublishRun {
  int exit = -1;
  std::string out, err;
};

PublishRun Publish(const fs::path& work, const std::vector<std::string>& extra) {
  // Without previews (Chromium + ffmpeg rendering): an integration test of the release itself; the
  // previews are publish_site_test's (e2e).
  std::vector<std::string> args = {kBin, "publish", "--no-previews"};
  args.insert(args.end(), extra.begin(), extra.end());
  static int n = 0;
  Child c = Spawn(args, work / ("publish_" + std::to_string(n++)));
  EXPECT_TRUE(WaitFor(&c, 300)) << "closecap publish hung";
  return {c.ExitCode(), c.Stdout(), c.Stderr()};
}

// rel path -> bytes of every file under dir.
std::map<std::string, std::string> Tree(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out[fs::relative(e.path(), dir).string()] = *ReadFile(e.path());
  return out;
}

std::map<std::string, ino_t> Inodes(const fs::path& dir) {
  std::map<std::string, ino_t> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    struct stat st;
    if (e.is_regular_file() && ::stat(e.path().c_str(), &st) == 0) out[fs::relative(e.path(), dir).string()] = st.st_ino;
  }
  return out;
}

// "files written W, unchanged U, removed R" of the summary line.
std::array<int, 3> Counts(const std::string& out) {
  std::smatch m;
  std::regex re("files written ([0-9]+), unchanged ([0-9]+), removed ([0-9]+)");
  if (!std::regex_search(out, m, re)) return {-1, -1, -1};
  return {std::stoi(m[1]), std::stoi(m[2]), std::stoi(m[3])};
}

class PublishTest : public ::testing::Test {
 protected:
  void SetUp() override {
    work_ = fs::temp_directory_path() / ("cc_publish_" + std::to_string(::getpid()) + "_" +
                                         ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(work_);
    fs::create_directories(work_);
    db_ = std::make_unique<FakeDatabase>(work_ / "db");
    db_->Build();
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(work_);
  }
  fs::path work_;
  std::unique_ptr<FakeDatabase> db_;
};

TEST_F(PublishTest, WritesTheReleaseAndSha256sumAcceptsIt) {
  const fs::path rel = work_ / "release";
  PublishRun r = Publish(work_, {db_->config().string(), "--to", rel.string()});
  ASSERT_EQ(r.exit, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("publish: 3 takes, 3 objects"), std::string::npos) << r.out;
  for (const char* f : {"index.html", "database.json", "README", "LICENSE", "CITATION.cff", "SHA256SUMS",
                        "site/style.css", "site/index.js", "site/take.js", "vendor/three/three.bundle.js",
                        "vendor/three/LICENSE", "objects/s01/bottle/mesh.ply", "objects/s02/pen/mesh.ply",
                        "sessions/s01/qa/field_calibration/qa.svg"})
    EXPECT_TRUE(fs::exists(rel / f)) << f;
  for (const char* t : {"takes/s01/t01/", "takes/s01/t02/", "takes/s02/t01/"})
    for (const char* f : {"take.glb", "take.fbx", "motion.bvh", "joints.csv", "objects.csv", "take.json", "take.html",
                          "take.glb.js", "qa/skeleton_ik/qa.svg", "qa/skeleton_ik/qa.json", "qa/object_motion/qa.json",
                          "qa/export/report.json"})
      EXPECT_TRUE(fs::exists(rel / (std::string(t) + f))) << t << f;
  // take.json: figures, warnings, the keys of every node the take came from (transitively: the meshes and
  // the session's field calibration too).
  auto take = nlohmann::json::parse(*ReadFile(rel / "takes/s01/t02/take.json"));
  EXPECT_EQ(take["frames"], 300);
  EXPECT_EQ(take["rate_hz"], 240.0);
  EXPECT_EQ(take["qa_status"], "warnings");
  EXPECT_EQ(take["warnings"].size(), 1u);
  EXPECT_EQ(take["qa"]["skeleton_ik"]["max_position_residual_mm"], 1.75);
  EXPECT_EQ(take["qa"]["object_motion"]["objects"]["bottle"]["fitness"], 0.97);
  std::set<std::string> nodes;
  for (const auto& n : take["nodes"]) {
    nodes.insert(n["node"].get<std::string>());
    EXPECT_EQ(n["key"].get<std::string>().size(), 64u);
  }
  EXPECT_EQ(nodes, (std::set<std::string>{"export@s01/t02", "field_calibration@s01", "object_motion@s01/t02",
                                          "poisson_mesh@s01/obj:bottle", "poisson_mesh@s01/obj:cup",
                                          "skeleton_ik@s01/t02"}));
  auto cat = nlohmann::json::parse(*ReadFile(rel / "database.json"));
  EXPECT_EQ(cat["sessions"].size(), 2u);
  EXPECT_EQ(cat["sessions"][0]["takes"][1]["page"], "takes/s01/t02/take.html");
  EXPECT_NE(ReadFile(rel / "CITATION.cff")->find("cff-version: 1.2.0"), std::string::npos);
  EXPECT_NE(ReadFile(rel / "LICENSE")->find("CC BY 4.0"), std::string::npos);
  // The take page embeds its glb for file:// (base64 of the same bytes).
  EXPECT_GT(fs::file_size(rel / "takes/s01/t01/take.glb.js"), fs::file_size(rel / "takes/s01/t01/take.glb"));

  const std::string cmd = "cd '" + rel.string() + "' && sha256sum -c --strict --quiet SHA256SUMS > '" +
                          (work_ / "sha.log").string() + "' 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << *ReadFile(work_ / "sha.log");
  // Every file of the release is listed (but SHA256SUMS itself).
  const auto tree = Tree(rel);
  std::string sums = *ReadFile(rel / "SHA256SUMS");
  size_t lines = std::count(sums.begin(), sums.end(), '\n');
  EXPECT_EQ(lines, tree.size() - 1);
}

TEST_F(PublishTest, SameDatabaseGivesTheSameBytes) {
  ASSERT_EQ(Publish(work_, {db_->config().string(), "--to", (work_ / "a").string()}).exit, 0);
  ASSERT_EQ(Publish(work_, {db_->config().string(), "--to", (work_ / "b").string(), "--output",
                            db_->output().string()}).exit, 0);
  EXPECT_TRUE(Tree(work_ / "a") == Tree(work_ / "b"));
}

TEST_F(PublishTest, RepublishRewritesOnlyTheChangedTakeAndTheCatalogue) {
  const fs::path rel = work_ / "release";
  PublishRun first = Publish(work_, {db_->config().string(), "--to", rel.string()});
  ASSERT_EQ(first.exit, 0) << first.err;
  const auto total = Counts(first.out);
  EXPECT_EQ(total[1], 0);
  const int files = total[0];

  PublishRun again = Publish(work_, {db_->config().string(), "--to", rel.string()});
  ASSERT_EQ(again.exit, 0) << again.err;
  EXPECT_EQ(Counts(again.out), (std::array<int, 3>{0, files, 0})) << again.out;

  const auto before = Inodes(rel);
  db_->Build(1);  // take s01/t01 re-processed: new IK result, a warning
  PublishRun changed = Publish(work_, {db_->config().string(), "--to", rel.string(), "--list"});
  ASSERT_EQ(changed.exit, 0) << changed.err;
  std::set<std::string> written;  // --list: "written <file>" lines
  std::istringstream lines(changed.out);
  for (std::string line; std::getline(lines, line);)
    if (line.rfind("written ", 0) == 0) written.insert(line.substr(8));
  const std::set<std::string> expected = {"takes/s01/t01/joints.csv", "takes/s01/t01/qa/skeleton_ik/qa.json",
                                          "takes/s01/t01/take.json",  "takes/s01/t01/take.html",
                                          "database.json",            "index.html",
                                          "SHA256SUMS"};
  EXPECT_EQ(written, expected) << changed.out;
  EXPECT_EQ(Counts(changed.out), (std::array<int, 3>{7, files - 7, 0})) << changed.out;
  const auto after = Inodes(rel);
  for (const auto& [f, ino] : before)
    if (!expected.count(f)) {
      EXPECT_EQ(after.at(f), ino) << f << " was rewritten";
    }
  auto take = nlohmann::json::parse(*ReadFile(rel / "takes/s01/t01/take.json"));
  EXPECT_EQ(take["qa_status"], "warnings");
  EXPECT_EQ(take["qa"]["skeleton_ik"]["max_position_residual_mm"], 3.5);
  const std::string cmd = "cd '" + rel.string() + "' && sha256sum -c --strict --quiet SHA256SUMS";
  EXPECT_EQ(std::system(cmd.c_str()), 0);
}

TEST_F(PublishTest, RemovesFilesTheReleaseNoLongerHas) {
  const fs::path rel = work_ / "release";
  ASSERT_EQ(Publish(work_, {db_->config().string(), "--to", rel.string()}).exit, 0);
  ASSERT_TRUE(WriteFileAtomic(rel / "notes.txt", "mine\n").ok());  // not the release's: kept
  // Drop take s02/t01 from the config.
  std::string cfg = *ReadFile(db_->config());
  cfg = cfg.substr(0, cfg.find("  - id: s02")) +
        "  - id: s02\n    path: raw/s02\n    objects:\n      - {id: pen, scan: scan_pen, station: 13}\n";
  ASSERT_TRUE(WriteFileAtomic(db_->config(), cfg).ok());
  PublishRun r = Publish(work_, {db_->config().string(), "--to", rel.string()});
  ASSERT_EQ(r.exit, 0) << r.err;
  EXPECT_EQ(Counts(r.out)[2], 12) << r.out;  // the take's 12 files
  EXPECT_FALSE(fs::exists(rel / "takes/s02"));
  EXPECT_TRUE(fs::exists(rel / "objects/s02/pen/mesh.ply"));
  EXPECT_TRUE(fs::exists(rel / "notes.txt"));
}

TEST_F(PublishTest, MissingExportFailsUnlessPartial) {
  fs::remove(db_->output() / "database/s01/takes/t02/export");
  const fs::path rel = work_ / "release";
  PublishRun r = Publish(work_, {db_->config().string(), "--to", rel.string()});
  EXPECT_EQ(r.exit, 1);
  EXPECT_NE(r.err.find("session s01, take t02: no export"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(rel));
  r = Publish(work_, {db_->config().string(), "--to", rel.string(), "--allow-partial"});
  ASSERT_EQ(r.exit, 0) << r.err;
  EXPECT_NE(r.out.find("2 takes, 3 objects, 1 takes missing"), std::string::npos) << r.out;
  auto cat = nlohmann::json::parse(*ReadFile(rel / "database.json"));
  EXPECT_EQ(cat["missing_takes"][0]["take"], "t02");
}

TEST_F(PublishTest, RefusesAFolderThatIsNotARelease) {
  fs::create_directories(work_ / "other");
  ASSERT_TRUE(WriteFileAtomic(work_ / "other" / "thesis.tex", "x").ok());
  PublishRun r = Publish(work_, {db_->config().string(), "--to", (work_ / "other").string()});
  EXPECT_EQ(r.exit, 2);
  EXPECT_NE(r.err.find("holds no release"), std::string::npos) << r.err;
}

TEST_F(PublishTest, ReleaseMetadataFromTheSidecarFile) {
  ASSERT_TRUE(WriteFileAtomic(work_ / "db" / "db.release.yaml",
                              "title: Tiny hands\nversion: 1.0.0\ndoi: 10.1234/tiny\nlicense: CC0-1.0\n"
                              "authors:\n  - {given_names: Ada, family_names: Lovelace, affiliation: Analytical}\n")
                  .ok());
  const fs::path rel = work_ / "release";
  PublishRun r = Publish(work_, {db_->config().string(), "--to", rel.string()});
  ASSERT_EQ(r.exit, 0) << r.err;
  const std::string cff = *ReadFile(rel / "CITATION.cff");
  EXPECT_NE(cff.find("title: \"Tiny hands\""), std::string::npos) << cff;
  EXPECT_NE(cff.find("family-names: \"Lovelace\""), std::string::npos) << cff;
  EXPECT_NE(cff.find("doi: \"10.1234/tiny\""), std::string::npos) << cff;
  EXPECT_NE(ReadFile(rel / "LICENSE")->find("CC0-1.0"), std::string::npos);
  EXPECT_NE(ReadFile(rel / "index.html")->find("<title>Tiny hands</title>"), std::string::npos);
  ASSERT_TRUE(WriteFileAtomic(work_ / "db" / "db.release.yaml", "titel: typo\n").ok());
  r = Publish(work_, {db_->config().string(), "--to", rel.string()});
  EXPECT_EQ(r.exit, 2);
  EXPECT_NE(r.err.find("titel: unknown key"), std::string::npos) << r.err;
}

TEST(JsBundle, RefusesUnsupportedModuleForms) {
  using publish::BundleClassic;
  using publish::JsModule;
  auto ok = BundleClassic({JsModule{"a", "const x = 1;\nexport { x as y };\n", {}},
                           JsModule{"b", "import {\n  y\n} from './a.js';\nexport { y };\n", {{"./a.js", "a"}}}},
                          {{"LIB", {"b", "*"}}});
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_NE(ok->find("const { y } = __m[\"a\"];"), std::string::npos) << *ok;
  EXPECT_NE(ok->find("__e.y = x;"), std::string::npos) << *ok;
  for (const char* src : {"export default 3;\n", "export const a = 1;\n", "import * as T from 'a';\n",
                          "const m = import.meta.url;\n", "import { q } from 'nowhere';\n"}) {
    auto r = BundleClassic({JsModule{"a", "", {}}, JsModule{"c", src, {{"a", "a"}}}}, {});
    EXPECT_FALSE(r.ok()) << src;
  }
}

}  // namespace
}  // namespace closecap
