// End to end: `closecap run` through the export stage on one take of each
// sample session (s01 t01: hands-only rig, bottle and cup; s02 t01: full-body
// rig, pen and box), then the real clients read what it wrote:
//   - the Khronos glTF Validator (npm gltf-validator, tools/clients/): 0 errors
//     and 0 warnings on every take.glb;
//   - Blender 3.4 (`blender -b`, tests/export/blender_check.py) imports take.glb
//     and take.fbx: an armature with every joint as a bone, a mesh with skin
//     weights, one armature action with one key per tracker frame at the
//     take's rate; 5 joints and every object centre, sampled at 3 frames,
//     within 0.5 mm of the stage's own forward kinematics (pipeline/skeleton on
//     skeleton_ik's joints.csv) and object_motion's objects.csv;
//   - assimp (a second, independent reader, tests/export/assimp_check.cpp):
//     both files give the same bone count and the same key count;
//   - Blender imports motion.bvh (the 'rU' shim) with every joint at the stage's
//     forward kinematics within 0.5 mm;
//   - `closecap export` on plain files with an object that has no mesh: exit 0,
//     a warning naming it, and a take.glb the validator still accepts;
//   - a take whose IK failed: its export node is skipped, naming the failed node;
//   - `closecap publish` of the run and `closecap reproduce --release` of s01 t01: identical, and a tampered
//     published byte or a changed raw file names the file (exit 1).
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <map>

#include "pipeline/fs.h"
#include "pipeline/ply/ply.h"
#include "pipeline/skeleton/skeleton.h"
#include "stages/export/take_scene.h"
#include "tests/common/child_process.h"
#include "tests/common/sample_config.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;
using testing::Child;
using testing::Spawn;
using testing::WaitFor;

const std::string kBin = CLOSECAP_BIN_DIR;
const fs::path kSrc = CLOSECAP_SOURCE_DIR;
const fs::path kTests = fs::path(CLOSECAP_BIN_DIR).parent_path() / "tests";

struct TakeCase {
  std::string session, take;
  std::vector<std::string> joints;  // 5 joints sampled in Blender
};

const std::vector<TakeCase>& Cases() {
  static const std::vector<TakeCase> cases = {
      {"s01", "t01", {"RightHand", "RightHandIndexTip", "RightHandThumb3", "LeftHand", "LeftHandPinky2"}},
      {"s02", "t01", {"Hips", "Head", "RightHandIndexTip", "LeftHand", "RightFoot"}}};
  return cases;
}

std::string Which(const std::string& program) {
  for (const char* dir : {"/usr/bin", "/usr/local/bin", "/bin"}) {
    const fs::path p = fs::path(dir) / program;
    if (fs::exists(p)) return p.string();
  }
  return "";
}

nlohmann::json ReadJson(const fs::path& p) {
  auto t = ReadFile(p);
  if (!t.ok()) return nlohmann::json();
  return nlohmann::json::parse(*t, nullptr, false);
}

class ExportClients : public ::testing::Test {
 protected:
  static fs::path dir_;
  static int run_exit_;
  static std::string run_log_;

  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("cc_export_clients_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    YAML::Node root = YAML::LoadFile((kSrc / "configs" / "sample.yaml").string());
    YAML::Node cfg;
    cfg["database"] = "export_clients";
    cfg["stage_defaults"] = (kSrc / "configs" / "stages").string();
    cfg["pipeline"] = root["pipeline"];
    if (root["options"]) cfg["options"] = root["options"];
    for (const auto& c : Cases()) {
      YAML::Node s = testing::SampleSession(c.session, kSrc);
      YAML::Node takes(YAML::NodeType::Sequence);
      for (const auto& t : s["takes"])
        if (t["id"].as<std::string>() == c.take) takes.push_back(t);
      s["takes"] = takes;
      cfg["sessions"].push_back(s);
    }
    YAML::Emitter em;
    em << cfg;
    std::ofstream(dir_ / "db.yaml") << em.c_str() << "\n";
    Child run = Spawn({kBin + "/closecap", "run", (dir_ / "db.yaml").string(), "--output", (dir_ / "out").string(),
                       "--no-progress", "--jobs", "2"},
                      dir_ / "run");
    run_exit_ = WaitFor(&run, 900) ? run.ExitCode() : -1;
    run_log_ = run.Stdout() + run.Stderr();
  }
  static void TearDownTestSuite() {
    if (!::testing::Test::HasFailure()) fs::remove_all(dir_);
  }

