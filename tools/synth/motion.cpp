#include "tools/synth/motion.h"

#include <algorithm>
#include <cstdio>

#include "pipeline/fs.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/motion.h"
#include "pipeline/skeleton/skeleton.h"
#include "tools/synth/rng.h"

namespace closecap::synth {

namespace {

double Smooth(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * (3 - 2 * u);
}

bool Has(const std::string& s, const char* w) { return s.find(w) != std::string::npos; }

Rigid3 Lerp(const Rigid3& a, const Rigid3& b, double u) { return Interpolate(a, b, Smooth(u)); }

Rigid3 FromAxes(const Vec3& x, const Vec3& z, const Vec3& origin) {
  Vec3 zz = z.normalized();
  Vec3 xx = (x - x.dot(zz) * zz).normalized();
  Mat3 r;
  r.col(0) = xx;
  r.col(1) = zz.cross(xx);
  r.col(2) = zz;
  return Rigid3(Quat(r), origin);
}

// Sensor offset in the hand frame (x fingers, z palm normal) for an aperture a (1 open, 0 closed).
Rigid3 HandSensorOffset(const std::string& role, double side, double a, double radius) {
  double close_z = radius + 0.012;  // fingertips wrap to the far side of the object
  auto tip = [&](double x, double y) {
    double z = (1 - a) * close_z + a * (-0.005);
    double xx = x - (1 - a) * 0.02;
    Quat q(Eigen::AngleAxisd(-side * (1 - a) * 0.9, Vec3::UnitY()));
    return Rigid3(q, Vec3(xx, y, z));
  };
  if (Has(role, "thumb")) return Rigid3(Quat::Identity(), Vec3(0.02, side * (0.055 + 0.02 * a), (1 - a) * close_z * 0.6));
  if (Has(role, "index")) return tip(0.085, side * 0.025);
  if (Has(role, "middle")) return tip(0.09, side * 0.005);
  if (Has(role, "ring")) return tip(0.085, -side * 0.015);
  if (Has(role, "little") || Has(role, "pinky")) return tip(0.07, -side * 0.033);
  if (Has(role, "wrist")) return Rigid3(Quat::Identity(), Vec3(-0.075, 0, -0.015));
  return Rigid3(Quat::Identity(), Vec3(-0.02, 0, -0.025));  // back of the hand
}

// Body sensor offsets in the pelvis frame (x forward, y left, z up).
Vec3 BodyOffset(const std::string& role, double height) {
  double s = height / 1.75;
  double side = Has(role, "left") ? 1 : (Has(role, "right") ? -1 : 0);
  if (Has(role, "head")) return s * Vec3(0.02, 0, 0.62);
  if (Has(role, "chest") || Has(role, "spine") || Has(role, "torso") || Has(role, "sternum")) return s * Vec3(0.1, 0, 0.35);
  if (Has(role, "shoulder") || Has(role, "upper_arm")) return s * Vec3(0.0, side * 0.2, 0.42);
  if (Has(role, "elbow") || Has(role, "forearm")) return s * Vec3(0.12, side * 0.24, 0.2);
  if (Has(role, "thigh") || Has(role, "knee")) return s * Vec3(0.08, side * 0.1, -0.38);
  if (Has(role, "shank") || Has(role, "ankle") || Has(role, "shin")) return s * Vec3(0.04, side * 0.1, -0.7);
  if (Has(role, "foot") || Has(role, "toe")) return s * Vec3(0.12, side * 0.1, -0.92);
  return Vec3(0, 0, 0);  // pelvis / hip / unknown
}

bool IsHandRole(const std::string& r) {
  return Has(r, "wrist") || Has(r, "hand") || Has(r, "thumb") || Has(r, "index") || Has(r, "middle") ||
         Has(r, "ring") || Has(r, "little") || Has(r, "pinky") || Has(r, "finger");
}

}  // namespace

Rigid3 ActorPelvis(const Scene& scene) {
  double fz = scene.floor.center_m.z();
  // The floor of the scene is the work surface; the actor stands beyond its +x edge.
  double x = scene.floor.center_m.x() + scene.floor.size_m[0] / 2 - 0.35;
  return Rigid3(Quat(Eigen::AngleAxisd(M_PI, Vec3::UnitZ())), Vec3(x + 0.3, 0.0, fz + 0.2));
}

struct TakeMotion::ActorState {
  skeleton::Skeleton skeleton;
  skeleton::MarkerSet marker_set;
  bool full_body = false;
  struct Grasp {
    std::string object, hand;  // hand: left | right
    Rigid3 sdf_from_mesh;      // generator's object frame <- mesh frame
    skeleton::Motion motion;
    std::vector<int> arm;      // the joints this grasp drives (its shoulder's subtree), for grasps after the first
  };
  std::vector<Grasp> grasps;   // the first drives the root and every joint not in a later grasp's arm
  std::map<std::string, std::pair<skeleton::SignedDistanceFn, Rigid3>> sdf;  // object -> (sdf, sdf_from_mesh)
};

namespace {

std::filesystem::path Resolve(const Scene& scene, const std::string& p) {
  std::filesystem::path path(p);
  return path.is_absolute() ? path : scene.file.parent_path() / path;
}

// The signed distance of an object for the motion generator, centred as the
// generator expects (primitives centred on their origin).
skeleton::SignedDistanceFn ObjectSdf(const ObjectOptions& o, Rigid3* sdf_from_mesh) {
  const auto& s = o.size_m;
  switch (o.kind) {
    case ObjectKind::kBottle:
      *sdf_from_mesh = Rigid3(Quat::Identity(), Vec3(0, 0, -(s[1] + 0.85 * s[2]) / 2));
      return skeleton::CylinderSdf(s[0], (s[1] + 0.85 * s[2]) / 2);
    case ObjectKind::kCup:
      *sdf_from_mesh = Rigid3(Quat::Identity(), Vec3(0, 0, -s[1] / 2));
      return skeleton::CylinderSdf(s[0], s[1] / 2);
    case ObjectKind::kPen: {  // along x, origin on the axis: cylinder axis z <- pen x
      // The body (radius r) and the wider cap over its last size_m[2] (as MakeObjectMesh builds them),
      // so fingertips pinching the body lie on its real surface.
      *sdf_from_mesh = Rigid3(Quat(Eigen::AngleAxisd(-M_PI / 2, Vec3::UnitY())), Vec3::Zero());
      const double r = s[0], half = s[1] / 2, cap = s[2];
      const skeleton::SignedDistanceFn body = skeleton::CylinderSdf(r, half);
      const skeleton::SignedDistanceFn cap_sdf = skeleton::CylinderSdf(1.25 * r, cap / 2);
      const Vec3 cap_center(0, 0, half - cap / 2);
      return [body, cap_sdf, cap_center](const Vec3& p) { return std::min(body(p), cap_sdf(p - cap_center)); };
    }
    case ObjectKind::kBox:
      *sdf_from_mesh = Rigid3(Quat::Identity(), Vec3(0, 0, -s[2] / 2));
      return skeleton::BoxSdf(Vec3(s[0] / 2, s[1] / 2, s[2] / 2));
  }
  return skeleton::SphereSdf(0.03);
}

// Signed distance (world) of the table top: the floor's footprint, kTableTopM thick under the floor plane.
std::function<double(const Vec3&)> TableSdf(const Scene& scene) {
  constexpr double kTableTopM = 0.04;
  const Vec3 half(scene.floor.size_m[0] / 2, scene.floor.size_m[1] / 2, kTableTopM / 2);
  const Vec3 center = scene.floor.center_m - Vec3(0, 0, kTableTopM / 2);
  const skeleton::SignedDistanceFn box = skeleton::BoxSdf(half);
  return [box, center](const Vec3& p) { return box(p - center); };
}

// Where a full-body actor stands to reach `object` (world): on the ground
// beside the table edge nearest to the object, facing the table, the object a
// little to the grasping hand's side; its toes (the rendered foot capsule
// included) stay kToeClearanceM outside the table's footprint (floor.size_m),
// so no part of the legs is under or in the table top. `attempt` varies the
// lateral offset and the distance to the edge.
Rigid3 TableSideStance(const Scene& scene, const skeleton::Skeleton& sk, const Vec3& object, const std::string& hand,
                       int attempt) {
  constexpr double kToeClearanceM = 0.10;
  const Vec3 c = scene.floor.center_m;
  const double hx = scene.floor.size_m[0] / 2, hy = scene.floor.size_m[1] / 2;
  // Distance from the object to each edge, and the edge's inward normal.
  const std::pair<double, Vec3> edges[] = {{object.x() - (c.x() - hx), Vec3::UnitX()},
                                           {(c.x() + hx) - object.x(), -Vec3::UnitX()},
                                           {object.y() - (c.y() - hy), Vec3::UnitY()},
                                           {(c.y() + hy) - object.y(), -Vec3::UnitY()}};
  size_t e = 0;
  for (size_t i = 1; i < 4; ++i)
    if (edges[i].first < edges[e].first) e = i;
  const Vec3 facing = edges[e].second;
  const Vec3 right = facing.cross(Vec3::UnitZ());
  const double lateral[] = {0.12, 0.09, 0.15, 0.06, 0.18};
  const double extra[] = {0.0, 0.0, 0.0, 0.02, 0.02};
  const double side = hand == "right" ? 1.0 : -1.0;
  const double ground = c.z() - kTableHeightM;
  // The toes' reach in front of the standing point.
  const Rigid3 probe = skeleton::StandingRootPose(sk, Vec3(0, 0, ground), facing, Vec3::UnitZ());
  const std::vector<Rigid3> fk = skeleton::ForwardKinematics(sk, probe, sk.ZeroAngles());
  double toe = 0;
  for (const char* j : {"LeftToeEnd", "RightToeEnd", "LeftFoot", "RightFoot"}) {
    const int k = sk.Find(j);
    if (k >= 0) toe = std::max(toe, fk[k].translation.dot(facing) + 0.03);  // + the toe capsule's radius
  }
  const size_t a = static_cast<size_t>(attempt) % std::size(lateral);
  Vec3 stand = object - (edges[e].first + kToeClearanceM + toe + extra[a]) * facing - side * lateral[a] * right;
  stand.z() = ground;
  return skeleton::StandingRootPose(sk, stand, facing, Vec3::UnitZ());
}

}  // namespace

Result<TrueActor> LoadTrueActor(const Scene& scene) {
  if (scene.actor.skeleton.empty() || scene.actor.marker_set.empty())
    return InvalidArgument("the true actor needs actor.skeleton and actor.marker_set");
  const std::string sk_path = Resolve(scene, scene.actor.skeleton).string();
  const std::string ms_path = Resolve(scene, scene.actor.marker_set).string();
  TrueActor a;
  CLOSECAP_ASSIGN_OR_RETURN(a.skeleton_yaml, ReadFile(sk_path));
  CLOSECAP_ASSIGN_OR_RETURN(a.marker_set_yaml, ReadFile(ms_path));
  const auto& mo = scene.actor.morphology;
  if (mo.Enabled()) {
    CLOSECAP_ASSIGN_OR_RETURN(skeleton::Skeleton sk, skeleton::ParseSkeleton(a.skeleton_yaml, sk_path));
    CLOSECAP_ASSIGN_OR_RETURN(skeleton::MarkerSet ms, skeleton::ParseMarkerSet(a.marker_set_yaml, ms_path));
    if (mo.bone_scale[1] > 0)
      for (auto& j : sk.joints) {
        if (j.parent < 0 || j.offset.norm() < 1e-9) continue;
        Rng rng(scene.seed, "morphology/bone/" + j.name);
        const double u = rng.Uniform(mo.bone_scale[0], mo.bone_scale[1]);
        const double f = 1.0 + (rng.Uniform() < 0.5 ? -u : u);
        j.offset *= f;
        a.bone_scale[j.name] = f;
      }
    if (mo.sensor_offset_m > 0 || mo.sensor_rotation_deg > 0)
      for (auto& p : ms.sensors) {
        Rng rng(scene.seed, "morphology/sensor/" + std::to_string(p.station));
        Vec3 dir(rng.Normal(), rng.Normal(), rng.Normal()), axis(rng.Normal(), rng.Normal(), rng.Normal());
        dir = dir.norm() > 1e-12 ? Vec3(dir.normalized()) : Vec3::UnitX();
        axis = axis.norm() > 1e-12 ? Vec3(axis.normalized()) : Vec3::UnitZ();
        const Vec3 d = dir * (mo.sensor_offset_m * std::cbrt(rng.Uniform()));
        const double ang = rng.Uniform(0, mo.sensor_rotation_deg);
        p.segment_from_sensor = Rigid3((p.segment_from_sensor.rotation * Quat(Eigen::AngleAxisd(ang * M_PI / 180.0, axis))).normalized(),
                                       p.segment_from_sensor.translation + d);
        a.sensor_changes.push_back({p.station, d, ang});
      }
    const std::string note = "# TRUE actor of this session (closecap-synth actor.morphology, seed " + std::to_string(scene.seed) +
                             "): the nominal file with every bone scaled and the sensor placements perturbed.\n";
    a.skeleton_yaml = skeleton::FormatSkeletonYaml(sk, note + "# nominal: " + scene.actor.skeleton + "\n");
    a.marker_set_yaml = skeleton::FormatMarkerSetYaml(ms, note + "# nominal: " + scene.actor.marker_set + "\n");
  }
  CLOSECAP_ASSIGN_OR_RETURN(a.skeleton, skeleton::ParseSkeleton(a.skeleton_yaml, sk_path));
  CLOSECAP_ASSIGN_OR_RETURN(a.marker_set, skeleton::ParseMarkerSet(a.marker_set_yaml, ms_path));
  CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(a.skeleton, &a.marker_set));
  return a;
}

