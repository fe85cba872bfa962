// Unit tests of the export scene (take_scene.h) and the glTF writer
// (gltf_writer.h), on the adult skeleton and synthetic motions whose answer is
// known in closed form.
#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <cmath>
#include <sstream>

#include "pipeline/skeleton/skeleton.h"
#include "stages/export/gltf_writer.h"
#include "stages/export/take_scene.h"

namespace closecap::exporter {
namespace {

skeleton::Skeleton Adult() {
  auto sk = skeleton::LoadSkeleton(std::string(CLOSECAP_SOURCE_DIR) + "/configs/skeletons/adult.yaml");
  EXPECT_TRUE(sk.ok()) << sk.status().ToString();
  return *sk;
}

// A take of `n` tracker frames: the root swings along world x by `amplitude` metres at `hz`, the right index
// finger and the right wrist flex sinusoidally; frames start at 1000 (the counter never starts at 0).
std::vector<JointsRow> SwingRows(const skeleton::Skeleton& sk, size_t n, double amplitude, double hz) {
  std::vector<JointsRow> rows;
  const int wrist = sk.Find("RightHand"), index1 = sk.Find("RightHandIndex1"), index2 = sk.Find("RightHandIndex2");
  for (size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / 240.0;
    JointsRow r;
    r.frame = 1000 + i;
    r.host_time_ns = static_cast<int64_t>(i) * 4166667;
    r.world_from_root = Rigid3(Quat(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitX())) * Quat(Eigen::AngleAxisd(0.3, Vec3::UnitY())),
                               Vec3(0.2 + amplitude * std::sin(2 * M_PI * hz * t), -0.4, 0.9));
    r.angles = sk.ZeroAngles();
    r.angles[static_cast<size_t>(wrist)] = Vec3(0.2 * std::sin(2 * M_PI * hz * t), 0.1, 0.3 * std::cos(2 * M_PI * hz * t));
    r.angles[static_cast<size_t>(index1)].z() = 0.6 + 0.5 * std::sin(2 * M_PI * hz * t);
    r.angles[static_cast<size_t>(index2)].z() = 0.4;
    rows.push_back(r);
  }
  return rows;
}

// A UV sphere of radius r centred at c, with colours.
TriangleMesh Sphere(const Vec3& c, double r, int rings, int segments) {
  TriangleMesh m;
  for (int i = 0; i <= rings; ++i)
    for (int j = 0; j < segments; ++j) {
      const double th = M_PI * i / rings, ph = 2 * M_PI * j / segments;
      m.vertices.push_back(c + r * Vec3(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)));
      m.colors.push_back({static_cast<uint8_t>(200), static_cast<uint8_t>(i % 256), static_cast<uint8_t>(50)});
    }
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < segments; ++j) {
      const int a = i * segments + j, b = i * segments + (j + 1) % segments;
      const int c2 = a + segments, d = b + segments;
      if (i > 0) m.faces.emplace_back(a, c2, b);
      if (i < rings - 1) m.faces.emplace_back(b, c2, d);
    }
  return m;
}

TEST(TakeScene, ParsesJointsCsvAndNamesBadLines) {
  const auto sk = Adult();
  const std::string good =
      "frame,host_time_ns,RightHandIndex1_z,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz\n"
      "7,100,0.5,1,2,3,1,0,0,0\n8,200,0.25,1,2,3,1,0,0,0\n";
  auto rows = ParseJointsCsv(good, sk, "j.csv");
  ASSERT_TRUE(rows.ok()) << rows.status().ToString();
  ASSERT_EQ(rows->size(), 2u);
  EXPECT_EQ((*rows)[1].frame, 8u);
  EXPECT_DOUBLE_EQ((*rows)[1].angles[static_cast<size_t>(sk.Find("RightHandIndex1"))].z(), 0.25);
  EXPECT_DOUBLE_EQ((*rows)[0].world_from_root.translation.z(), 3.0);

  auto unknown = ParseJointsCsv("frame,Tail_x,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz\n", sk, "j.csv");
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.status().message().find("Tail_x"), std::string::npos) << unknown.status().message();
  auto back = ParseJointsCsv(
      "frame,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz\n8,0,0,0,1,0,0,0\n7,0,0,0,1,0,0,0\n", sk, "j.csv");
  ASSERT_FALSE(back.ok());
  EXPECT_NE(back.status().message().find("j.csv:3"), std::string::npos) << back.status().message();
  auto nan = ParseJointsCsv("frame,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz\n8,nan,0,0,1,0,0,0\n", sk, "j.csv");
  ASSERT_FALSE(nan.ok());
  EXPECT_NE(nan.status().message().find("root_x"), std::string::npos) << nan.status().message();
}

