#include "pipeline/eval/mesh.h"

#include <algorithm>
#include <cmath>
#include <map>

namespace closecap::eval {

double TriangleMesh::FaceArea(int f) const {
  return 0.5 * (Corner(f, 1) - Corner(f, 0)).cross(Corner(f, 2) - Corner(f, 0)).norm();
}

double TriangleMesh::SurfaceArea() const {
  double a = 0;
  for (int f = 0; f < static_cast<int>(faces.size()); ++f) a += FaceArea(f);
  return a;
}

double TriangleMesh::Volume() const {
  double v = 0;
  for (int f = 0; f < static_cast<int>(faces.size()); ++f) v += Corner(f, 0).dot(Corner(f, 1).cross(Corner(f, 2)));
  return v / 6.0;
}

TriangleMesh TriangleMesh::Transformed(const Rigid3& a_from_b) const {
  TriangleMesh m = *this;
  for (Vec3& p : m.vertices) p = a_from_b * p;
  return m;
}

TriangleMesh MakeBox(const Vec3& h) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i)
    m.vertices.emplace_back((i & 1) ? h.x() : -h.x(), (i & 2) ? h.y() : -h.y(), (i & 4) ? h.z() : -h.z());
  // Each face as a quad (a, b, c, d) counter-clockwise from outside.
  const int quads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  for (const auto& q : quads) {
    m.faces.emplace_back(q[0], q[1], q[2]);
    m.faces.emplace_back(q[0], q[2], q[3]);
  }
  return m;
}

TriangleMesh MakeIcosphere(double radius, int subdivisions) {
  TriangleMesh m;
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  const double v[12][3] = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                           {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (const auto& p : v) m.vertices.push_back(Vec3(p[0], p[1], p[2]).normalized());
  const int f[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                        {11, 10, 2}, {10, 7, 6}, {7, 1, 8},   {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                        {3, 8, 9},  {4, 9, 5},  {2, 4, 11},  {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (const auto& x : f) m.faces.emplace_back(x[0], x[1], x[2]);
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      m.vertices.push_back((m.vertices[a] + m.vertices[b]).normalized());
      const int idx = static_cast<int>(m.vertices.size()) - 1;
      mid[key] = idx;
      return idx;
    };
    std::vector<Eigen::Vector3i> next;
    for (const auto& tri : m.faces) {
      const int a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]), c = midpoint(tri[2], tri[0]);
      next.emplace_back(tri[0], a, c);
      next.emplace_back(tri[1], b, a);
      next.emplace_back(tri[2], c, b);
      next.emplace_back(a, b, c);
    }
    m.faces = std::move(next);
  }
  for (Vec3& p : m.vertices) p *= radius;
  return m;
}

TriangleMesh MakeCylinder(double radius, double half_height, int segments) {
  TriangleMesh m;
  segments = std::max(3, segments);
  for (int i = 0; i < segments; ++i) {
    const double a = 2 * M_PI * i / segments;
    m.vertices.emplace_back(radius * std::cos(a), radius * std::sin(a), -half_height);
    m.vertices.emplace_back(radius * std::cos(a), radius * std::sin(a), half_height);
  }
  const int bottom = static_cast<int>(m.vertices.size());
  m.vertices.emplace_back(0, 0, -half_height);
  m.vertices.emplace_back(0, 0, half_height);
  const int top = bottom + 1;
  for (int i = 0; i < segments; ++i) {
    const int j = (i + 1) % segments;
    const int b0 = 2 * i, t0 = 2 * i + 1, b1 = 2 * j, t1 = 2 * j + 1;
    m.faces.emplace_back(b0, b1, t1);
    m.faces.emplace_back(b0, t1, t0);
    m.faces.emplace_back(bottom, b1, b0);
    m.faces.emplace_back(top, t0, t1);
  }
  return m;
}

namespace {
uint64_t SplitMix(uint64_t* s) {
  uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
double Unit(uint64_t* s) { return (SplitMix(s) >> 11) * 0x1.0p-53; }
}  // namespace

std::vector<Vec3> SampleSurface(const TriangleMesh& mesh, int count, uint64_t seed, std::vector<int>* face_of_point) {
  std::vector<Vec3> out;
  if (face_of_point) face_of_point->clear();
  if (mesh.faces.empty() || count <= 0) return out;
  std::vector<double> cdf(mesh.faces.size());
  double acc = 0;
  for (size_t f = 0; f < mesh.faces.size(); ++f) cdf[f] = (acc += mesh.FaceArea(static_cast<int>(f)));
  if (!(acc > 0)) return out;
  uint64_t s = seed ^ 0xD1B54A32D192ED03ull;
  out.reserve(count);
  for (int i = 0; i < count; ++i) {
    const double r = Unit(&s) * acc;
    const int f = static_cast<int>(std::min<size_t>(std::lower_bound(cdf.begin(), cdf.end(), r) - cdf.begin(),
                                                    cdf.size() - 1));
    double u = Unit(&s), v = Unit(&s);
    if (u + v > 1) {
      u = 1 - u;
      v = 1 - v;
    }
    const Vec3 a = mesh.Corner(f, 0);
    out.push_back(a + u * (mesh.Corner(f, 1) - a) + v * (mesh.Corner(f, 2) - a));
    if (face_of_point) face_of_point->push_back(f);
  }
  return out;
}

}  // namespace closecap::eval