Rigid3 TakeObjectRestPose(const Mesh& mesh, double floor_z, const TakeObject& to) {
  if (to.rest_face != "side") return RestPose(mesh, floor_z, to.rest_xy_yaw);
  const Quat q = (Quat(Eigen::AngleAxisd(to.rest_xy_yaw[2] * M_PI / 180.0, Vec3::UnitZ())) *
                  Quat(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitX()))).normalized();
  double zmin = 1e300;
  for (const auto& v : mesh.vertices) zmin = std::min(zmin, (q * v).z());
  return Rigid3(q, Vec3(to.rest_xy_yaw[0], to.rest_xy_yaw[1], floor_z - zmin));
}

Status ResolveActor(Scene* scene) {
  if (scene->actor.skeleton.empty()) return Status::Ok();
  if (scene->actor.marker_set.empty()) return InvalidArgument("actor.skeleton needs actor.marker_set");
  auto ms = skeleton::LoadMarkerSet(Resolve(*scene, scene->actor.marker_set).string());
  if (!ms.ok()) return ms.status().WithContext("actor.marker_set");
  auto sk = skeleton::LoadSkeleton(Resolve(*scene, scene->actor.skeleton).string());
  if (!sk.ok()) return sk.status().WithContext("actor.skeleton");
  CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(*sk, &*ms).WithContext("actor.marker_set"));
  scene->actor.rig.clear();
  for (const auto& p : ms->sensors) scene->actor.rig[p.station] = p.name;
  return Status::Ok();
}