TEST(TakeScene, ParsesObjectsCsv) {
  auto p = ParseObjectsCsv(
      "frame,host_time_ns,object,x,y,z,qw,qx,qy,qz\n5,1,cup,0.1,0.2,0.3,1,0,0,0\n5,1,pen,0,0,0,1,0,0,0\n"
      "6,2,cup,0.2,0.2,0.3,0.7071068,0.7071068,0,0\n",
      "o.csv");
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  ASSERT_EQ(p->size(), 2u);
  EXPECT_EQ(p->at("cup").frames.size(), 2u);
  EXPECT_NEAR(p->at("cup").world_from_object[1].translation.x(), 0.2, 1e-12);
  EXPECT_FALSE(ParseObjectsCsv("frame,object\n", "o.csv").ok());
  // object_motion v2's flagged rows: the pose is read, the offset's source columns do not disturb it.
  auto flagged = ParseObjectsCsv(
      "frame,host_time_ns,object,x,y,z,qw,qx,qy,qz,offset_method,offset_confident,flag\n"
      "5,1,cup,0.1,0.2,0.3,1,0,0,0,prior_icp,0,low_confidence\n",
      "o.csv");
  ASSERT_TRUE(flagged.ok()) << flagged.status().ToString();
  EXPECT_NEAR(flagged->at("cup").world_from_object[0].translation.z(), 0.3, 1e-12);
  EXPECT_FALSE(ParseObjectsCsv("frame,host_time_ns,object,x,y,z,qw,qx,qy,qz,offset_method,offset_confident,flag\n"
                               "5,1,cup,0.1,0.2,0.3,1,0,0,0\n", "o.csv").ok());
}

// The scene's joints, played by its own forward kinematics, land where the skeleton's FK puts them (the
// stage's own FK), in the export frame, at every key; objects likewise, through their recentred meshes.
TEST(TakeScene, KeysReproduceSkeletonForwardKinematicsAndObjectPoses) {
  const auto sk = Adult();
  const auto rows = SwingRows(sk, 240, 0.1, 1.0);
  std::map<std::string, ObjectPoses> poses;
  ObjectPoses& cup = poses["cup"];
  for (size_t i = 0; i < rows.size(); i += 2) {  // the object's station sampled every other frame
    cup.frames.push_back(rows[i].frame);
    cup.world_from_object.push_back(Rigid3(Quat(Eigen::AngleAxisd(0.01 * i, Vec3::UnitZ())), Vec3(0.5, 0.01 * i, 0.8)));
  }
  std::vector<ObjectInput> objects(1);
  objects[0].id = "cup";
  objects[0].mesh = Sphere(Vec3(0.3, 0.1, 0.05), 0.04, 12, 16);
  TakeSceneReport rep;
  auto scene = BuildTakeScene("s_t", sk, rows, 240.0, poses, objects, {}, "test", &rep);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  ASSERT_EQ(scene->keys(), rows.size());
  EXPECT_DOUBLE_EQ(scene->fps, 240.0);
  EXPECT_DOUBLE_EQ(scene->key_times_s[240 - 1], 239.0 / 240.0);
  const Rigid3 e = ExportFromWorld();
  double worst = 0;
  for (size_t k = 0; k < rows.size(); k += 7) {
    const auto g = scene->GlobalPoses(k);
    const auto fk = skeleton::ForwardKinematics(sk, rows[k].world_from_root, rows[k].angles);
    for (size_t j = 0; j < fk.size(); ++j) {
      worst = std::max(worst, (g[j].translation - e * fk[j].translation).norm());
      EXPECT_LT(RotationErrorDeg(g[j].rotation, (e * fk[j]).rotation), 1e-7);
    }
  }
  EXPECT_LT(worst, 1e-12);
  // Object: a vertex of the exported mesh, placed by the node pose, is the input vertex placed by
  // world_from_object (exact at sampled frames, interpolated between them).
  const SceneObject& o = scene->objects[0];
  ASSERT_EQ(o.mesh.positions.size(), objects[0].mesh->vertices.size());
  for (size_t k : {size_t{0}, size_t{2}, size_t{100}}) {
    const Vec3 exported = o.export_from_object[k] * Vec3(o.mesh.positions[5].cast<double>());
    const Vec3 truth = e * (cup.world_from_object[k / 2] * objects[0].mesh->vertices[5]);
    EXPECT_LT((exported - truth).norm(), 1e-6) << "key " << k;
  }
  // Key 1 (frame 1001) lies halfway between the samples of frames 1000 and 1002.
  const Vec3 mid = e * Interpolate(cup.world_from_object[0], cup.world_from_object[1], 0.5).translation;
  const Vec3 centre_mid = o.export_from_object[1] * Vec3::Zero();
  const Vec3 centre_truth = e * (Interpolate(cup.world_from_object[0], cup.world_from_object[1], 0.5) * Vec3(0.3, 0.1, 0.05));
  EXPECT_LT((centre_mid - centre_truth).norm(), 1e-9) << mid.transpose();
  EXPECT_EQ(rep.objects[0].tracked_frames, 120u);
  EXPECT_TRUE(rep.objects[0].has_colors);
  EXPECT_TRUE(rep.warnings.empty());
}

