#include "tools/synth/mesh.h"

#include <cstdio>

namespace closecap::synth {

void Mesh::Append(const Mesh& o) {
  int base = static_cast<int>(vertices.size());
  vertices.insert(vertices.end(), o.vertices.begin(), o.vertices.end());
  colors.insert(colors.end(), o.colors.begin(), o.colors.end());
  for (const auto& f : o.faces) faces.push_back({f[0] + base, f[1] + base, f[2] + base});
}

double Mesh::MinZ() const {
  double m = 1e300;
  for (const auto& v : vertices) m = std::min(m, v.z());
  return m;
}

namespace {

constexpr int kSegments = 40;

std::array<uint8_t, 3> Rgb(const std::array<int, 3>& c) {
  return {static_cast<uint8_t>(std::clamp(c[0], 0, 255)), static_cast<uint8_t>(std::clamp(c[1], 0, 255)),
          static_cast<uint8_t>(std::clamp(c[2], 0, 255))};
}

// Surface of revolution about z of the profile (r, z), r >= 0, listed bottom
// to top along the outside. Ends with r = 0 are closed by the profile itself.
Mesh Lathe(const std::vector<std::array<double, 2>>& profile, const std::array<uint8_t, 3>& color) {
  Mesh m;
  const int n = static_cast<int>(profile.size());
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < kSegments; ++k) {
      double a = 2.0 * M_PI * k / kSegments;
      m.vertices.emplace_back(profile[i][0] * std::cos(a), profile[i][0] * std::sin(a), profile[i][1]);
      m.colors.push_back(color);
    }
  for (int i = 0; i + 1 < n; ++i)
    for (int k = 0; k < kSegments; ++k) {
      int k1 = (k + 1) % kSegments;
      int a = i * kSegments + k, b = i * kSegments + k1, c = (i + 1) * kSegments + k1, d = (i + 1) * kSegments + k;
      m.faces.push_back({a, b, c});
      m.faces.push_back({a, c, d});
    }
  return m;
}

Mesh BoxMesh(const Vec3& lo, const Vec3& hi, const std::array<uint8_t, 3>& color) {
  Mesh m;
  for (int i = 0; i < 8; ++i) {
    m.vertices.emplace_back((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(), (i & 4) ? hi.z() : lo.z());
    m.colors.push_back(color);
  }
  const int q[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : q) {
    m.faces.push_back({f[0], f[1], f[2]});
    m.faces.push_back({f[0], f[2], f[3]});
  }
  return m;
}

// Lathe profile about z turned to lie along +x (z -> x).
Mesh AlongX(Mesh m) {
  for (auto& v : m.vertices) v = Vec3(v.z(), v.y(), -v.x());
  return m;
}

}  // namespace

Mesh MakeObjectMesh(const ObjectOptions& o) {
  const auto body = Rgb(o.color_rgb), cap = Rgb(o.cap_color_rgb);
  Mesh m;
  switch (o.kind) {
    case ObjectKind::kBottle: {
      double r = o.size_m[0], h = o.size_m[1], ch = o.size_m[2];
      double neck = 0.38 * r;
      m = Lathe({{0, 0}, {r, 0}, {r, 0.62 * h}, {0.8 * r, 0.8 * h}, {neck, 0.92 * h}, {neck, h}, {0, h}}, body);
      m.Append(Lathe({{0, h - 0.15 * ch}, {neck * 1.22, h - 0.15 * ch}, {neck * 1.22, h + 0.85 * ch}, {0, h + 0.85 * ch}}, cap));
      break;
    }
    case ObjectKind::kCup: {
      double r = o.size_m[0], h = o.size_m[1], w = o.size_m[2];
      m = Lathe({{0, w}, {r - w, w}, {r - w, h}, {r, h}, {r, 0}, {0, 0}}, body);
      // Lathe orients faces by profile order; this profile runs inside-out, which
      // only matters for PLY viewers (the renderer is two-sided).
      // Handle: a bent tube approximated by boxes on the +x side.
      const int n = 8;
      for (int i = 0; i < n; ++i) {
        double a0 = -M_PI / 2 + M_PI * i / n, a1 = -M_PI / 2 + M_PI * (i + 1) / n;
        double rr = 0.28 * h;
        Vec3 c0(r + rr * std::cos(a0) * 0.8, 0, 0.5 * h + rr * std::sin(a0));
        Vec3 c1(r + rr * std::cos(a1) * 0.8, 0, 0.5 * h + rr * std::sin(a1));
        Vec3 lo = c0.cwiseMin(c1) - Vec3(w, 0.9 * w, w) * 0.7, hi = c0.cwiseMax(c1) + Vec3(w, 0.9 * w, w) * 0.7;
        m.Append(BoxMesh(lo, hi, body));
      }
      break;
    }
    case ObjectKind::kPen: {
      double r = o.size_m[0], len = o.size_m[1], cl = o.size_m[2];
      double x0 = -len / 2, x1 = len / 2;
      // Body from the back end (x0) to the tip (x1); the cap covers the tip.
      Mesh b = Lathe({{0, x0}, {r, x0}, {r, x1 - 0.12 * len}, {0.35 * r, x1}, {0, x1}}, body);
      m = AlongX(b);
      Mesh c = Lathe({{0, x1 - cl}, {1.25 * r, x1 - cl}, {1.25 * r, x1 + 0.01 * len}, {0, x1 + 0.01 * len}}, cap);
      m.Append(AlongX(c));
      m.Append(BoxMesh(Vec3(x1 - 0.9 * cl, -0.3 * r, 1.2 * r), Vec3(x1 - 0.25 * cl, 0.3 * r, 1.7 * r), cap));
      break;
    }
    case ObjectKind::kBox: {
      double a = o.size_m[0], b = o.size_m[1], c = o.size_m[2];
      m = BoxMesh(Vec3(-a / 2, -b / 2, 0), Vec3(a / 2, b / 2, c), body);
      // A darker band so the box's yaw is visible in colour images.
      std::array<uint8_t, 3> band = {static_cast<uint8_t>(body[0] / 2), static_cast<uint8_t>(body[1] / 2),
                                     static_cast<uint8_t>(body[2] / 2)};
      m.Append(BoxMesh(Vec3(a / 2 - 0.2 * a, -b / 2 - 0.001, 0.3 * c), Vec3(a / 2 + 0.001, b / 2 + 0.001, 0.6 * c), band));
      break;
    }
  }
  return m;
}

Mesh Transformed(const Mesh& mesh, const Rigid3& a_from_b) {
  Mesh m = mesh;
  for (auto& v : m.vertices) v = a_from_b * v;
  return m;
}

Rigid3 RestPose(const Mesh& object_mesh, double floor_z, const std::array<double, 3>& xy_yaw) {
  return Rigid3(Quat(Eigen::AngleAxisd(xy_yaw[2] * M_PI / 180.0, Vec3::UnitZ())),
                Vec3(xy_yaw[0], xy_yaw[1], floor_z - object_mesh.MinZ()));
}

std::string FormatPly(const Mesh& m) {
  std::string s = "ply\nformat ascii 1.0\ncomment closecap-synth object mesh, metres, object frame\n";
  s += "element vertex " + std::to_string(m.vertices.size()) + "\n";
  s += "property float x\nproperty float y\nproperty float z\n";
  s += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  s += "element face " + std::to_string(m.faces.size()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  char buf[128];
  for (size_t i = 0; i < m.vertices.size(); ++i) {
    const auto& v = m.vertices[i];
    std::snprintf(buf, sizeof(buf), "%.6f %.6f %.6f %d %d %d\n", v.x(), v.y(), v.z(), m.colors[i][0], m.colors[i][1],
                  m.colors[i][2]);
    s += buf;
  }
  for (const auto& f : m.faces) {
    std::snprintf(buf, sizeof(buf), "3 %d %d %d\n", f[0], f[1], f[2]);
    s += buf;
  }
  return s;
}

}  // namespace closecap::synth
