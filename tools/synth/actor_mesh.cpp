#include "tools/synth/actor_mesh.h"

#include <cmath>
#include <string>

namespace closecap::synth {

namespace {

bool Has(const std::string& s, const char* w) { return s.find(w) != std::string::npos; }

// Finger type of a hand joint name, -1 when it is not a finger joint.
int FingerOf(const std::string& n) {
  if (!Has(n, "Hand")) return -1;
  const char* names[] = {"Thumb", "Index", "Middle", "Ring", "Pinky"};
  for (int f = 0; f < 5; ++f)
    if (Has(n, names[f])) return f;
  return -1;
}

// Radius of a finger at a joint: proximal..tip per finger (adult hand; real
// fingers are 16-22 mm thick at the base, 14-17 mm at the tip).
double FingerRadius(int finger, int level) {
  static const double r[5][4] = {{0.0115, 0.0105, 0.0095, 0.009},
                                 {0.0095, 0.009, 0.0085, 0.008},
                                 {0.0095, 0.009, 0.0085, 0.0082},
                                 {0.009, 0.0085, 0.008, 0.0078},
                                 {0.008, 0.0075, 0.0072, 0.007}};
  return r[finger][std::clamp(level, 0, 3)];
}

// Level of a finger joint: 1, 2, 3 from the name, 4 for the tip end site.
int FingerLevel(const std::string& n) {
  if (Has(n, "Tip")) return 3;
  for (int k = 1; k <= 3; ++k)
    if (n.back() == static_cast<char>('0' + k)) return k - 1;
  return 0;
}

struct Capsule {
  Vec3 a, b;
  double ra = 0, rb = 0;
  bool hand = false;  // part of a hand: checked against the obstacles
  std::string name;
};

void AddCapsule(const Capsule& c, int segments, const std::array<uint8_t, 3>& rgb, Mesh* m) {
  Vec3 d = c.b - c.a;
  double len = d.norm();
  Vec3 axis = len > 1e-9 ? Vec3(d / len) : Vec3(Vec3::UnitZ());
  Vec3 u = axis.unitOrthogonal(), v = axis.cross(u);
  const int half = std::max(2, segments / 4);  // latitude rings per hemisphere
  const int base = static_cast<int>(m->vertices.size());
  // Rings from the pole at a (-axis) to the pole at b (+axis); the poles are rings too (collapsed).
  std::vector<std::pair<Vec3, double>> rings;  // centre, radius
  for (int k = 0; k <= half; ++k) {
    double phi = M_PI / 2 * k / half;  // 0 at the pole, pi/2 at the equator
    rings.push_back({c.a - axis * c.ra * std::cos(phi), c.ra * std::sin(phi)});
  }
  for (int k = 0; k <= half; ++k) {
    double phi = M_PI / 2 * (half - k) / half;
    rings.push_back({c.b + axis * c.rb * std::cos(phi), c.rb * std::sin(phi)});
  }
  for (const auto& [centre, r] : rings)
    for (int s = 0; s < segments; ++s) {
      double a = 2 * M_PI * s / segments;
      m->vertices.push_back(centre + r * (std::cos(a) * u + std::sin(a) * v));
      m->colors.push_back(rgb);
    }
  for (size_t k = 0; k + 1 < rings.size(); ++k)
    for (int s = 0; s < segments; ++s) {
      int i0 = base + static_cast<int>(k) * segments + s, i1 = base + static_cast<int>(k) * segments + (s + 1) % segments;
      int j0 = i0 + segments, j1 = i1 + segments;
      m->faces.push_back({i0, j1, j0});
      m->faces.push_back({i0, i1, j1});
    }
}

void AddBox(const Rigid3& world_from_box, const Vec3& lo, const Vec3& hi, const std::array<uint8_t, 3>& rgb, Mesh* m) {
  const int base = static_cast<int>(m->vertices.size());
  for (int i = 0; i < 8; ++i) {
    Vec3 p((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(), (i & 4) ? hi.z() : lo.z());
    m->vertices.push_back(world_from_box * p);
    m->colors.push_back(rgb);
  }
  const int q[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : q) {
    m->faces.push_back({base + f[0], base + f[1], base + f[2]});
    m->faces.push_back({base + f[0], base + f[2], base + f[3]});
  }
}

Vec3 Gradient(const WorldSdf& f, const Vec3& p) {
  const double h = 1e-5;
  Vec3 g(f(p + Vec3(h, 0, 0)) - f(p - Vec3(h, 0, 0)), f(p + Vec3(0, h, 0)) - f(p - Vec3(0, h, 0)),
         f(p + Vec3(0, 0, h)) - f(p - Vec3(0, 0, h)));
  double n = g.norm();
  return n > 1e-12 ? Vec3(g / n) : Vec3(Vec3::UnitZ());
}

// Moves a sphere (p, r) out of every obstacle until it only touches it.
Vec3 PushOut(const std::vector<WorldSdf>& obstacles, Vec3 p, double r) {
  for (int iter = 0; iter < 4; ++iter) {
    bool moved = false;
    for (const auto& f : obstacles) {
      double s = f(p);
      if (s < r - 1e-5) {
        p += (r - s) * Gradient(f, p);
        moved = true;
      }
    }
    if (!moved) break;
  }
  return p;
}

}  // namespace

Status ActorMeshOptions::Check() const {
  if (segments < 6 || segments > 64) return InvalidArgument("ActorMeshOptions.segments must be in [6, 64]");
  return Status::Ok();
}

Mesh BuildActorMesh(const skeleton::Skeleton& sk, const std::vector<Rigid3>& world_from_joint,
                    const std::vector<WorldSdf>& obstacles, const ActorMeshOptions& opt, ActorMeshReport* report) {
  Mesh m;
  ActorMeshReport rep;
  std::vector<Capsule> caps;
  auto pos = [&](int j) { return world_from_joint[j].translation; };
  auto find = [&](const std::string& n) { return sk.Find(n); };
  auto add = [&](const std::string& from, const std::string& to, double ra, double rb) {
    int a = find(from), b = find(to);
    if (a >= 0 && b >= 0) caps.push_back({pos(a), pos(b), ra, rb, false});
  };
  for (const char* side : {"Left", "Right"}) {
    const std::string s = side;
    const int hand = find(s + "Hand");
    if (hand < 0) continue;
    add(s + "Arm", s + "ForeArm", 0.045, 0.037);
    add(s + "ForeArm", s + "Hand", 0.036, 0.027);
    if (opt.full_body) add(s + "Shoulder", s + "Arm", 0.05, 0.047);
    // Fingers: joint positions pushed out of the obstacles (same radius at a
    // shared joint, so consecutive phalanges stay joined).
    Vec3 mcp = Vec3::Zero();
    double zmin = 1e9, zmax = -1e9;
    int n_mcp = 0;
    for (int j : sk.Subtree(hand)) {
      const auto& J = sk.joints[j];
      const int f = FingerOf(J.name);
      if (f < 0 || J.parent < 0) continue;
      const std::string& pn = sk.joints[J.parent].name;
      if (J.parent == hand && f > 0) {  // knuckle: the palm box covers the metacarpal
        mcp += J.offset;
        zmin = std::min(zmin, J.offset.z());
        zmax = std::max(zmax, J.offset.z());
        ++n_mcp;
        continue;
      }
      const int la = J.parent == hand ? 0 : FingerLevel(pn), lb = FingerLevel(J.name);
      double ra = J.parent == hand ? 0.013 : FingerRadius(f, la), rb = FingerRadius(f, lb);
      Vec3 a = pos(J.parent), b = pos(j);
      if (J.end_site) b -= rb * (b - a).normalized();  // the cap ends on the fingertip
      // Pushed in pieces (halved where the middle still intrudes), so a phalanx
      // bends along a curved surface or an edge instead of cutting through it.
      std::function<void(const Vec3&, double, const Vec3&, double, int)> piece =
          [&](const Vec3& p, double rp, const Vec3& q, double rq, int depth) {
            const Vec3 mid = 0.5 * (p + q);
            const double rm = 0.5 * (rp + rq);
            const Vec3 mid2 = PushOut(obstacles, mid, rm);
            bool intrudes = (mid2 - mid).norm() > 2e-4;
            for (double u : {0.25, 0.75}) {
              const Vec3 x = p + u * (q - p);
              intrudes |= (PushOut(obstacles, x, rp + u * (rq - rp)) - x).norm() > 2e-4;
            }
            if (depth < 5 && intrudes) {
              rep.max_push_m = std::max(rep.max_push_m, (mid2 - mid).norm());
              piece(p, rp, mid2, rm, depth + 1);
              piece(mid2, rm, q, rq, depth + 1);
            } else {
              caps.push_back({p, q, rp, rq, true, pn + "-" + J.name});
            }
          };
      const Vec3 a2 = J.parent == hand ? a : PushOut(obstacles, a, ra);
      const Vec3 b2 = PushOut(obstacles, b, rb);
      rep.max_push_m = std::max({rep.max_push_m, (a2 - a).norm(), (b2 - b).norm()});
      piece(a2, ra, b2, rb, 0);
    }
    if (n_mcp > 0) {  // palm: from the wrist to the knuckles, palm surface at y = -0.017 (the generator's palm point)
      mcp /= n_mcp;
      double x0 = std::min(0.0, mcp.x()) - (mcp.x() < 0 ? 0.0 : 0.005), x1 = std::max(0.0, mcp.x()) + (mcp.x() < 0 ? 0.005 : 0.0);
      Vec3 lo(x0, -0.017, zmin - 0.009), hi(x1, 0.012, zmax + 0.009);
      AddBox(world_from_joint[hand], lo, hi, opt.skin_rgb, &m);
      for (int ix = 0; ix <= 4; ++ix)
        for (int iz = 0; iz <= 4; ++iz) {
          Vec3 p = world_from_joint[hand] * Vec3(lo.x() + (hi.x() - lo.x()) * ix / 4, lo.y(), lo.z() + (hi.z() - lo.z()) * iz / 4);
          for (const auto& f : obstacles)
            if (-f(p) > rep.max_penetration_m) {
              rep.max_penetration_m = -f(p);
              rep.worst_part = s + "Hand palm";
            }
        }
    }
  }
  if (opt.full_body) {
    add("Hips", "Spine", 0.14, 0.135);
    add("Spine", "Spine1", 0.135, 0.14);
    add("Spine1", "Neck", 0.14, 0.06);
    add("Neck", "Head", 0.055, 0.055);
    int head = find("Head"), top = find("HeadTop");
    if (head >= 0 && top >= 0) {
      Vec3 c = pos(head) + 0.5 * (pos(top) - pos(head));
      caps.push_back({c, c, 0.095, 0.095, false});
    }
    add("LeftUpLeg", "RightUpLeg", 0.11, 0.11);
    for (const char* side : {"Left", "Right"}) {
      const std::string s = side;
      add(s + "UpLeg", s + "Leg", 0.08, 0.055);
      add(s + "Leg", s + "Foot", 0.05, 0.04);
      add(s + "Foot", s + "ToeEnd", 0.04, 0.03);
    }
  }
  for (const Capsule& c : caps) {
    AddCapsule(c, opt.segments, opt.skin_rgb, &m);
    if (!c.hand) continue;
    for (int k = 0; k <= 8; ++k) {
      double u = k / 8.0;
      Vec3 p = c.a + u * (c.b - c.a);
      double r = c.ra + u * (c.rb - c.ra);
      for (const auto& f : obstacles)
        if (r - f(p) > rep.max_penetration_m) {
          rep.max_penetration_m = r - f(p);
          rep.worst_part = c.name;
        }
    }
  }
  if (report) *report = rep;
  return m;
}

}  // namespace closecap::synth