Result<TakeMotion> TakeMotion::Create(const Scene& scene, const TakeOptions& take,
                                      const std::map<std::string, Mesh>& meshes,
                                      const std::map<std::string, Rigid3>& object_from_marker) {
  TakeMotion m;
  if (!scene.actor.skeleton.empty() && !take.objects.empty()) {
    auto st = std::make_shared<ActorState>();
    CLOSECAP_ASSIGN_OR_RETURN(TrueActor actor, LoadTrueActor(scene));  // the TRUE actor (actor.morphology)
    st->skeleton = std::move(actor.skeleton);
    st->marker_set = std::move(actor.marker_set);
    CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(st->skeleton, &st->marker_set));
    st->full_body = scene.actor.kind == "full_body";
    if (take.two_hand && st->full_body)
      return InvalidArgument("take " + take.id + ": two_hand is only supported for a hands actor (the full body leans with one hand)");
    std::vector<skeleton::GraspObject> objs;
    for (const auto& to : take.objects) {
      const ObjectOptions& o = *scene.FindObject(to.id);
      Rigid3 sdf_from_mesh;
      skeleton::GraspObject g;
      g.name = o.id;
      g.signed_distance = ObjectSdf(o, &sdf_from_mesh);
      Rigid3 world_from_mesh = TakeObjectRestPose(meshes.at(o.id), scene.floor.center_m.z(), to);
      g.world_from_object = world_from_mesh * sdf_from_mesh.Inverse();
      g.grasp_center = o.kind == ObjectKind::kBottle ? Vec3(0, 0, -0.15 * o.size_m[1]) : Vec3::Zero();
      if (o.kind == ObjectKind::kPen) {
        // A pen lying on the table: pinched from above on its body, behind the cap;
        // the closing fingers stop on the table top too.
        g.pinch = true;
        g.pinch_axis = Vec3::UnitZ();
        g.grasp_center = Vec3(0, 0, -0.15 * o.size_m[1]);
        g.world_support = TableSdf(scene);
      }
      // The full-body actor reaches over the table from beside it: its hand keeps out of the table top.
      if (scene.actor.kind == "full_body") g.world_support = TableSdf(scene);
      st->sdf[o.id] = {g.signed_distance, sdf_from_mesh};
      objs.push_back(g);
    }
    const size_t n_grasps = take.two_hand ? 2 : 1;
    if (scene.actor.kind == "full_body")
      for (size_t a = 0; a < objs.size(); ++a)
        for (size_t b = 0; b < objs.size(); ++b) {
          if (a == b) continue;
          const skeleton::SignedDistanceFn f = objs[b].signed_distance;
          const Rigid3 object_from_world = objs[b].world_from_object.Inverse();
          objs[a].keep_clear.push_back([f, object_from_world](const Vec3& p) { return f(object_from_world * p); });
        }
    // The actor steps where the object is in reach (between both objects for a
    // two-hand take); a few deterministic stances and seeds are tried when the
    // generator finds a grasp out of reach or, with two hands, when the hands or
    // objects would collide.
    const double back[] = {0.32, 0.27, 0.37, 0.30, 0.24, 0.34, 0.29, 0.26};
    const double lateral[] = {0.12, 0.10, 0.14, 0.06, 0.16, 0.11, 0.08, 0.13};
    const int attempts = take.two_hand ? 8 : 5;
    Status last = Internal("no stance tried");
    bool done = false;
    for (int attempt = 0; attempt < attempts && !done; ++attempt) {
      Vec3 c = objs[0].world_from_object.translation;
      double lat = 0.0;
      if (take.two_hand) {
        c = 0.5 * (objs[0].world_from_object.translation + objs[1].world_from_object.translation);
      } else {
        const double side = take.objects[0].hand == "right" ? 1.0 : -1.0;  // actor faces -x: its right is +y
        lat = -side * lateral[attempt];
      }
      Vec3 stand(c.x() + back[attempt], c.y() + lat, scene.floor.center_m.z() - kTableHeightM);
      Rigid3 root = skeleton::StandingRootPose(st->skeleton, stand, -Vec3::UnitX(), Vec3::UnitZ());
      if (st->full_body) root = TableSideStance(scene, st->skeleton, c, take.objects[0].hand, attempt);
      st->grasps.clear();
      Status ok = Status::Ok();
      for (size_t gi = 0; gi < n_grasps && ok.ok(); ++gi) {
        const TakeObject& to = take.objects[gi];
        skeleton::MotionOptions mo;
        mo.seed = take.two_hand ? StreamKey(scene.seed, "actor/" + take.id + "/" + to.hand, attempt)
                                : StreamKey(scene.seed, "actor/" + take.id, attempt);
        mo.hand = to.hand == "right" ? "Right" : "Left";
        mo.full_body = st->full_body;
        // Beside the table the idle hands rest on its top (inside the field-calibration grid), not below it.
        mo.rest_hands_on_support = st->full_body;
        // The two arms are planned separately: no spine sway, which would move the other hand.
        if (take.two_hand) mo.idle_sway_deg = 0.0;
        // Fit the nominal ~8.2 s of phases (+-15 % jitter) into the take.
        double scale = take.duration_s / 8.6;
        for (double* d : {&mo.idle_s, &mo.reach_s, &mo.approach_s, &mo.grasp_s, &mo.lift_s, &mo.manipulate_s, &mo.place_s,
                          &mo.release_s, &mo.retreat_s, &mo.return_s, &mo.end_idle_s})
          *d *= scale;
        auto motion = skeleton::GenerateGraspMotion(st->skeleton, root, objs[gi], mo);
        if (!motion.ok()) {
          ok = motion.status();
          break;
        }
        if (st->full_body) {
          // From beside the table some stances end with the fingers closed short of
          // the object (its corner in the palm): another stance is tried instead.
          int touching = 0;
          for (const auto& c : motion->contacts) touching += c.touching;
          if (touching < 4) {
            ok = FailedPrecondition("object " + to.id + ": only " + std::to_string(touching) + " fingertips touch it");
            break;
          }
        }
        ActorState::Grasp g;
        g.object = to.id;
        g.hand = to.hand;
        g.sdf_from_mesh = st->sdf[to.id].second;
        g.motion = std::move(*motion);
        if (gi > 0) g.arm = st->skeleton.Subtree(st->skeleton.Find(mo.hand + "Shoulder"));
        st->grasps.push_back(std::move(g));
      }
      if (ok.ok() && take.two_hand) {
        m.actor_ = st;
        m.scene_ = &scene;
        m.take_ = take;
        m.object_from_marker_ = object_from_marker;
        ok = m.CheckTwoHandClearance(meshes);
        m.actor_.reset();
      }
      if (ok.ok()) done = true;
      else last = ok;
    }
    if (!done)
      return last.WithContext("take " + take.id + ": actor motion (" + std::to_string(attempts) + " stances tried)");
    m.actor_ = st;
  }
  m.scene_ = &scene;
  m.take_ = take;
  m.object_from_marker_ = object_from_marker;
  m.world_from_pelvis_ = ActorPelvis(scene);
  const Vec3 up = Vec3::UnitZ();
  Rng rng(scene.seed, "take_motion/" + take.id);
  for (const char* side : {"left", "right"}) {
    HandPlan h;
    h.side = side;
    double sgn = h.side == "left" ? 1.0 : -1.0;
    // Rest: in front of the pelvis, above the floor, palm down.
    Vec3 rest_pos = m.world_from_pelvis_ * Vec3(0.3, sgn * 0.22, 0.0);
    rest_pos.z() = scene.floor.center_m.z() + 0.18;
    Vec3 fwd = m.world_from_pelvis_.rotation * Vec3::UnitX();
    h.rest = FromAxes(fwd, -up, rest_pos);
    for (const auto& to : take.objects) {
      if (to.hand != h.side) continue;
      const Mesh& mesh = meshes.at(to.id);
      h.object = to.id;
      h.world_from_object_rest = TakeObjectRestPose(mesh, scene.floor.center_m.z(), to);
      double zmin = 1e9, zmax = -1e9, r = 0;
      for (const auto& v : mesh.vertices) {
        zmin = std::min(zmin, v.z());
        zmax = std::max(zmax, v.z());
        r = std::max(r, std::hypot(v.x(), v.y()));
      }
      Vec3 centre = h.world_from_object_rest * Vec3(0, 0, 0.5 * (zmin + zmax));
      Vec3 approach = centre - rest_pos;
      approach.z() = 0;
      approach.normalize();
      if (zmax - zmin < 0.04) {  // flat object (a pen lying down): grasp from above
        h.object_radius = 0.5 * (zmax - zmin);
        Vec3 palm = centre + up * (0.5 * (zmax - zmin) + 0.015);
        h.grasp = FromAxes(approach, -up, palm);
        h.pre = FromAxes(approach, -up, palm + up * 0.06);
      } else {  // side grasp at 45 % of the height
        h.object_radius = std::min(r, 0.05);
        Vec3 c = h.world_from_object_rest * Vec3(0, 0, zmin + 0.45 * (zmax - zmin));
        Vec3 palm = c - approach * (h.object_radius + 0.015);
        Vec3 fingers = up.cross(approach) * (-sgn);
        h.grasp = FromAxes(fingers, approach, palm);
        h.pre = FromAxes(fingers, approach, palm - approach * 0.06 + up * 0.02);
      }
      h.hand_from_object = h.grasp.Inverse() * h.world_from_object_rest;
      h.place_offset = Vec3(rng.Uniform(-0.06, 0.06), rng.Uniform(-0.06, 0.06), 0.0);
      break;
    }
    m.hands_.push_back(h);
  }
  for (const auto& to : take.objects) {
    if (m.actor_) {
      bool held = false;
      for (const auto& g : m.actor_->grasps) held |= g.object == to.id;
      if (!held) m.object_rest_[to.id] = TakeObjectRestPose(meshes.at(to.id), scene.floor.center_m.z(), to);
      continue;
    }
    bool held = false;
    for (const auto& h : m.hands_) held |= h.object == to.id;
    if (!held) m.object_rest_[to.id] = TakeObjectRestPose(meshes.at(to.id), scene.floor.center_m.z(), to);
  }
  return m;
}

