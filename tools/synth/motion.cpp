#include "tools/synth/motion.h"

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
  skeleton::Motion motion;
  std::string object;          // the grasped object
  Rigid3 sdf_from_mesh;        // generator's object frame <- mesh frame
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
    case ObjectKind::kPen:  // along x, origin on the axis: cylinder axis z <- pen x
      *sdf_from_mesh = Rigid3(Quat(Eigen::AngleAxisd(-M_PI / 2, Vec3::UnitY())), Vec3::Zero());
      return skeleton::CylinderSdf(1.25 * s[0], s[1] / 2);
    case ObjectKind::kBox:
      *sdf_from_mesh = Rigid3(Quat::Identity(), Vec3(0, 0, -s[2] / 2));
      return skeleton::BoxSdf(Vec3(s[0] / 2, s[1] / 2, s[2] / 2));
  }
  return skeleton::SphereSdf(0.03);
}

constexpr double kTableHeightM = 0.95;  // the scene's floor is a table top this high above the ground

}  // namespace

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
    CLOSECAP_ASSIGN_OR_RETURN(st->skeleton, skeleton::LoadSkeleton(Resolve(scene, scene.actor.skeleton).string()));
    CLOSECAP_ASSIGN_OR_RETURN(st->marker_set, skeleton::LoadMarkerSet(Resolve(scene, scene.actor.marker_set).string()));
    CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(st->skeleton, &st->marker_set));
    const TakeObject& to = take.objects[0];
    const ObjectOptions& o = *scene.FindObject(to.id);
    st->object = to.id;
    skeleton::GraspObject g;
    g.name = o.id;
    g.signed_distance = ObjectSdf(o, &st->sdf_from_mesh);
    Rigid3 world_from_mesh = RestPose(meshes.at(o.id), scene.floor.center_m.z(), to.rest_xy_yaw);
    g.world_from_object = world_from_mesh * st->sdf_from_mesh.Inverse();
    g.grasp_center = o.kind == ObjectKind::kBottle ? Vec3(0, 0, -0.15 * o.size_m[1]) : Vec3::Zero();
    const double side = to.hand == "right" ? 1.0 : -1.0;  // actor faces -x: its right is +y
    Vec3 c = g.world_from_object.translation;
    // The actor steps where the object is in reach; a few deterministic
    // stances are tried when the generator finds the grasp out of reach.
    const double back[] = {0.32, 0.27, 0.37, 0.30, 0.24};
    const double lateral[] = {0.12, 0.10, 0.14, 0.06, 0.16};
    Result<skeleton::Motion> motion = Internal("no stance tried");
    for (int attempt = 0; attempt < 5; ++attempt) {
      Vec3 stand(c.x() + back[attempt], c.y() - side * lateral[attempt], scene.floor.center_m.z() - kTableHeightM);
      Rigid3 root = skeleton::StandingRootPose(st->skeleton, stand, -Vec3::UnitX(), Vec3::UnitZ());
      skeleton::MotionOptions mo;
      mo.seed = StreamKey(scene.seed, "actor/" + take.id, attempt);
      mo.hand = to.hand == "right" ? "Right" : "Left";
      mo.full_body = scene.actor.kind == "full_body";
      // Fit the nominal ~8.2 s of phases (+-15 % jitter) into the take.
      double scale = take.duration_s / 8.6;
      for (double* d : {&mo.idle_s, &mo.reach_s, &mo.approach_s, &mo.grasp_s, &mo.lift_s, &mo.manipulate_s, &mo.place_s,
                        &mo.release_s, &mo.retreat_s, &mo.return_s, &mo.end_idle_s})
        *d *= scale;
      motion = skeleton::GenerateGraspMotion(st->skeleton, root, g, mo);
      if (motion.ok()) break;
    }
    if (!motion.ok()) return motion.status().WithContext("take " + take.id + ": actor motion (5 stances tried)");
    st->motion = std::move(*motion);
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
      h.world_from_object_rest = RestPose(mesh, scene.floor.center_m.z(), to.rest_xy_yaw);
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
      if (to.id != m.actor_->object) m.object_rest_[to.id] = RestPose(meshes.at(to.id), scene.floor.center_m.z(), to.rest_xy_yaw);
      continue;
    }
    bool held = false;
    for (const auto& h : m.hands_) held |= h.object == to.id;
    if (!held) m.object_rest_[to.id] = RestPose(meshes.at(to.id), scene.floor.center_m.z(), to.rest_xy_yaw);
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
    const auto& fr = actor_->motion.frames;
    double fi = std::clamp(t * actor_->motion.rate_hz, 0.0, static_cast<double>(fr.size() - 1));
    size_t i0 = static_cast<size_t>(fi), i1 = std::min(i0 + 1, fr.size() - 1);
    double a = fi - i0;
    skeleton::JointAngles angles = fr[i0].angles;
    for (size_t j = 0; j < angles.size(); ++j) angles[j] = (1 - a) * fr[i0].angles[j] + a * fr[i1].angles[j];
    Rigid3 root = Interpolate(fr[i0].world_from_root, fr[i1].world_from_root, a);
    s.has_root = true;
    s.world_from_root = root;
    auto joints = skeleton::ForwardKinematics(actor_->skeleton, root, angles);
    auto poses = skeleton::SensorPoses(actor_->marker_set, joints);
    for (size_t k = 0; k < poses.size(); ++k) s.world_from_sensor[actor_->marker_set.sensors[k].station] = poses[k];
    s.world_from_object[actor_->object] =
        Interpolate(fr[i0].world_from_object, fr[i1].world_from_object, a) * actor_->sdf_from_mesh;
    const auto& sk = actor_->skeleton;
    for (size_t j = 0; j < sk.joints.size(); ++j)
      for (int ax = 0; ax < 3; ++ax)
        if (sk.joints[j].IsFree(ax)) s.joints[sk.joints[j].name + "_" + "xyz"[ax]] = angles[j][ax];
    for (const auto& to : take_.objects)
      if (to.id != actor_->object) s.world_from_object[to.id] = object_rest_.at(to.id);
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

}  // namespace closecap::synth
