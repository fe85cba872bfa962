// The actor is drawn into the take frames: its hand occludes the objects
// (measured by rendering the same instant with and without the actor), the
// rendered fingers touch the grasped object without sinking into it, and the
// two-hand take of s01 really grasps both objects.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>

#include "tools/synth/actor_mesh.h"
#include "tools/synth/mesh.h"
#include "tools/synth/motion.h"
#include "tools/synth/render.h"
#include "tools/synth/scene.h"
#include "tools/synth/synth.h"

namespace closecap::synth {
namespace {

namespace fs = std::filesystem;

struct TakeFixture {
  Scene scene;
  std::map<std::string, Mesh> meshes;
  std::unique_ptr<KinectRenderer> renderer;
  const TakeOptions* take = nullptr;
  std::optional<TakeMotion> motion;
};

std::unique_ptr<TakeFixture> Load(const char* scene_name, const char* take_id) {
  auto f = std::make_unique<TakeFixture>();
  auto scene = LoadScene(fs::path(CLOSECAP_SOURCE_DIR) / "configs/scenes" / scene_name);
  EXPECT_TRUE(scene.ok()) << scene.status().message();
  if (!scene.ok()) return nullptr;
  f->scene = std::move(*scene);
  for (const auto& o : f->scene.objects) f->meshes[o.id] = MakeObjectMesh(o);
  for (const auto& t : f->scene.takes)
    if (t.id == take_id) f->take = &t;
  EXPECT_NE(f->take, nullptr) << take_id;
  if (!f->take) return nullptr;
  std::map<std::string, Rigid3> ofm;
  for (const auto& to : f->take->objects) ofm[to.id] = ObjectFromMarkerFor(f->scene, *f->scene.FindObject(to.id), f->take->id);
  auto m = TakeMotion::Create(f->scene, *f->take, f->meshes, ofm);
  EXPECT_TRUE(m.ok()) << m.status().message();
  if (!m.ok()) return nullptr;
  f->motion.emplace(std::move(*m));
  auto r = KinectRenderer::Create(f->scene.kinect, f->scene.floor);
  EXPECT_TRUE(r.ok());
  if (!r.ok()) return nullptr;
  f->renderer = std::move(*r);
  return f;
}

struct Occlusion {
  int hand_pixels = 0;      // actor pixels in view
  int occluding = 0;        // actor pixels where the object is seen without the actor
  int nearer = 0;           // of those, true depth of the actor < true depth of the object
  int measured_nearer = 0;  // both noisy depths present and the actor's smaller
  int measured_both = 0;
};

Occlusion RenderPair(const TakeFixture& f, double t) {
  MotionSample m = f.motion->At(t);
  std::vector<RenderItem> with, without;
  ActorMeshOptions amo;
  amo.full_body = f.motion->FullBody();
  auto body = std::make_shared<const Mesh>(
      BuildActorMesh(*f.motion->ActorSkeleton(), m.world_from_joint, f.motion->Obstacles(m), amo));
  with.push_back({body.get(), Rigid3(), body});
  for (const auto& [id, p] : m.world_from_object) {
    with.push_back({&f.meshes.at(id), p});
    without.push_back({&f.meshes.at(id), p});
  }
  const Rigid3 cam = LookAt(f.take->camera.eye, f.take->camera.target);
  KinectFrame a = f.renderer->Render(with, cam, 7), b = f.renderer->Render(without, cam, 7);
  Occlusion o;
  for (size_t i = 0; i < a.item.size(); ++i) {
    if (a.item[i] != 0) continue;
    ++o.hand_pixels;
    if (b.item[i] < 0) continue;  // floor or nothing behind the hand
    ++o.occluding;
    if (a.true_depth_m[i] < b.true_depth_m[i]) ++o.nearer;
    if (a.depth_mm[i] > 0 && b.depth_mm[i] > 0) {
      ++o.measured_both;
      if (a.depth_mm[i] < b.depth_mm[i]) ++o.measured_nearer;
    }
  }
  return o;
}

// In the Kinect part of the s01 takes whose camera faces the grasping hand
// (t01, t02; in t03 the hand is behind the bottle), the hand is in view and in
// front of an object: the object pixels it covers are nearer in true and in measured depth.
TEST(ActorRender, HandOccludesTheObjectDuringTheKinectPartOfTakes) {
  for (const char* take : {"t01", "t02"}) {
    auto f = Load("s01.yaml", take);
    ASSERT_TRUE(f);
    int best = 0, hand_max = 0;
    Occlusion sum;
    for (double t = f->take->kinect_start_s; t < f->take->kinect_start_s + f->take->kinect_s; t += 0.1) {
      Occlusion o = RenderPair(*f, t);
      best = std::max(best, o.occluding);
      hand_max = std::max(hand_max, o.hand_pixels);
      sum.occluding += o.occluding, sum.nearer += o.nearer;
      sum.measured_both += o.measured_both, sum.measured_nearer += o.measured_nearer;
    }
    std::printf("s01/%s: hand pixels up to %d, occluded object pixels up to %d; measured depth nearer at %d of %d\n",
                take, hand_max, best, sum.measured_nearer, sum.measured_both);
    EXPECT_GT(hand_max, 500) << take << ": the hand is hardly in view";
    EXPECT_GT(best, 100) << take << ": the hand does not occlude an object";
    EXPECT_EQ(sum.nearer, sum.occluding) << take;
    // Noise (a few mm at 1 m) cannot reverse a hand-object gap of centimetres, only the contact rim.
    EXPECT_GT(sum.measured_nearer, 0.9 * sum.measured_both) << take;
  }
}

// At the grasp the rendered hand touches its object (closest vertex within
// 3 mm of the surface) and does not sink into it (no vertex deeper than 2 mm).
void CheckContact(const char* scene, const char* take) {
  auto f = Load(scene, take);
  ASSERT_TRUE(f);
  auto grasps = f->motion->Grasps();
  ASSERT_FALSE(grasps.empty());
  for (const auto& g : grasps) {
    double t_grasp = -1;
    for (size_t i = 0; i + 1 < g.phases.size(); ++i)
      if (g.phases[i].first == "grasp") t_grasp = g.phases[i + 1].second;  // fingers closed
    ASSERT_GT(t_grasp, 0) << take << " " << g.hand;
    MotionSample m = f->motion->At(t_grasp + 0.05);
    ActorMeshOptions amo;
    amo.full_body = f->motion->FullBody();
    ActorMeshReport rep;
    Mesh body = BuildActorMesh(*f->motion->ActorSkeleton(), m.world_from_joint, f->motion->Obstacles(m), amo, &rep);
    auto obstacles = f->motion->Obstacles(m);
    size_t k = 0;
    for (const auto& [id, p] : m.world_from_object) {
      if (id == g.object) break;
      ++k;
    }
    ASSERT_LT(k, obstacles.size());
    double closest = 1e9, deepest = 0;
    for (const Vec3& v : body.vertices) {
      double s = obstacles[k](v);
      closest = std::min(closest, s);
      deepest = std::max(deepest, -s);
    }
    std::printf("%s/%s %s hand on %s: closest vertex %.2f mm, deepest %.2f mm, sampled penetration %.2f mm (%s), push %.1f mm\n",
                scene, take, g.hand.c_str(), g.object.c_str(), closest * 1e3, deepest * 1e3, rep.max_penetration_m * 1e3,
                rep.worst_part.c_str(), rep.max_push_m * 1e3);
    EXPECT_LT(closest, 0.003) << take << " " << g.hand << ": the hand does not touch " << g.object;
    EXPECT_LT(deepest, 0.002) << take << " " << g.hand;
    EXPECT_LT(rep.max_penetration_m, 0.002) << take << " " << g.hand;
    int touching = 0;
    for (const auto& c : g.contacts) {
      std::printf("  %s: %.2f mm%s\n", c.tip.c_str(), c.signed_distance_m * 1e3, c.touching ? " (touching)" : "");
      touching += c.touching && std::abs(c.signed_distance_m) < 0.001;
    }
    EXPECT_GE(touching, 3) << take << " " << g.hand << ": fingertips on the surface";
  }
}

TEST(ActorRender, FingersTouchTheObjectWithoutPenetratingIt) {
  CheckContact("s01.yaml", "t01");
  CheckContact("s01.yaml", "t02");
  CheckContact("s02.yaml", "t01");
  CheckContact("s02.yaml", "t03");  // the pen: a pinch grasp from above
}

// The full-body actor of s02 stands on the ground beside the table (feet
// outside its footprint) and no part of the rendered body is inside the table
// top (a 40 mm slab under the floor plane) or an object at any time of a take:
// only the fingers that touch rest on a surface (within 1 mm of the table,
// 2.5 mm of the objects: the rendered pulp may sink as much as FingersTouch... allows, the palm box a little more).
TEST(ActorRender, FullBodyActorStandsBesideTheTable) {
  for (const char* take : {"t01", "t02", "t03"}) {
    auto f = Load("s02.yaml", take);
    ASSERT_TRUE(f);
    ASSERT_TRUE(f->motion->FullBody());
    const auto& fl = f->scene.floor;
    const Vec3 c = fl.center_m;
    const Vec3 half(fl.size_m[0] / 2, fl.size_m[1] / 2, 0.02);
    const Vec3 slab_center = c - Vec3(0, 0, 0.02);
    auto table_sdf = [&](const Vec3& p) {
      Vec3 q = (p - slab_center).cwiseAbs() - half;
      return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
    };
    const auto& sk = *f->motion->ActorSkeleton();
    double table_min = 1e9, object_min = 1e9, foot_out_min = 1e9, foot_z_max = -1e9, worst_t = 0;
    Vec3 worst_table = Vec3::Zero();
    std::string worst_joint, worst_object_joint;
    double worst_object_t = 0;
    for (double t = 0; t <= f->take->duration_s + 1e-9; t += 0.1) {
      MotionSample m = f->motion->At(t);
      ActorMeshOptions amo;
      amo.full_body = true;
      auto obstacles = f->motion->Obstacles(m);
      Mesh body = BuildActorMesh(sk, m.world_from_joint, obstacles, amo);
      for (const Vec3& v : body.vertices) {
        if (table_sdf(v) < table_min) {
          table_min = table_sdf(v);
          worst_table = v;
          worst_t = t;
          double dj = 1e9;
          for (size_t j = 0; j < sk.joints.size(); ++j)
            if ((m.world_from_joint[j].translation - v).norm() < dj) {
              dj = (m.world_from_joint[j].translation - v).norm();
              worst_joint = sk.joints[j].name;
            }
        }
        for (const auto& o : obstacles)
          if (o(v) < object_min) {
            object_min = o(v);
            double dj = 1e9;
            for (size_t j = 0; j < sk.joints.size(); ++j)
              if ((m.world_from_joint[j].translation - v).norm() < dj) {
                dj = (m.world_from_joint[j].translation - v).norm();
                worst_object_joint = sk.joints[j].name;
              }
            worst_object_t = t;
          }
      }
      for (const char* j : {"LeftFoot", "RightFoot", "LeftToeEnd", "RightToeEnd"}) {
        const Vec3 p = m.world_from_joint[sk.Find(j)].translation;
        // Horizontal distance outside the footprint (negative = above/below the table).
        const double out = std::max(std::abs(p.x() - c.x()) - half.x(), std::abs(p.y() - c.y()) - half.y());
        foot_out_min = std::min(foot_out_min, out);
        foot_z_max = std::max(foot_z_max, p.z() - c.z());
      }
    }
    std::printf("s02/%s: body to table min %.2f mm, to objects min %.2f mm; feet %.0f mm outside the footprint, %.0f mm below the top\n",
                take, table_min * 1e3, object_min * 1e3, foot_out_min * 1e3, -foot_z_max * 1e3);
    EXPECT_GT(table_min, -0.001) << take << ": the body enters the table at t = " << worst_t << " s, ("
                                 << worst_table.transpose() << "), near joint " << worst_joint;
    // 2 mm for the fingers' pulp (as FingersTouch... allows); the palm box is not pushed out of the object (it
    // rests palm_clearance off the surface) and sinks a little more where the box side is met at an angle:
    // measured 2.03 mm in s02/t02 (box turned 35 deg, palm on its side), 0.00 mm in t01, 0.09 mm in t03.
    EXPECT_GT(object_min, -0.0025) << take << ": the body enters an object at t = " << worst_object_t << " s, near joint "
                                  << worst_object_joint;
    EXPECT_GT(foot_out_min, 0.03) << take << ": a foot under the table";
    EXPECT_GT(-foot_z_max, 0.8) << take << ": the feet are not on the ground";
  }
}

// s01/t02 is a two-hand take: each hand grasps, lifts and puts back its own object.
TEST(ActorRender, TwoHandTakeGraspsBothObjects) {
  auto f = Load("s01.yaml", "t02");
  ASSERT_TRUE(f);
  ASSERT_TRUE(f->take->two_hand);
  auto grasps = f->motion->Grasps();
  ASSERT_EQ(grasps.size(), 2u);
  EXPECT_NE(grasps[0].hand, grasps[1].hand);
  EXPECT_NE(grasps[0].object, grasps[1].object);
  MotionSample m0 = f->motion->At(0.0);
  std::map<std::string, double> lift;
  for (double t = 0; t < f->take->duration_s; t += 0.05) {
    MotionSample m = f->motion->At(t);
    for (const auto& g : grasps)
      lift[g.object] = std::max(lift[g.object], m.world_from_object.at(g.object).translation.z() -
                                                    m0.world_from_object.at(g.object).translation.z());
  }
  for (const auto& g : grasps) {
    std::printf("s01/t02: %s hand lifts %s by %.0f mm\n", g.hand.c_str(), g.object.c_str(), lift[g.object] * 1e3);
    EXPECT_GT(lift[g.object], 0.05) << g.object;
  }
}

}  // namespace
}  // namespace closecap::synth