Rigid3 TakeMotion::HandAt(const HandPlan& h, double u, double* aperture, Rigid3* world_from_object) const {
  *aperture = 1.0;
  const Vec3 up = Vec3::UnitZ();
  if (h.object.empty()) {  // idle hand: small, slow drift
    double s = std::sin(2 * M_PI * 0.3 * u * take_.duration_s);
    return Rigid3(h.rest.rotation, h.rest.translation + Vec3(0.01 * s, 0.008 * s, 0.01 * std::sin(2 * M_PI * 0.2 * u * take_.duration_s)));
  }
  Rigid3 lift(h.grasp.rotation, h.grasp.translation + up * 0.15);
  Vec3 tilt_axis = h.grasp.rotation * Vec3::UnitX();
  Quat tilt(Eigen::AngleAxisd((h.side == "left" ? 1 : -1) * 0.8, tilt_axis));
  Rigid3 tilted(tilt * lift.rotation, lift.translation);
  Rigid3 moved(lift.rotation, lift.translation + h.place_offset);
  Rigid3 placed(h.grasp.rotation, h.grasp.translation + h.place_offset);
  Rigid3 placed_pre(h.pre.rotation, h.pre.translation + h.place_offset);
  Rigid3 rest2(h.rest.rotation, h.rest.translation + h.place_offset * 0.5);
  struct Key { double u; Rigid3 pose; };
  const Key keys[] = {{0.0, h.rest}, {0.12, h.rest}, {0.32, h.pre}, {0.40, h.grasp}, {0.47, h.grasp},
                      {0.56, lift},  {0.66, tilted}, {0.74, moved}, {0.82, placed}, {0.88, placed},
                      {0.93, placed_pre}, {1.0, rest2}};
  Rigid3 pose = keys[0].pose;
  for (size_t i = 0; i + 1 < std::size(keys); ++i)
    if (u >= keys[i].u && u <= keys[i + 1].u) {
      pose = Lerp(keys[i].pose, keys[i + 1].pose, (u - keys[i].u) / (keys[i + 1].u - keys[i].u));
      break;
    }
  if (u > 1.0) pose = keys[std::size(keys) - 1].pose;
  if (u < 0.40) *aperture = 1.0;
  else if (u < 0.47) *aperture = 1.0 - Smooth((u - 0.40) / 0.07);
  else if (u < 0.82) *aperture = 0.0;
  else if (u < 0.88) *aperture = Smooth((u - 0.82) / 0.06);
  if (u < 0.47) *world_from_object = h.world_from_object_rest;
  else if (u < 0.82) *world_from_object = pose * h.hand_from_object;
  else *world_from_object = Rigid3(h.world_from_object_rest.rotation, h.world_from_object_rest.translation + h.place_offset);
  return pose;
}