// Resampling 240 Hz to 60 fps: linear keys of a sinusoid of amplitude A and angular rate w, played back at
// the tracker frames halfway between keys (spacing h), miss by A cos(a) (1 - cos(a)), a = w h / 2, at most.
TEST(TakeScene, ResamplingReportsTheInterpolationError) {
  const auto sk = Adult();
  // Only the root moves: every joint then carries the root's translation error.
  auto rows = SwingRows(sk, 481, 0.1, 1.0);
  for (auto& r : rows) r.angles = sk.ZeroAngles();
  TakeSceneOptions opt;
  opt.fps = 60;
  TakeSceneReport rep;
  auto scene = BuildTakeScene("s_t", sk, rows, 240.0, {}, {}, opt, "test", &rep);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  EXPECT_EQ(scene->keys(), 121u);  // 2 s at 60 fps, both ends
  const double a = 2 * M_PI * 1.0 / 60.0 / 2;
  const double bound = 0.1 * std::cos(a) * (1 - std::cos(a));
  EXPECT_NEAR(rep.resample_max_m, bound, 0.01 * bound) << "bound " << bound * 1e3 << " mm";
  EXPECT_GT(rep.resample_rms_m, 0.2 * bound);
  EXPECT_LT(rep.resample_rms_m, bound);
  // At the tracker rate there is nothing to report.
  TakeSceneReport rep240;
  ASSERT_TRUE(BuildTakeScene("s_t", sk, rows, 240.0, {}, {}, {}, "test", &rep240).ok());
  EXPECT_EQ(rep240.resample_max_m, 0.0);
}

TEST(TakeScene, ObjectWithoutMeshOrMotionIsAnEmptyNodeWithAWarning) {
  const auto sk = Adult();
  const auto rows = SwingRows(sk, 10, 0.1, 1.0);
  std::vector<ObjectInput> objects(1);
  objects[0].id = "box";
  TakeSceneReport rep;
  auto scene = BuildTakeScene("s_t", sk, rows, 240.0, {}, objects, {}, "test", &rep);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  EXPECT_TRUE(scene->objects[0].mesh.empty());
  EXPECT_EQ(scene->objects[0].export_from_object.size(), 10u);
  ASSERT_EQ(rep.warnings.size(), 2u);  // no mesh, no motion
  EXPECT_NE(rep.warnings[0].find("box"), std::string::npos);
  // No frame solved: an error naming the take.
  auto none = BuildTakeScene("s_t", sk, {}, 240.0, {}, objects, {}, "session s, take t", nullptr);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("take t"), std::string::npos);
}

TEST(TakeScene, ActorMeshIsRigidlySkinnedAndCoversWhatTheRigSees) {
  const auto sk = Adult();
  const auto rows = SwingRows(sk, 3, 0.1, 1.0);
  TakeSceneOptions hands;
  hands.coverage = ActorMeshCoverage::kHands;
  auto h = BuildTakeScene("s_t", sk, rows, 240.0, {}, {}, hands, "test", nullptr);
  auto b = BuildTakeScene("s_t", sk, rows, 240.0, {}, {}, {}, "test", nullptr);
  ASSERT_TRUE(h.ok() && b.ok());
  EXPECT_LT(h->actor_mesh.positions.size(), b->actor_mesh.positions.size());
  for (const auto& j : h->actor_mesh.joints) {
    const std::string& n = h->joints[j[0]].name;
    EXPECT_TRUE(n.find("Hand") != std::string::npos || n.find("ForeArm") != std::string::npos) << n;
  }
  // Skinned at key k, every vertex keeps its distance to its joint's origin (rigid skin).
  const auto bind = b->BindPoses();
  const auto g = b->GlobalPoses(2);
  for (size_t v = 0; v < b->actor_mesh.positions.size(); v += 13) {
    const size_t j = b->actor_mesh.joints[v][0];
    const Vec3 p = b->actor_mesh.positions[v].cast<double>();
    const Vec3 skinned = g[j] * (bind[j].Inverse() * p);
    EXPECT_NEAR((skinned - g[j].translation).norm(), (p - bind[j].translation).norm(), 1e-6);
  }
}