  static fs::path TakeDir(const TakeCase& c, const std::string& stage) {
    return dir_ / "out" / "database" / c.session / "takes" / c.take / stage;
  }

  void SetUp() override {
    ASSERT_EQ(run_exit_, 0) << run_log_.substr(run_log_.size() > 6000 ? run_log_.size() - 6000 : 0);
  }
};
fs::path ExportClients::dir_;
int ExportClients::run_exit_ = -1;
std::string ExportClients::run_log_;

// What the stage itself says the take is: world joint positions by forward kinematics of joints.csv with
// skeleton_ik's skeleton, and object centres from objects.csv and the mesh's bounding-box centre.
struct Reference {
  std::vector<exporter::JointsRow> rows;
  skeleton::Skeleton sk;
  std::map<std::string, exporter::ObjectPoses> objects;
  std::map<std::string, Vec3> centre;  // object frame
};

Reference LoadReference(const fs::path& ik, const fs::path& om, const fs::path& db_session) {
  Reference r;
  auto sk = skeleton::LoadSkeleton((ik / "skeleton.yaml").string());
  EXPECT_TRUE(sk.ok()) << sk.status().ToString();
  r.sk = *sk;
  auto rows = exporter::ParseJointsCsv(*ReadFile(ik / "joints.csv"), r.sk, "joints.csv");
  EXPECT_TRUE(rows.ok()) << rows.status().ToString();
  r.rows = *rows;
  auto objs = exporter::ParseObjectsCsv(*ReadFile(om / "objects.csv"), "objects.csv");
  EXPECT_TRUE(objs.ok()) << objs.status().ToString();
  r.objects = *objs;
  for (const auto& [id, p] : r.objects) {
    auto m = ReadPlyMesh(db_session / "objects" / id / "poisson_mesh" / "mesh.ply");
    EXPECT_TRUE(m.ok()) << m.status().ToString();
    Vec3 lo = m->vertices[0], hi = lo;
    for (const auto& v : m->vertices) {
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    r.centre[id] = 0.5 * (lo + hi);
  }
  return r;
}

TEST_F(ExportClients, KhronosValidatorFindsNoErrorOrWarning) {
  const std::string node = Which("node");
  ASSERT_FALSE(node.empty()) << "node is not installed (scripts/install_deps.sh installs it)";
  for (const auto& c : Cases()) {
    const fs::path glb = TakeDir(c, "export") / "take.glb";
    ASSERT_TRUE(fs::exists(glb)) << glb;
    Child v = Spawn({node, (kSrc / "tools" / "clients" / "validate_gltf.js").string(), glb.string()},
                    dir_ / ("validate_" + c.session));
    ASSERT_TRUE(WaitFor(&v, 120));
    std::cout << c.session << "/" << c.take << ": " << v.Stdout();
    const auto j = nlohmann::json::parse(v.Stdout(), nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << v.Stdout() << v.Stderr();
    EXPECT_EQ(j["numErrors"], 0) << v.Stdout();
    EXPECT_EQ(j["numWarnings"], 0) << v.Stdout();
    EXPECT_EQ(v.ExitCode(), 0) << v.Stderr();
  }
}

// Blender: structure and world positions of a glb or fbx import.
void CheckBlender(const fs::path& dir, const TakeCase& c, const fs::path& file, const fs::path& ik, const fs::path& om,
                  const fs::path& db_session) {
  SCOPED_TRACE(file.string());
  const std::string blender = Which("blender");
  ASSERT_FALSE(blender.empty()) << "blender is not installed (scripts/install_deps.sh installs it)";
  const Reference ref = LoadReference(ik, om, db_session);
  ASSERT_GT(ref.rows.size(), 10u);
  const auto report = ReadJson(file.parent_path() / "report.json");
  const double fps = report["fps"].get<double>();
  const size_t keys = report["keys"].get<size_t>();
  ASSERT_EQ(keys, ref.rows.size());
  // Three tracker frames: first, middle, last (keys are tracker frames at the tracker rate).
  const std::vector<size_t> picks = {0, ref.rows.size() / 2, ref.rows.size() - 1};
  const bool fbx = file.extension() == ".fbx";
  std::string frames, joints, objects;
  for (size_t i : picks) {
    const double t = static_cast<double>(ref.rows[i].frame - ref.rows[0].frame) / fps;
    frames += (frames.empty() ? "" : ",") + std::to_string(std::lround(t * fps) + (fbx ? 1 : 0));
  }
  for (const auto& j : c.joints) joints += (joints.empty() ? "" : ",") + j;
  for (const auto& [id, p] : ref.objects) objects += (objects.empty() ? "" : ",") + id;
  const fs::path out = dir / (c.session + "_" + file.filename().string() + ".json");
  Child b = Spawn({blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python",
                   (kSrc / "tests" / "export" / "blender_check.py").string(), "--", fbx ? "--fbx" : "--glb",
                   file.string(), "--out", out.string(), "--fps", std::to_string(fps), "--sample-frames", frames,
                   "--joints", joints, "--objects", objects},
                  dir / (c.session + "_" + file.filename().string()));
  ASSERT_TRUE(WaitFor(&b, 300)) << "blender hung";
  const auto r = ReadJson(out);
  ASSERT_TRUE(r.is_object()) << b.Stderr();
  ASSERT_FALSE(r.contains("error")) << r["error"].get<std::string>();
  ASSERT_EQ(b.ExitCode(), 0) << b.Stderr();

  // Structure: every joint a bone, a skinned mesh, one armature action of `keys` keys at `fps`.
  ASSERT_EQ(r["armatures"].size(), 1u) << r.dump(1);
  const auto& arm = r["armatures"][0];
  EXPECT_EQ(arm["num_bones"].get<size_t>(), ref.sk.joints.size());
  EXPECT_EQ(arm["num_keyframe_times"].get<size_t>(), keys);
  EXPECT_NEAR(r["fps"].get<double>() / r["fps_base"].get<double>(), fps, 1e-3);
  bool skinned = false;
  for (const auto& m : r["meshes"])
    if (m["num_vertex_groups"].get<int>() > 0 && !m["armature_modifier"].is_null() &&
        m["num_weighted_vertices"].get<int>() > 0)
      skinned = true;
  EXPECT_TRUE(skinned) << r["meshes"].dump(1);

  // Positions.
  double worst = 0;
  for (size_t s = 0; s < picks.size(); ++s) {
    const auto& row = ref.rows[picks[s]];
    const auto fk = skeleton::ForwardKinematics(ref.sk, row.world_from_root, row.angles);
    const auto& sample = r["samples"][s];
    for (const auto& j : c.joints) {
      ASSERT_TRUE(sample["joints"][j].is_array()) << j << " not found in Blender: " << sample.dump();
      const Vec3 got(sample["joints"][j][0].get<double>(), sample["joints"][j][1].get<double>(),
                     sample["joints"][j][2].get<double>());
      const double e = (got - fk[static_cast<size_t>(ref.sk.Find(j))].translation).norm();
      worst = std::max(worst, e);
      EXPECT_LT(e, 0.5e-3) << j << " at frame " << row.frame;
    }
    for (const auto& [id, p] : ref.objects) {
      ASSERT_TRUE(sample["objects"][id].is_array()) << id << " not found in Blender: " << sample.dump();
      const Vec3 got(sample["objects"][id][0].get<double>(), sample["objects"][id][1].get<double>(),
                     sample["objects"][id][2].get<double>());
      const auto it = std::find(p.frames.begin(), p.frames.end(), row.frame);
      ASSERT_NE(it, p.frames.end()) << id << " has no pose at frame " << row.frame;
      const Vec3 truth = p.world_from_object[static_cast<size_t>(it - p.frames.begin())] * ref.centre.at(id);
      const double e = (got - truth).norm();
      worst = std::max(worst, e);
      EXPECT_LT(e, 0.5e-3) << id << " at frame " << row.frame;
    }
  }
  std::cout << file.filename().string() << " " << c.session << "/" << c.take << ": Blender " << arm["num_bones"]
            << " bones, " << arm["num_keyframe_times"] << " keys at " << r["fps"] << " fps; worst position error "
            << worst * 1e3 << " mm\n";
}

TEST_F(ExportClients, BlenderImportsTheGlbAtTheStagePositions) {
  for (const auto& c : Cases())
    CheckBlender(dir_, c, TakeDir(c, "export") / "take.glb", TakeDir(c, "skeleton_ik"), TakeDir(c, "object_motion"),
                 dir_ / "out" / "database" / c.session);
}

TEST_F(ExportClients, BlenderImportsTheFbxAtTheStagePositions) {
  for (const auto& c : Cases())
    CheckBlender(dir_, c, TakeDir(c, "export") / "take.fbx", TakeDir(c, "skeleton_ik"), TakeDir(c, "object_motion"),
                 dir_ / "out" / "database" / c.session);
}

// motion.bvh through Blender's BVH importer: BVH frame i is scene frame 1 + i.
TEST_F(ExportClients, BlenderImportsTheBvhAtTheStagePositions) {
  const std::string blender = Which("blender");
  ASSERT_FALSE(blender.empty()) << "blender is not installed (scripts/install_deps.sh installs it)";
  for (const auto& c : Cases()) {
    SCOPED_TRACE(c.session + "/" + c.take);
    const Reference ref = LoadReference(TakeDir(c, "skeleton_ik"), TakeDir(c, "object_motion"),
                                        dir_ / "out" / "database" / c.session);
    const std::vector<size_t> picks = {0, ref.rows.size() / 2, ref.rows.size() - 1};
    std::string frames, joints;
    for (size_t i : picks) frames += (frames.empty() ? "" : ",") + std::to_string(i + 1);
    for (const auto& j : c.joints) joints += (joints.empty() ? "" : ",") + j;
    const fs::path out = dir_ / (c.session + "_bvh.json");
    Child b = Spawn({blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python",
                     (kSrc / "tests" / "export" / "blender_check.py").string(), "--", "--bvh",
                     (TakeDir(c, "export") / "motion.bvh").string(), "--out", out.string(), "--fps", "240",
                     "--sample-frames", frames, "--joints", joints},
                    dir_ / (c.session + "_bvh"));
    ASSERT_TRUE(WaitFor(&b, 300)) << "blender hung";
    const auto r = ReadJson(out);
    ASSERT_TRUE(r.is_object()) << b.Stderr();
    ASSERT_FALSE(r.contains("error")) << r["error"].get<std::string>();
    ASSERT_EQ(r["armatures"].size(), 1u);
    // BVH has no end-site bones of its own names: every joint with channels is a bone.
    size_t with_channels = 0;
    for (const auto& j : ref.sk.joints) with_channels += j.end_site ? 0 : 1;
    EXPECT_EQ(r["armatures"][0]["num_bones"].get<size_t>(), with_channels);
    double worst = 0;
    for (size_t s = 0; s < picks.size(); ++s) {
      const auto& row = ref.rows[picks[s]];
      const auto fk = skeleton::ForwardKinematics(ref.sk, row.world_from_root, row.angles);
      for (const auto& j : c.joints) {
        const auto& p = r["samples"][s]["joints"][j];
        if (ref.sk.joints[static_cast<size_t>(ref.sk.Find(j))].end_site) continue;  // not a BVH bone
        ASSERT_TRUE(p.is_array()) << j << ": " << r["samples"][s].dump();
        const Vec3 got(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
        const double e = (got - fk[static_cast<size_t>(ref.sk.Find(j))].translation).norm();
        worst = std::max(worst, e);
        EXPECT_LT(e, 0.5e-3) << j << " at frame " << row.frame;
      }
    }
    std::cout << "motion.bvh " << c.session << "/" << c.take << ": Blender " << r["armatures"][0]["num_bones"]
              << " bones; worst position error " << worst * 1e3 << " mm\n";
  }
}

// assimp reads both files back: the same bones and the same keys as each other and as the stage's report.
TEST_F(ExportClients, AssimpReadsBothFilesWithTheSameBonesAndKeys) {
  const std::string tool = (kTests / "assimp_check").string();
  ASSERT_TRUE(fs::exists(tool)) << tool;
  for (const auto& c : Cases()) {
    SCOPED_TRACE(c.session + "/" + c.take);
    const auto report = ReadJson(TakeDir(c, "export") / "report.json");
    nlohmann::json got[2];
    int k = 0;
    for (const char* f : {"take.glb", "take.fbx"}) {
      Child a = Spawn({tool, (TakeDir(c, "export") / f).string()}, dir_ / ("assimp_" + c.session + "_" + f));
      ASSERT_TRUE(WaitFor(&a, 120));
      ASSERT_EQ(a.ExitCode(), 0) << a.Stdout() << a.Stderr();
      got[k] = nlohmann::json::parse(a.Stdout(), nullptr, false);
      ASSERT_FALSE(got[k].is_discarded()) << a.Stdout();
      ++k;
    }
    const auto bones = [](const nlohmann::json& j) { return j["num_bones"].get<size_t>(); };
    EXPECT_GT(bones(got[0]), 10u);
    EXPECT_EQ(bones(got[0]), bones(got[1])) << got[0].dump() << "\n" << got[1].dump();
    const auto max_keys = [](const nlohmann::json& j) {
      size_t m = 0;
      for (const auto& a : j["animations"])
        for (const auto& ch : a["channels"]) m = std::max(m, ch["num_rotation_keys"].get<size_t>());
      return m;
    };
    EXPECT_EQ(max_keys(got[0]), report["keys"].get<size_t>());
    EXPECT_EQ(max_keys(got[1]), report["keys"].get<size_t>());
    std::cout << c.session << "/" << c.take << ": assimp glb " << bones(got[0]) << " bones, " << max_keys(got[0])
              << " keys; fbx " << bones(got[1]) << " bones, " << max_keys(got[1]) << " keys\n";
  }
}

TEST_F(ExportClients, PlainFilesWithAMeshlessObjectStillExport) {
  const TakeCase& c = Cases()[0];
  const fs::path out = dir_ / "plain";
  Child e = Spawn({kBin + "/closecap", "export", "--skeleton", (TakeDir(c, "skeleton_ik") / "skeleton.yaml").string(),
                   "--joints", (TakeDir(c, "skeleton_ik") / "joints.csv").string(), "--objects",
                   (TakeDir(c, "object_motion") / "objects.csv").string(), "--object",
                   "bottle=" + (dir_ / "out" / "database" / "s01" / "objects" / "bottle" / "poisson_mesh" / "mesh.ply").string(),
                   "--object", "cup", "-o", out.string()},
                  dir_ / "plain_export");
  ASSERT_TRUE(WaitFor(&e, 120));
  ASSERT_EQ(e.ExitCode(), 0) << e.Stderr();
  EXPECT_NE(e.Stderr().find("object cup has no mesh"), std::string::npos) << e.Stderr();
  const auto report = ReadJson(out / "report.json");
  EXPECT_FALSE(report["objects"]["cup"]["has_mesh"].get<bool>());
  EXPECT_TRUE(report["objects"]["bottle"]["has_mesh"].get<bool>());
  Child v = Spawn({Which("node"), (kSrc / "tools" / "clients" / "validate_gltf.js").string(), (out / "take.glb").string()},
                  dir_ / "plain_validate");
  ASSERT_TRUE(WaitFor(&v, 120));
  EXPECT_EQ(v.ExitCode(), 0) << v.Stdout();
  // A joints.csv that names a joint the skeleton lacks: a named error, exit 1.
  std::ofstream(dir_ / "bad_joints.csv") << "frame,Tail_x,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz\n";
  Child bad = Spawn({kBin + "/closecap", "export", "--skeleton", (TakeDir(c, "skeleton_ik") / "skeleton.yaml").string(),
                     "--joints", (dir_ / "bad_joints.csv").string(), "-o", (dir_ / "bad").string()},
                    dir_ / "bad_export");
  ASSERT_TRUE(WaitFor(&bad, 60));
  EXPECT_EQ(bad.ExitCode(), 1);
  EXPECT_NE(bad.Stderr().find("bad_joints.csv"), std::string::npos) << bad.Stderr();
  EXPECT_NE(bad.Stderr().find("Tail_x"), std::string::npos) << bad.Stderr();
}

// s01 with the right thumb's sensor on station 15, which the recording lacks: skeleton_ik fails, and export
// (which needs its outputs) is skipped with a message naming the failed node.
TEST(ExportSkips, TakeWhoseIkFailedIsSkippedNamingTheFailedNode) {
  const fs::path dir = fs::temp_directory_path() / ("cc_export_ikfail_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  YAML::Node s = testing::SampleSession("s01", kSrc);
  YAML::Node rig = s["rig"];
  rig.remove(1);
  rig[15] = "right_thumb_tip";
  YAML::Node takes(YAML::NodeType::Sequence);
  takes.push_back(s["takes"][0]);
  s["takes"] = takes;
  YAML::Node cfg;
  cfg["database"] = "export_ikfail";
  cfg["stage_defaults"] = (kSrc / "configs" / "stages").string();
  cfg["pipeline"] = std::vector<std::string>{"tracker_import", "world_alignment", "skeleton_ik", "export"};
  cfg["sessions"].push_back(s);
  YAML::Emitter em;
  em << cfg;
  std::ofstream(dir / "db.yaml") << em.c_str() << "\n";
  Child run = Spawn({kBin + "/closecap", "run", (dir / "db.yaml").string(), "--output", (dir / "out").string(),
                     "--no-progress", "--jobs", "2"},
                    dir / "run");
  ASSERT_TRUE(WaitFor(&run, 600)) << "closecap run hung";
  EXPECT_EQ(run.ExitCode(), 1);
  const std::string all = run.Stdout() + run.Stderr();
  EXPECT_NE(all.find("upstream skeleton_ik@s01/t01 did not finish"), std::string::npos) << all;
  EXPECT_NE(all.find("station 15"), std::string::npos) << all;
  EXPECT_FALSE(fs::exists(dir / "out" / "database" / "s01" / "takes" / "t01" / "export" / "take.glb"));
  if (!::testing::Test::HasFailure()) fs::remove_all(dir);
}

// The release of the run, then `closecap reproduce --release` of one take: re-derived from the raw sessions into
// a fresh output (no cache), every published file identical; a tampered byte of a published file, and a changed
// raw recording (a copy of the session with one byte changed, given through --config), each a non-zero exit
// naming the file.
TEST_F(ExportClients, ReproduceFromTheReleaseMatchesAndNamesTamperedAndChangedFiles) {
  const fs::path release = dir_ / "release";
  Child pub = Spawn({kBin + "/closecap", "publish", (dir_ / "db.yaml").string(), "--output", (dir_ / "out").string(),
                     "--to", release.string(), "--no-previews"},
                    dir_ / "publish");
  ASSERT_TRUE(WaitFor(&pub, 300));
  ASSERT_EQ(pub.ExitCode(), 0) << pub.Stdout() << pub.Stderr();
  const auto tj = ReadJson(release / "takes" / "s01" / "t01" / "take.json");
  ASSERT_FALSE(tj["raw_inputs"].empty());
  // Each object's mesh is published as .ply and .glb; the glb passes the Khronos validator.
  for (const char* o : {"bottle", "cup"}) {
    const fs::path glb = release / "objects" / "s01" / o / "mesh.glb";
    ASSERT_TRUE(fs::exists(release / "objects" / "s01" / o / "mesh.ply")) << o;
    ASSERT_TRUE(fs::exists(glb)) << glb;
    Child v = Spawn({Which("node"), (kSrc / "tools" / "clients" / "validate_gltf.js").string(), glb.string()},
                    dir_ / (std::string("validate_mesh_") + o));
    ASSERT_TRUE(WaitFor(&v, 120));
    EXPECT_EQ(v.ExitCode(), 0) << v.Stdout();
  }

  Child rep = Spawn({kBin + "/closecap", "reproduce", "--release", release.string(), "--take", "s01/t01", "--jobs", "2"},
                    dir_ / "reproduce");
  ASSERT_TRUE(WaitFor(&rep, 900)) << "reproduce hung";
  std::cout << rep.Stdout();
  EXPECT_EQ(rep.ExitCode(), 0) << rep.Stdout() << rep.Stderr();
  EXPECT_NE(rep.Stdout().find("published files identical"), std::string::npos) << rep.Stdout();

  // A tampered copy of the release.
  const fs::path tampered = dir_ / "release_tampered";
  fs::copy(release, tampered, fs::copy_options::recursive);
  {
    const fs::path glb = tampered / "takes" / "s01" / "t01" / "take.glb";
    std::string bytes = *ReadFile(glb);
    bytes[bytes.size() / 2] ^= 0x01;
    fs::remove(glb);
    std::ofstream(glb, std::ios::binary) << bytes;
  }
  Child bad = Spawn({kBin + "/closecap", "reproduce", "--release", tampered.string(), "--take", "s01/t01"},
                    dir_ / "reproduce_tampered");
  ASSERT_TRUE(WaitFor(&bad, 120));
  EXPECT_EQ(bad.ExitCode(), 1) << bad.Stdout() << bad.Stderr();
  EXPECT_NE(bad.Stdout().find("takes/s01/t01/take.glb"), std::string::npos) << bad.Stdout();

  // A changed raw recording: session s01 copied, one byte of the take's LIBERTY stream changed.
  const fs::path session = dir_ / "s01_changed";
  fs::copy(kSrc / "sample_sessions" / "s01", session, fs::copy_options::recursive);
  const fs::path txt = session / "liberty" / "t01.txt";
  fs::permissions(txt, fs::perms::owner_write, fs::perm_options::add);
  {
    std::string bytes = *ReadFile(txt);
    const size_t dot = bytes.find('.', bytes.size() / 2);
    ASSERT_NE(dot, std::string::npos);
    bytes[dot + 1] = bytes[dot + 1] == '5' ? '6' : '5';
    fs::remove(txt);
    std::ofstream(txt, std::ios::binary) << bytes;
  }
  YAML::Node cfg = YAML::LoadFile((dir_ / "db.yaml").string());
  for (auto s : cfg["sessions"])
    if (s["id"].as<std::string>() == "s01") s["path"] = session.string();
  YAML::Emitter em;
  em << cfg;
  std::ofstream(dir_ / "db_changed.yaml") << em.c_str() << "\n";
  Child changed = Spawn({kBin + "/closecap", "reproduce", "--release", release.string(), "--take", "s01/t01",
                         "--config", (dir_ / "db_changed.yaml").string()},
                        dir_ / "reproduce_changed");
  ASSERT_TRUE(WaitFor(&changed, 120));
  EXPECT_EQ(changed.ExitCode(), 1) << changed.Stdout() << changed.Stderr();
  EXPECT_NE(changed.Stdout().find(txt.string()), std::string::npos) << changed.Stdout();
  EXPECT_NE(changed.Stdout().find("changed since publication"), std::string::npos) << changed.Stdout();
}

}  // namespace
}  // namespace closecap