MotionSample TakeMotion::At(double t) const {
  MotionSample s;
  if (actor_) {
    const auto& sk = actor_->skeleton;
    skeleton::JointAngles angles;
    for (size_t gi = 0; gi < actor_->grasps.size(); ++gi) {
      const auto& g = actor_->grasps[gi];
      const auto& fr = g.motion.frames;
      double fi = std::clamp(t * g.motion.rate_hz, 0.0, static_cast<double>(fr.size() - 1));
      size_t i0 = static_cast<size_t>(fi), i1 = std::min(i0 + 1, fr.size() - 1);
      double a = fi - i0;
      if (gi == 0) {
        angles = fr[i0].angles;
        for (size_t j = 0; j < angles.size(); ++j) angles[j] = (1 - a) * fr[i0].angles[j] + a * fr[i1].angles[j];
        s.world_from_root = Interpolate(fr[i0].world_from_root, fr[i1].world_from_root, a);
      } else {
        for (int j : g.arm) angles[j] = (1 - a) * fr[i0].angles[j] + a * fr[i1].angles[j];
      }
      s.world_from_object[g.object] = Interpolate(fr[i0].world_from_object, fr[i1].world_from_object, a) * g.sdf_from_mesh;
    }
    s.has_root = true;
    s.world_from_joint = skeleton::ForwardKinematics(sk, s.world_from_root, angles);
    auto poses = skeleton::SensorPoses(actor_->marker_set, s.world_from_joint);
    for (size_t k = 0; k < poses.size(); ++k) s.world_from_sensor[actor_->marker_set.sensors[k].station] = poses[k];
    for (size_t j = 0; j < sk.joints.size(); ++j)
      for (int ax = 0; ax < 3; ++ax)
        if (sk.joints[j].IsFree(ax)) s.joints[sk.joints[j].name + "_" + "xyz"[ax]] = angles[j][ax];
    for (const auto& [id, pose] : object_rest_) s.world_from_object[id] = pose;
    for (const auto& [id, pose] : s.world_from_object)
      s.world_from_sensor[scene_->FindObject(id)->station] = pose * object_from_marker_.at(id);
    return s;
  }
  const double u = t / take_.duration_s;
  std::map<std::string, Rigid3> hand_pose;
  std::map<std::string, double> aperture;
  for (const auto& h : hands_) {
    double a = 1;
    Rigid3 obj;
    hand_pose[h.side] = HandAt(h, u, &a, &obj);
    aperture[h.side] = a;
    if (!h.object.empty()) s.world_from_object[h.object] = obj;
    s.joints[h.side + "_grasp_aperture"] = a;
  }
  for (const auto& [id, pose] : object_rest_) s.world_from_object[id] = pose;
  // Pelvis: sway, and lean towards the reaching hands.
  double lean = 0;
  for (const auto& h : hands_)
    if (!h.object.empty()) lean = std::max(lean, 0.25 * std::sin(M_PI * std::clamp((u - 0.12) / 0.8, 0.0, 1.0)));
  Rigid3 pelvis = world_from_pelvis_ *
                  Rigid3(Quat(Eigen::AngleAxisd(lean, Vec3::UnitY())) * Quat(Eigen::AngleAxisd(0.03 * std::sin(2.1 * t), Vec3::UnitZ())),
                         Vec3(0.01 * std::sin(1.3 * t), 0.01 * std::sin(0.9 * t), 0));
  s.joints["pelvis_lean"] = lean;
  for (const auto& [station, role] : scene_->actor.rig) {
    if (IsHandRole(role)) {
      std::string side = Has(role, "left") ? "left" : "right";
      const HandPlan* hp = nullptr;
      for (const auto& h : hands_) if (h.side == side) hp = &h;
      double sgn = side == "left" ? 1.0 : -1.0;
      s.world_from_sensor[station] = hand_pose[side] * HandSensorOffset(role, sgn, aperture[side], hp ? hp->object_radius : 0.03);
    } else {
      s.world_from_sensor[station] = pelvis * Rigid3(Quat::Identity(), BodyOffset(role, scene_->actor.height_m));
    }
  }
  for (const auto& [id, pose] : s.world_from_object) {
    const ObjectOptions* o = scene_->FindObject(id);
    s.world_from_sensor[o->station] = pose * object_from_marker_.at(id);
  }
  return s;
}