TEST(TakeScene, DecimationMeetsTheBudgetAndStaysOnTheSurface) {
  const TriangleMesh dense = Sphere(Vec3(0.1, 0.2, 0.3), 0.05, 200, 200);  // ~80k triangles
  ASSERT_GT(dense.faces.size(), 70000u);
  const TriangleMesh d = DecimateMesh(dense, 20000);
  EXPECT_LE(d.faces.size(), 20000u);
  EXPECT_GT(d.faces.size(), 5000u);  // the budget is used, not a coarse blob
  ASSERT_EQ(d.colors.size(), d.vertices.size());
  double worst = 0;
  for (const auto& v : d.vertices) worst = std::max(worst, std::abs((v - Vec3(0.1, 0.2, 0.3)).norm() - 0.05));
  EXPECT_LT(worst, 0.002);  // cluster means sit within a cell of the surface
  EXPECT_EQ(DecimateMesh(dense, 20000).faces, d.faces);  // deterministic
  EXPECT_EQ(DecimateMesh(d, 20000).faces.size(), d.faces.size());  // under budget: unchanged
}

// take.glb read back with tinygltf's loader: structure, accessor bounds, and key values.
TEST(GltfWriter, RoundTripsTheScene) {
  const auto sk = Adult();
  const auto rows = SwingRows(sk, 50, 0.1, 1.0);
  std::map<std::string, ObjectPoses> poses;
  poses["cup"].frames = {1000, 1049};
  poses["cup"].world_from_object = {Rigid3(), Rigid3(Quat(Eigen::AngleAxisd(1.0, Vec3::UnitZ())), Vec3(0.1, 0, 0))};
  std::vector<ObjectInput> objects(2);
  objects[0].id = "cup";
  objects[0].mesh = Sphere(Vec3(0.3, 0.1, 0.05), 0.04, 8, 8);
  objects[1].id = "ghost";  // no mesh
  auto scene = BuildTakeScene("s01_t01", sk, rows, 240.0, poses, objects, {}, "test", nullptr);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  auto glb = EncodeGlb(*scene);
  ASSERT_TRUE(glb.ok()) << glb.status().ToString();
  EXPECT_EQ(glb->substr(0, 4), "glTF");
  auto again = EncodeGlb(*scene);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(*glb, *again);

  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(glb->data()),
                                          static_cast<unsigned int>(glb->size())))
      << err;
  const size_t nj = sk.joints.size();
  ASSERT_EQ(model.nodes.size(), nj + 1 + 2);
  EXPECT_EQ(model.nodes[0].name, sk.joints[0].name);
  EXPECT_EQ(model.nodes[nj].skin, 0);
  EXPECT_EQ(model.nodes[nj + 2].mesh, -1);  // the object without a mesh: an empty node
  ASSERT_EQ(model.skins.size(), 1u);
  EXPECT_EQ(model.skins[0].joints.size(), nj);
  ASSERT_EQ(model.animations.size(), 1u);
  size_t dof_joints = 0;
  for (const auto& j : sk.joints) dof_joints += j.end_site ? 0 : 1;
  EXPECT_EQ(model.animations[0].channels.size(), dof_joints + 1 + 2 * 2);
  for (const auto& a : model.accessors) {
    if (a.type == TINYGLTF_TYPE_MAT4) continue;
    EXPECT_FALSE(a.minValues.empty());
    EXPECT_FALSE(a.maxValues.empty());
  }
  // The rotation key of the right index finger's first joint at key 20 is the scene's.
  const int idx = sk.Find("RightHandIndex1");
  for (const auto& c : model.animations[0].channels) {
    if (c.target_node != idx || c.target_path != "rotation") continue;
    const auto& s = model.animations[0].samplers[static_cast<size_t>(c.sampler)];
    const auto& acc = model.accessors[static_cast<size_t>(s.output)];
    EXPECT_EQ(acc.count, rows.size());
    const auto& view = model.bufferViews[static_cast<size_t>(acc.bufferView)];
    const float* q = reinterpret_cast<const float*>(model.buffers[0].data.data() + view.byteOffset + acc.byteOffset) + 4 * 20;
    const Quat got(q[3], q[0], q[1], q[2]);
    EXPECT_LT(RotationErrorDeg(got, scene->local[20][static_cast<size_t>(idx)].rotation), 1e-4);
  }
}

}  // namespace
}  // namespace closecap::exporter
