#include "tools/synth/motion.h"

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

Result<TakeMotion> TakeMotion::Create(const Scene& scene, const TakeOptions& take,
                                      const std::map<std::string, Mesh>& meshes,
                                      const std::map<std::string, Rigid3>& object_from_marker) {
  TakeMotion m;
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