const skeleton::Skeleton* TakeMotion::ActorSkeleton() const { return actor_ ? &actor_->skeleton : nullptr; }

bool TakeMotion::FullBody() const { return actor_ && actor_->full_body; }

std::vector<GraspReport> TakeMotion::Grasps() const {
  std::vector<GraspReport> out;
  if (!actor_) return out;
  for (const auto& g : actor_->grasps) {
    GraspReport r;
    r.hand = g.hand;
    r.object = g.object;
    r.manipulation_scale = g.motion.manipulation_scale;
    skeleton::MotionPhase prev = skeleton::MotionPhase::kStep;
    for (size_t i = 0; i < g.motion.frames.size(); ++i) {
      const auto& f = g.motion.frames[i];
      if (i == 0 || f.phase != prev) r.phases.push_back({skeleton::MotionPhaseName(f.phase), f.time_s});
      prev = f.phase;
    }
    for (const auto& c : g.motion.contacts) r.contacts.push_back({c.tip, c.closure, c.signed_distance_m, c.touching});
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<std::function<double(const Vec3&)>> TakeMotion::Obstacles(const MotionSample& s) const {
  std::vector<std::function<double(const Vec3&)>> out;
  if (!actor_) return out;
  for (const auto& [id, pose] : s.world_from_object) {
    auto it = actor_->sdf.find(id);
    if (it == actor_->sdf.end()) continue;
    const Rigid3 object_from_world = (pose * it->second.second.Inverse()).Inverse();
    const skeleton::SignedDistanceFn f = it->second.first;
    out.push_back([f, object_from_world](const Vec3& p) { return f(object_from_world * p); });
  }
  return out;
}

Status TakeMotion::CheckTwoHandClearance(const std::map<std::string, Mesh>& meshes) const {
  const auto& sk = actor_->skeleton;
  double t_end = 0;
  for (const auto& g : actor_->grasps) t_end = std::max(t_end, g.motion.frames.back().time_s);
  t_end = std::min(t_end, take_.duration_s);
  const int lh = sk.Find("LeftHand"), rh = sk.Find("RightHand");
  for (double t = 0; t <= t_end; t += 1.0 / 60) {
    MotionSample s = At(t);
    auto obstacles = Obstacles(s);
    std::vector<std::string> ids;
    for (const auto& [id, p] : s.world_from_object) ids.push_back(id);
    // Objects apart (every 3rd vertex of each against the other's signed distance).
    for (size_t a = 0; a < ids.size(); ++a)
      for (size_t b = 0; b < ids.size(); ++b) {
        if (a == b || b >= obstacles.size()) continue;
        const Mesh& ma = meshes.at(ids[a]);
        const Rigid3& pa = s.world_from_object.at(ids[a]);
        for (size_t v = 0; v < ma.vertices.size(); v += 3)
          if (obstacles[b](pa * ma.vertices[v]) < 0.01)
            return FailedPrecondition("objects " + ids[a] + " and " + ids[b] + " come within 10 mm at t = " +
                                      std::to_string(t) + " s");
      }
    if (lh >= 0 && rh >= 0 && (s.world_from_joint[lh].translation - s.world_from_joint[rh].translation).norm() < 0.15)
      return FailedPrecondition("the hands come within 150 mm at t = " + std::to_string(t) + " s");
    // Each hand keeps off the object of the other hand.
    for (const auto& g : actor_->grasps) {
      const std::string other_hand = g.hand == "left" ? "Right" : "Left";
      const int oh = sk.Find(other_hand + "Hand");
      auto it = std::find(ids.begin(), ids.end(), g.object);
      if (oh < 0 || it == ids.end()) continue;
      const auto& f = obstacles[it - ids.begin()];
      for (int j : sk.Subtree(oh))
        if (f(s.world_from_joint[j].translation) < 0.03)
          return FailedPrecondition("the " + other_hand + " hand comes within 30 mm of " + g.object + " at t = " +
                                    std::to_string(t) + " s");
    }
  }
  return Status::Ok();
}

}  // namespace closecap::synth
