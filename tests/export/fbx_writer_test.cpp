// Binary FBX writer (stages/export/fbx_writer.h): encode scenes, parse the
// bytes back with a small independent reader (below, written from the format
// description, not from the writer), and check the numbers a client would
// read: header/footer bytes, record offsets, hierarchy connections, Lcl
// values in centimetres and degrees, key times in FBX ticks, Euler unwrapping,
// cluster and bind-pose matrices, determinism and option checks.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <list>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/fs.h"
#include "pipeline/geometry.h"
#include "stages/export/export_scene.h"
#include "stages/export/fbx_writer.h"


namespace closecap::exporter {
namespace {

// ---------------------------------------------------------------------------
// A minimal binary FBX (7.x, 32-bit records) reader.

struct FbxProp {
  char type = 0;
  int64_t i = 0;                // C Y I L
  double d = 0;                 // F D
  std::string s;                // S R
  std::vector<double> reals;    // f d
  std::vector<int64_t> ints;    // l i b
  uint32_t count = 0;           // array length (also for skipped compressed arrays)
};

struct FbxNode {
  std::string name;
  std::vector<FbxProp> props;
  std::vector<FbxNode> children;
  uint32_t offset = 0, end_offset = 0;
  bool null_record = false;  // a null record closed the node

  const FbxNode* Find(const std::string& n) const {
    for (const auto& c : children)
      if (c.name == n) return &c;
    return nullptr;
  }
  std::vector<const FbxNode*> All(const std::string& n) const {
    std::vector<const FbxNode*> out;
    for (const auto& c : children)
      if (c.name == n) out.push_back(&c);
    return out;
  }
};

struct FbxFile {
  uint32_t version = 0;
  std::vector<FbxNode> top;
  size_t nodes_end = 0;  // offset just past the top-level null record
  const FbxNode* Find(const std::string& n) const {
    for (const auto& c : top)
      if (c.name == n) return &c;
    return nullptr;
  }
};

class Reader {
 public:
  // allow_compressed: skip zlib arrays (encoding 1, in Blender-written files)
  // instead of failing; their values stay empty.
  explicit Reader(const std::string& b, bool allow_compressed = false) : b_(b), allow_compressed_(allow_compressed) {}

  FbxFile Parse() {
    static const char kMagic[] = "Kaydara FBX Binary  \x00\x1a\x00";
    if (b_.size() < 27 || std::memcmp(b_.data(), kMagic, 23) != 0) throw std::runtime_error("bad magic");
    FbxFile f;
    pos_ = 23;
    f.version = U32();
    while (true) {
      FbxNode n;
      if (!Node(n)) break;
      f.top.push_back(std::move(n));
    }
    f.nodes_end = pos_;
    return f;
  }

 private:
  void Need(size_t n) const {
    if (pos_ + n > b_.size()) throw std::runtime_error("truncated at " + std::to_string(pos_));
  }
  uint64_t Uint(int bytes) {
    Need(bytes);
    uint64_t v = 0;
    for (int i = 0; i < bytes; ++i) v |= uint64_t(uint8_t(b_[pos_ + i])) << (8 * i);
    pos_ += bytes;
    return v;
  }
  uint32_t U32() { return static_cast<uint32_t>(Uint(4)); }
  double F64() {
    uint64_t bits = Uint(8);
    double d;
    std::memcpy(&d, &bits, 8);
    return d;
  }
  float F32() {
    uint32_t bits = U32();
    float f;
    std::memcpy(&f, &bits, 4);
    return f;
  }

  FbxProp Prop() {
    FbxProp p;
    Need(1);
    p.type = b_[pos_++];
    switch (p.type) {
      case 'C': p.i = int64_t(Uint(1)); break;
      case 'Y': p.i = int16_t(Uint(2)); break;
      case 'I': p.i = int32_t(U32()); break;
      case 'L': p.i = int64_t(Uint(8)); break;
      case 'F': p.d = F32(); break;
      case 'D': p.d = F64(); break;
      case 'S':
      case 'R': {
        uint32_t n = U32();
        Need(n);
        p.s = b_.substr(pos_, n);
        pos_ += n;
        break;
      }
      case 'f': case 'd': case 'l': case 'i': case 'b': {
        const uint32_t n = U32(), enc = U32(), len = U32();
        p.count = n;
        if (enc == 1 && allow_compressed_) {
          Need(len);
          pos_ += len;
          break;
        }
        if (enc != 0) throw std::runtime_error("compressed array (the writer promises encoding 0)");
        const uint32_t size = p.type == 'b' ? 1 : (p.type == 'f' || p.type == 'i') ? 4 : 8;
        if (len != n * size) throw std::runtime_error("array byte length mismatch");
        for (uint32_t k = 0; k < n; ++k) {
          if (p.type == 'f') p.reals.push_back(F32());
          else if (p.type == 'd') p.reals.push_back(F64());
          else if (p.type == 'l') p.ints.push_back(int64_t(Uint(8)));
          else if (p.type == 'i') p.ints.push_back(int32_t(U32()));
          else p.ints.push_back(int64_t(Uint(1)));
        }
        break;
      }
      default: throw std::runtime_error(std::string("unknown property type ") + p.type);
    }
    return p;
  }

  // False at a null record.
  bool Node(FbxNode& n) {
    n.offset = static_cast<uint32_t>(pos_);
    const uint32_t end = U32(), nprops = U32(), plen = U32();
    Need(1);
    const uint8_t name_len = uint8_t(b_[pos_++]);
    if (end == 0) {
      if (nprops != 0 || plen != 0 || name_len != 0) throw std::runtime_error("malformed null record");
      return false;
    }
    if (end > b_.size() || end <= n.offset) throw std::runtime_error("end_offset out of range");
    Need(name_len);
    n.name = b_.substr(pos_, name_len);
    pos_ += name_len;
    const size_t props_start = pos_;
    for (uint32_t k = 0; k < nprops; ++k) n.props.push_back(Prop());
    if (pos_ - props_start != plen) throw std::runtime_error(n.name + ": property_list_len mismatch");
    if (pos_ < end) {
      while (pos_ + 13 < end) {
        FbxNode c;
        if (!Node(c)) throw std::runtime_error(n.name + ": null record before end_offset");
        n.children.push_back(std::move(c));
      }
      Need(13);
      for (int k = 0; k < 13; ++k)
        if (b_[pos_ + k] != 0) throw std::runtime_error(n.name + ": missing null record");
      pos_ += 13;
      n.null_record = true;
    }
    if (pos_ != end) throw std::runtime_error(n.name + ": end_offset " + std::to_string(end) + " but content ends at " +
                                              std::to_string(pos_));
    n.end_offset = end;
    return true;
  }

  const std::string& b_;
  bool allow_compressed_ = false;
  size_t pos_ = 0;
};

FbxFile Parse(const std::string& bytes) { return Reader(bytes).Parse(); }

// Footer layout after the top-level null record (Blender's encode_bin.write):
// footer id, 4 zero bytes, zero padding to 16-byte alignment (1..16 bytes),
// version, 120 zero bytes, footer magic, end of file.
void ExpectFooter(const std::string& bytes, const FbxFile& f) {
  const size_t p = f.nodes_end;
  EXPECT_EQ(bytes.substr(p, 16),
            std::string("\xfa\xbc\xab\x09\xd0\xc8\xd4\x66\xb1\x76\xfb\x83\x1c\xf7\x26\x7e", 16));
  const size_t version_at = bytes.size() - 16 - 120 - 4;
  EXPECT_EQ(version_at % 16, 0u);
  ASSERT_GE(version_at, p + 16 + 5);   // 4 zero bytes + at least 1 byte padding
  EXPECT_LE(version_at, p + 16 + 20);  // + at most 16
  for (size_t i = p + 16; i < version_at; ++i) EXPECT_EQ(bytes[i], 0) << i;
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= uint32_t(uint8_t(bytes[version_at + i])) << (8 * i);
  EXPECT_EQ(v, f.version);
  for (size_t i = version_at + 4; i < version_at + 124; ++i) EXPECT_EQ(bytes[i], 0);
  EXPECT_EQ(bytes.substr(bytes.size() - 16),
            std::string("\xf8\x5a\x8c\x6a\xde\xf5\xd9\x7e\xec\xe9\x0c\xe3\x75\x8f\x29\x0b", 16));
}

// ---------------------------------------------------------------------------
// Queries on a parsed scene file.

std::string NC(const std::string& name, const std::string& cls) { return name + std::string("\0\1", 2) + cls; }

struct Conn {
  std::string type;
  int64_t src, dst;
  std::string prop;
};

struct SceneView {
  FbxFile file;
  std::map<int64_t, const FbxNode*> objects;
  std::vector<Conn> conns;

  explicit SceneView(const std::string& bytes) : file(Parse(bytes)) {
    for (const auto& o : file.Find("Objects")->children) objects[o.props.at(0).i] = &o;
    for (const auto* c : file.Find("Connections")->All("C"))
      conns.push_back({c->props[0].s, c->props[1].i, c->props[2].i, c->props.size() > 3 ? c->props[3].s : ""});
  }
  // Id of the object of node kind `kind` named name::cls.
  int64_t Id(const std::string& kind, const std::string& name, const std::string& cls) const {
    for (const auto& [id, n] : objects)
      if (n->name == kind && n->props.at(1).s == NC(name, cls)) return id;
    return -1;
  }
  int64_t Model(const std::string& name) const { return Id("Model", name, "Model"); }
  std::vector<int64_t> Parents(int64_t src, const std::string& type = "OO") const {
    std::vector<int64_t> out;
    for (const auto& c : conns)
      if (c.src == src && c.type == type) out.push_back(c.dst);
    return out;
  }
  // Source of an OP connection into dst's property.
  int64_t SourceOf(int64_t dst, const std::string& prop) const {
    for (const auto& c : conns)
      if (c.dst == dst && c.type == "OP" && c.prop == prop) return c.src;
    return -1;
  }
  Vec3 P70Vec(int64_t id, const std::string& prop) const {
    for (const auto* p : objects.at(id)->Find("Properties70")->All("P"))
      if (p->props[0].s == prop) return Vec3(p->props.at(4).d, p->props.at(5).d, p->props.at(6).d);
    ADD_FAILURE() << "no property " << prop;
    return Vec3::Zero();
  }
  // Curves of model `id` property `prop`: per axis, the KeyTime and KeyValueFloat arrays.
  struct Curves {
    std::vector<int64_t> times[3];
    std::vector<double> values[3];
  };
  Curves CurvesOf(int64_t id, const std::string& prop) const {
    Curves c;
    const int64_t cn = SourceOf(id, prop);
    EXPECT_GT(cn, 0) << "no curve node on " << prop;
    if (cn <= 0) return c;
    const char* axis[3] = {"d|X", "d|Y", "d|Z"};
    for (int a = 0; a < 3; ++a) {
      const int64_t cid = SourceOf(cn, axis[a]);
      EXPECT_GT(cid, 0);
      if (cid <= 0) continue;
      const FbxNode* curve = objects.at(cid);
      c.times[a] = curve->Find("KeyTime")->props.at(0).ints;
      c.values[a] = curve->Find("KeyValueFloat")->props.at(0).reals;
      EXPECT_EQ(curve->Find("KeyValueFloat")->props.at(0).type, 'f');
      EXPECT_EQ(curve->Find("KeyVer")->props.at(0).i, 4008);
    }
    return c;
  }
};

Quat QuatFromEulerXyzDeg(const Vec3& deg) {
  const Vec3 r = deg * M_PI / 180.0;
  return Quat(Eigen::AngleAxisd(r.z(), Vec3::UnitZ()) * Eigen::AngleAxisd(r.y(), Vec3::UnitY()) *
              Eigen::AngleAxisd(r.x(), Vec3::UnitX()));
}

double AngleRad(const Quat& a, const Quat& b) {
  const Quat d = a.normalized().conjugate() * b.normalized();
  return 2.0 * std::atan2(d.vec().norm(), std::abs(d.w()));
}

Mat4 MatrixOf(const std::vector<double>& v) {
  Mat4 m;
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r) m(r, c) = v.at(4 * c + r);
  return m;
}

Quat Q(double ax, double ay, double az) {
  return Quat(Eigen::AngleAxisd(az, Vec3::UnitZ()) * Eigen::AngleAxisd(ay, Vec3::UnitY()) *
              Eigen::AngleAxisd(ax, Vec3::UnitX()));
}

// Two joints (Hips -> Spine), `keys` keys at 240 fps. The root moves and
// turns, the spine bends about an oblique axis.
ExportScene TwoJointScene(int keys = 5) {
  ExportScene s;
  s.name = "s01_t01";
  s.fps = 240.0;
  for (int k = 0; k < keys; ++k) s.key_times_s.push_back(k / 240.0);
  s.joints = {{"Hips", -1, Rigid3(), false}, {"Spine", 0, Rigid3(Q(0.1, 0.0, 0.05), Vec3(0.0, 0.3, 0.02)), false}};
  for (int k = 0; k < keys; ++k) {
    const double a = double(k) / std::max(1, keys - 1);
    Rigid3 root(Q(0.2 * a, 0.8 * a, -0.5 + a), Vec3(0.1 + 0.25 * a, 0.95, -0.4 * a));
    Rigid3 spine(s.joints[1].rest.rotation * Quat(Eigen::AngleAxisd(1.1 * a, Vec3(0.3, 0.5, 0.8).normalized())),
                 s.joints[1].rest.translation);
    if (k == 0) s.joints[0].rest = root;
    s.local.push_back({root, spine});
  }
  return s;
}

// A box (8 corners, 12 triangles) from lo to hi.
SceneMesh Box(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, bool colors) {
  SceneMesh m;
  for (int i = 0; i < 8; ++i) {
    Eigen::Vector3f p((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(), (i & 4) ? hi.z() : lo.z());
    m.positions.push_back(p);
    m.normals.push_back((p - 0.5f * (lo + hi)).normalized());
    if (colors) m.colors.push_back({uint8_t(i * 30), uint8_t(255 - i * 30), 128, 255});
  }
  const int f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                        {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  for (const auto& t : f) m.triangles.push_back({uint32_t(t[0]), uint32_t(t[1]), uint32_t(t[2])});
  return m;
}

// TwoJointScene + an end site, a skinned box and two objects (a mesh, a null).
ExportScene FullScene(int keys = 6) {
  ExportScene s = TwoJointScene(keys);
  s.joints.push_back({"Spine_end", 1, Rigid3(Quat::Identity(), Vec3(0, 0.2, 0)), true});
  for (auto& l : s.local) l.push_back(s.joints[2].rest);
  const auto bind = s.BindPoses();
  s.actor_mesh = Box({-0.1f, -0.05f, -0.1f}, {0.1f, 0.5f, 0.1f}, true);
  for (auto& p : s.actor_mesh.positions) {
    const float h = p.y();
    p = (bind[0] * p.cast<double>()).cast<float>();
    if (h < 0.2f) {
      s.actor_mesh.joints.push_back({0, 1, 0, 0});
      s.actor_mesh.weights.push_back({0.75f, 0.25f, 0.f, 0.f});
    } else {
      s.actor_mesh.joints.push_back({1, 0, 0, 0});
      s.actor_mesh.weights.push_back({1.f, 0.f, 0.f, 0.f});
    }
  }
  for (auto& n : s.actor_mesh.normals) n = (bind[0].rotation * n.cast<double>()).cast<float>();
  SceneObject cup{"cup", Box({-0.04f, 0, -0.04f}, {0.04f, 0.1f, 0.04f}, true), {}};
  SceneObject probe{"probe", SceneMesh{}, {}};
  for (int k = 0; k < keys; ++k) {
    const double a = double(k) / std::max(1, keys - 1);
    cup.export_from_object.push_back(Rigid3(Q(0.3, 2.0 * a, -0.2 + a), Vec3(0.5 - 0.4 * a, 1.0 + 0.1 * a, 0.2)));
    probe.export_from_object.push_back(Rigid3(Q(a, 0, 0), Vec3(-0.3, 0.2 * a, 0.6)));
  }
  s.objects = {cup, probe};
  return s;
}

std::string Encode(const ExportScene& s, const FbxOptions& o = {}) {
  auto r = EncodeFbx(s, o);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  return r.ok() ? *r : std::string();
}

// ---------------------------------------------------------------------------
// Encoder.

TEST(FbxEncoder, HeaderAndFooterBytes) {
  const std::string bytes = Encode(FullScene());
  ASSERT_GT(bytes.size(), 200u);
  EXPECT_EQ(bytes.substr(0, 23), std::string("Kaydara FBX Binary  \x00\x1a\x00", 23));
  FbxFile f;
  ASSERT_NO_THROW(f = Parse(bytes));
  EXPECT_EQ(f.version, 7400u);
  ExpectFooter(bytes, f);
}

TEST(FbxEncoder, EveryEndOffsetConsistent) {
  // The reader throws on any end_offset / property_list_len / null record inconsistency.
  const std::string bytes = Encode(FullScene());
  FbxFile f;
  ASSERT_NO_THROW(f = Parse(bytes));
  std::vector<std::string> names;
  for (const auto& n : f.top) names.push_back(n.name);
  EXPECT_EQ(names, (std::vector<std::string>{"FBXHeaderExtension", "FileId", "CreationTime", "Creator",
                                             "GlobalSettings", "Documents", "References", "Definitions", "Objects",
                                             "Connections", "Takes"}));
  // Offsets are nested and contiguous: each child starts where the previous ended.
  std::function<void(const FbxNode&)> check = [&](const FbxNode& n) {
    for (size_t i = 1; i < n.children.size(); ++i) EXPECT_EQ(n.children[i].offset, n.children[i - 1].end_offset);
    if (!n.children.empty()) {
      EXPECT_TRUE(n.null_record) << n.name;
      EXPECT_EQ(n.children.back().end_offset + 13, n.end_offset) << n.name;
    }
    for (const auto& c : n.children) {
      EXPECT_GT(c.offset, n.offset);
      EXPECT_LE(c.end_offset, n.end_offset);
      check(c);
    }
  };
  for (size_t i = 0; i < f.top.size(); ++i) {
    if (i > 0) {
      EXPECT_EQ(f.top[i].offset, f.top[i - 1].end_offset);
    }
    check(f.top[i]);
  }
  EXPECT_EQ(f.top.front().offset, 27u);
  EXPECT_EQ(f.top.back().end_offset + 13, f.nodes_end);
  // assimp needs a scope on AnimationLayer even though it has no children.
  const FbxNode* layer = f.Find("Objects")->Find("AnimationLayer");
  ASSERT_NE(layer, nullptr);
  EXPECT_TRUE(layer->null_record);
}

TEST(FbxEncoder, PropertyTypesRoundTrip) {
  std::list<fbx::Node> top;
  fbx::Node& n = top.emplace_back("Values");
  n.Add(fbx::Property::Bool(true))
      .Add(fbx::Property::Int16(-1234))
      .Add(fbx::Property::Int32(-7))
      .Add(fbx::Property::Int64(-46186158000LL))
      .Add(fbx::Property::Float(1.5f))
      .Add(fbx::Property::Double(-0.125))
      .Add(fbx::Property::String(fbx::NameClass("Hips", "Model")))
      .Add(fbx::Property::Raw(std::string("\x00\x01\xff", 3)));
  fbx::Node& a = n.Child("Arrays");
  a.Add(fbx::Property::FloatArray({1.f, -2.5f}))
      .Add(fbx::Property::DoubleArray({3.25, 1e-300}))
      .Add(fbx::Property::Int64Array({0, 192442325LL * 9}))
      .Add(fbx::Property::Int32Array({0, 1, -3}))
      .Add(fbx::Property::BoolArray({1, 0, 1}));
  top.emplace_back("Empty");  // no properties: closed by a null record
  auto bytes = fbx::EncodeBinary(top);
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  FbxFile f;
  ASSERT_NO_THROW(f = Parse(*bytes));
  ASSERT_EQ(f.top.size(), 2u);
  const auto& p = f.top[0].props;
  ASSERT_EQ(p.size(), 8u);
  EXPECT_EQ(p[0].type, 'C');
  EXPECT_EQ(p[0].i, 1);
  EXPECT_EQ(p[1].type, 'Y');
  EXPECT_EQ(p[1].i, -1234);
  EXPECT_EQ(p[2].type, 'I');
  EXPECT_EQ(p[2].i, -7);
  EXPECT_EQ(p[3].type, 'L');
  EXPECT_EQ(p[3].i, -46186158000LL);
  EXPECT_EQ(p[4].type, 'F');
  EXPECT_EQ(p[4].d, 1.5);
  EXPECT_EQ(p[5].type, 'D');
  EXPECT_EQ(p[5].d, -0.125);
  EXPECT_EQ(p[6].type, 'S');
  EXPECT_EQ(p[6].s, std::string("Hips\0\1Model", 11));
  EXPECT_EQ(p[7].type, 'R');
  EXPECT_EQ(p[7].s, std::string("\x00\x01\xff", 3));
  const auto& q = f.top[0].children.at(0).props;
  ASSERT_EQ(q.size(), 5u);
  EXPECT_EQ(q[0].type, 'f');
  EXPECT_EQ(q[0].reals, (std::vector<double>{1.0, -2.5}));
  EXPECT_EQ(q[1].type, 'd');
  EXPECT_EQ(q[1].reals, (std::vector<double>{3.25, 1e-300}));
  EXPECT_EQ(q[2].type, 'l');
  EXPECT_EQ(q[2].ints, (std::vector<int64_t>{0, 1731980925}));
  EXPECT_EQ(q[3].type, 'i');
  EXPECT_EQ(q[3].ints, (std::vector<int64_t>{0, 1, -3}));
  EXPECT_EQ(q[4].type, 'b');
  EXPECT_EQ(q[4].ints, (std::vector<int64_t>{1, 0, 1}));
  EXPECT_TRUE(f.top[0].null_record);
  EXPECT_FALSE(f.top[0].children[0].null_record);  // properties, no children: no null record
  EXPECT_TRUE(f.top[1].null_record);
}

TEST(FbxEncoder, RejectsOverlongNameAndBadVersion) {
  std::list<fbx::Node> top;
  top.emplace_back(std::string(256, 'x'));
  EXPECT_EQ(fbx::EncodeBinary(top).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(fbx::EncodeBinary({}, 7500).status().code(), StatusCode::kInvalidArgument);
}

TEST(FbxEncoder, SecondsToTicks) {
  EXPECT_EQ(fbx::SecondsToTicks(0.0), 0);
  EXPECT_EQ(fbx::SecondsToTicks(1.0), 46186158000LL);
  EXPECT_EQ(fbx::SecondsToTicks(1.0 / 240.0), 192442325LL);
  EXPECT_EQ(fbx::SecondsToTicks(1.0 / 3.0), 15395386000LL);
}

// The reader, and the conventions the writer follows, agree with a
// Blender-written file: assimp's test model huesitos.fbx (Blender 2.79, FBX
// 7400, skinned and animated), copied into tests/data/export_reference (tests/data/SOURCES.md).
TEST(FbxReference, BlenderWrittenFileHasTheLayoutTheWriterFollows) {
  const fs::path path = fs::path(CLOSECAP_SOURCE_DIR) / "tests" / "data" / "export_reference" / "huesitos.fbx";
  auto ref = ReadFile(path);
  ASSERT_TRUE(ref.ok()) << ref.status().ToString();
  FbxFile f;
  ASSERT_NO_THROW(f = Reader(*ref, /*allow_compressed=*/true).Parse());
  EXPECT_EQ(f.version, 7400u);
  ExpectFooter(*ref, f);
  const std::string ours_bytes = Encode(FullScene());
  FbxFile ours;
  ASSERT_NO_THROW(ours = Parse(ours_bytes));
  std::vector<std::string> ref_names, our_names;
  for (const auto& n : f.top) ref_names.push_back(n.name);
  for (const auto& n : ours.top) our_names.push_back(n.name);
  EXPECT_EQ(our_names, ref_names);

  // Clusters: TransformLink * Transform is the mesh's global matrix, the
  // same for every cluster (Transform = inverse(TransformLink) * mesh global).
  std::vector<Mat4> mesh_globals;
  for (const auto& o : f.Find("Objects")->children) {
    if (o.name != "Deformer" || o.props.at(2).s != "Cluster") continue;
    const Mat4 link = MatrixOf(o.Find("TransformLink")->props.at(0).reals);
    const Mat4 transform = MatrixOf(o.Find("Transform")->props.at(0).reals);
    mesh_globals.push_back(link * transform);
  }
  ASSERT_EQ(mesh_globals.size(), 9u);
  for (const Mat4& m : mesh_globals) EXPECT_LE((m - mesh_globals[0]).cwiseAbs().maxCoeff(), 1e-3) << m;

  // Animation curves: the same children, the same key attributes.
  const FbxNode* ref_curve = f.Find("Objects")->Find("AnimationCurve");
  const FbxNode* our_curve = ours.Find("Objects")->Find("AnimationCurve");
  ASSERT_NE(ref_curve, nullptr);
  ASSERT_NE(our_curve, nullptr);
  std::vector<std::string> ref_children, our_children;
  for (const auto& c : ref_curve->children) ref_children.push_back(c.name);
  for (const auto& c : our_curve->children) our_children.push_back(c.name);
  EXPECT_EQ(our_children, ref_children);
  for (const char* n : {"KeyAttrFlags", "KeyAttrDataFloat"}) {
    EXPECT_EQ(our_curve->Find(n)->props.at(0).type, ref_curve->Find(n)->props.at(0).type) << n;
    EXPECT_EQ(our_curve->Find(n)->props.at(0).ints, ref_curve->Find(n)->props.at(0).ints) << n;
    EXPECT_EQ(our_curve->Find(n)->props.at(0).reals, ref_curve->Find(n)->props.at(0).reals) << n;
  }
  EXPECT_EQ(ref_curve->Find("KeyAttrRefCount")->props.at(0).ints.at(0),
            int64_t(ref_curve->Find("KeyTime")->props.at(0).count));
  EXPECT_EQ(our_curve->Find("KeyAttrRefCount")->props.at(0).ints.at(0),
            int64_t(our_curve->Find("KeyTime")->props.at(0).count));
}

// ---------------------------------------------------------------------------
// Euler angles.

TEST(FbxEuler, ReproducesRotationsAndStaysNearPrevious) {
  for (const Vec3& e : {Vec3(0.3, -0.7, 2.9), Vec3(-3.0, 1.2, 0.1), Vec3(0.5, M_PI / 2, 0.2),
                        Vec3(0.5, -M_PI / 2, -0.4), Vec3(0, 0, M_PI)}) {
    const Mat3 r = Q(e.x(), e.y(), e.z()).toRotationMatrix();
    const Vec3 a = fbx::EulerXyzFromRotation(r);
    EXPECT_LE(AngleRad(Q(a.x(), a.y(), a.z()), Quat(r)), 1e-9) << e.transpose();
    EXPECT_LE(std::abs(a.y()), M_PI / 2 + 1e-12);
    // Near a previous value 4 pi away (two turns), the result follows it.
    const Vec3 prev = a + Vec3(4 * M_PI, -4 * M_PI, 2 * M_PI) + Vec3(0.01, -0.01, 0.02);
    const Vec3 n = fbx::EulerXyzNear(r, prev);
    EXPECT_LE(AngleRad(Q(n.x(), n.y(), n.z()), Quat(r)), 1e-9);
    EXPECT_LE((n - prev).norm(), 0.05) << e.transpose() << " -> " << n.transpose();
  }
  // The other Euler branch (x + pi, pi - y, z + pi) is chosen when closer.
  const Mat3 r = Q(0.2, 1.4, -0.3).toRotationMatrix();
  const Vec3 other(0.2 + M_PI, M_PI - 1.4, -0.3 + M_PI);
  const Vec3 n = fbx::EulerXyzNear(r, other + Vec3(0.01, 0.01, -0.01));
  EXPECT_LE((n - other).norm(), 1e-9);
  // Gimbal lock keeps x at the previous value.
  const Mat3 g = Q(0.7, M_PI / 2, 0.1).toRotationMatrix();
  const Vec3 gn = fbx::EulerXyzNear(g, Vec3(0.65, 1.5, 0.0));
  EXPECT_NEAR(gn.x(), 0.65, 1e-9);
  EXPECT_LE(AngleRad(Q(gn.x(), gn.y(), gn.z()), Quat(g)), 1e-7);
}

// ---------------------------------------------------------------------------
// Scene content.

TEST(FbxWriter, TwoJointSceneRoundTrips) {
  const ExportScene s = TwoJointScene(5);
  ASSERT_TRUE(s.Check().ok()) << s.Check().ToString();
  SceneView v(Encode(s));

  // Hierarchy: Spine -> Hips -> Armature (Null) -> scene root 0.
  const int64_t arm = v.Model("Armature"), hips = v.Model("Hips"), spine = v.Model("Spine");
  ASSERT_GT(arm, 0);
  ASSERT_GT(hips, 0);
  ASSERT_GT(spine, 0);
  EXPECT_EQ(v.objects.at(arm)->props.at(2).s, "Null");
  EXPECT_EQ(v.objects.at(hips)->props.at(2).s, "LimbNode");
  EXPECT_EQ(v.objects.at(spine)->props.at(2).s, "LimbNode");
  EXPECT_EQ(v.Parents(arm), std::vector<int64_t>{0});
  EXPECT_EQ(v.Parents(hips), std::vector<int64_t>{arm});
  EXPECT_EQ(v.Parents(spine), std::vector<int64_t>{hips});
  for (const char* j : {"Hips", "Spine"}) {
    const int64_t attr = v.Id("NodeAttribute", j, "NodeAttribute");
    ASSERT_GT(attr, 0) << j;
    EXPECT_EQ(v.objects.at(attr)->props.at(2).s, "LimbNode");
    EXPECT_EQ(v.Parents(attr), std::vector<int64_t>{v.Model(j)});
  }

  // Static values: the bind pose, centimetres and degrees.
  const Vec3 spine_t = v.P70Vec(spine, "Lcl Translation");
  EXPECT_NEAR(spine_t.x(), 0.0, 1e-12);
  EXPECT_NEAR(spine_t.y(), 30.0, 1e-12);
  EXPECT_NEAR(spine_t.z(), 2.0, 1e-12);
  EXPECT_LE(AngleRad(QuatFromEulerXyzDeg(v.P70Vec(spine, "Lcl Rotation")), s.joints[1].rest.rotation), 1e-9);
  EXPECT_EQ(v.P70Vec(spine, "Lcl Scaling"), Vec3::Ones());
  EXPECT_LE((v.P70Vec(hips, "Lcl Translation") - 100.0 * s.local[0][0].translation).norm(), 1e-9);

  // Curves: the root's translation and both rotations, one key per scene key.
  const auto ht = v.CurvesOf(hips, "Lcl Translation");
  const auto hr = v.CurvesOf(hips, "Lcl Rotation");
  const auto sr = v.CurvesOf(spine, "Lcl Rotation");
  EXPECT_EQ(v.SourceOf(spine, "Lcl Translation"), -1);  // non-root joints: rotation only
  for (int a = 0; a < 3; ++a) {
    ASSERT_EQ(ht.values[a].size(), 5u);
    ASSERT_EQ(hr.values[a].size(), 5u);
    ASSERT_EQ(sr.values[a].size(), 5u);
    for (int k = 0; k < 5; ++k) {
      EXPECT_EQ(ht.times[a][k], 192442325LL * k);  // round(k / 240 s * 46186158000)
      EXPECT_EQ(hr.times[a][k], 192442325LL * k);
      EXPECT_EQ(sr.times[a][k], 192442325LL * k);
    }
  }
  for (int k = 0; k < 5; ++k) {
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(ht.values[a][k], 100.0 * s.local[k][0].translation[a], 1e-4);
    const Vec3 eh(hr.values[0][k], hr.values[1][k], hr.values[2][k]);
    const Vec3 es(sr.values[0][k], sr.values[1][k], sr.values[2][k]);
    EXPECT_LE(AngleRad(QuatFromEulerXyzDeg(eh), s.local[k][0].rotation), 1e-6) << "key " << k;
    EXPECT_LE(AngleRad(QuatFromEulerXyzDeg(es), s.local[k][1].rotation), 1e-6) << "key " << k;
  }

  // Stack, layer, take and time span.
  const int64_t stack = v.Id("AnimationStack", "s01_t01", "AnimStack");
  const int64_t layer = v.Id("AnimationLayer", "s01_t01", "AnimLayer");
  ASSERT_GT(stack, 0);
  ASSERT_GT(layer, 0);
  EXPECT_EQ(v.Parents(layer), std::vector<int64_t>{stack});
  EXPECT_EQ(v.Parents(v.SourceOf(hips, "Lcl Rotation")), std::vector<int64_t>{layer});
  int stops = 0;
  for (const auto* p : v.objects.at(stack)->Find("Properties70")->All("P")) {
    if (p->props[0].s == "LocalStop" || p->props[0].s == "ReferenceStop") {
      EXPECT_EQ(p->props[4].i, 4 * 192442325LL);
      ++stops;
    }
  }
  EXPECT_EQ(stops, 2);
  const FbxNode* take = v.file.Find("Takes")->Find("Take");
  ASSERT_NE(take, nullptr);
  EXPECT_EQ(take->props.at(0).s, "s01_t01");
  EXPECT_EQ(take->Find("LocalTime")->props.at(1).i, 4 * 192442325LL);
}

TEST(FbxWriter, HeaderAndGlobalSettings) {
  SceneView v(Encode(TwoJointScene(4)));
  const FbxNode* h = v.file.Find("FBXHeaderExtension");
  ASSERT_NE(h, nullptr);
  EXPECT_EQ(h->Find("FBXHeaderVersion")->props.at(0).i, 1003);
  EXPECT_EQ(h->Find("FBXVersion")->props.at(0).i, 7400);
  EXPECT_EQ(h->Find("Creator")->props.at(0).s, "closecap");
  std::map<std::string, const FbxNode*> p;
  for (const auto* n : v.file.Find("GlobalSettings")->Find("Properties70")->All("P")) p[n->props[0].s] = n;
  const std::map<std::string, int> ints = {{"UpAxis", 1},         {"UpAxisSign", 1},         {"FrontAxis", 2},
                                           {"FrontAxisSign", 1},  {"CoordAxis", 0},          {"CoordAxisSign", 1},
                                           {"OriginalUpAxis", 1}, {"OriginalUpAxisSign", 1}, {"TimeMode", 14}};
  for (const auto& [name, value] : ints) {
    ASSERT_TRUE(p.count(name)) << name;
    EXPECT_EQ(p[name]->props.at(4).type, 'I') << name;
    EXPECT_EQ(p[name]->props.at(4).i, value) << name;
  }
  EXPECT_EQ(p["UnitScaleFactor"]->props.at(4).d, 1.0);
  EXPECT_EQ(p["OriginalUnitScaleFactor"]->props.at(4).d, 1.0);
  EXPECT_EQ(p["CustomFrameRate"]->props.at(4).d, 240.0);
  EXPECT_EQ(p["TimeSpanStart"]->props.at(4).i, 0);
  EXPECT_EQ(p["TimeSpanStop"]->props.at(4).i, 3 * 192442325LL);
  // Definitions count what Objects holds.
  std::map<std::string, int64_t> defined;
  for (const auto* ot : v.file.Find("Definitions")->All("ObjectType"))
    defined[ot->props.at(0).s] = ot->Find("Count")->props.at(0).i;
  std::map<std::string, int64_t> present;
  for (const auto& [id, n] : v.objects) ++present[n->name];
  present["GlobalSettings"] = 1;
  EXPECT_EQ(defined, present);
}

TEST(FbxWriter, EulerCurvesUnwrapPast180Degrees) {
  // The root spins about y from 150 to 390 degrees and about an oblique axis;
  // Euler curves must move by small steps (no 360 jumps, no branch flips).
  ExportScene s = TwoJointScene(25);
  const Vec3 axis = Vec3(0.2, 1.0, -0.3).normalized();
  for (int k = 0; k < 25; ++k) {
    const double deg = 150.0 + 10.0 * k;
    s.local[k][0].rotation = Quat(Eigen::AngleAxisd(deg * M_PI / 180.0, axis));
    s.local[k][1].rotation = Quat(Eigen::AngleAxisd(deg * M_PI / 180.0, Vec3::UnitZ()));
  }
  s.joints[0].rest = s.local[0][0];
  SceneView v(Encode(s));
  for (const char* j : {"Hips", "Spine"}) {
    const int idx = std::string(j) == "Hips" ? 0 : 1;
    const auto c = v.CurvesOf(v.Model(j), "Lcl Rotation");
    ASSERT_EQ(c.values[0].size(), 25u);
    for (int k = 0; k < 25; ++k) {
      const Vec3 e(c.values[0][k], c.values[1][k], c.values[2][k]);
      EXPECT_LE(AngleRad(QuatFromEulerXyzDeg(e), s.local[k][idx].rotation), 1e-6) << j << " key " << k;
      if (k > 0) {
        const Vec3 p(c.values[0][k - 1], c.values[1][k - 1], c.values[2][k - 1]);
        EXPECT_LE((e - p).cwiseAbs().maxCoeff(), 25.0) << j << " key " << k << ": " << p.transpose() << " -> "
                                                       << e.transpose();
      }
    }
    if (idx == 1) {  // pure z rotation: z runs 150 .. 390 continuously
      EXPECT_NEAR(c.values[2].front(), 150.0, 1e-4);
      EXPECT_NEAR(c.values[2].back(), 390.0, 1e-4);
    }
  }
}

TEST(FbxWriter, ClustersAndBindPoseMatchTheGlobalBindMatrices) {
  const ExportScene s = FullScene();
  ASSERT_TRUE(s.Check().ok()) << s.Check().ToString();
  SceneView v(Encode(s));
  const auto bind = s.BindPoses();
  const int64_t mesh = v.Model("ActorMesh");
  ASSERT_GT(mesh, 0);
  EXPECT_EQ(v.objects.at(mesh)->props.at(2).s, "Mesh");
  EXPECT_EQ(v.Parents(mesh), std::vector<int64_t>{0});
  const int64_t geom = v.Id("Geometry", "ActorMesh", "Geometry");
  ASSERT_GT(geom, 0);
  EXPECT_EQ(v.Parents(geom), std::vector<int64_t>{mesh});
  const int64_t skin = v.Id("Deformer", "ActorMesh", "Deformer");
  ASSERT_GT(skin, 0);
  EXPECT_EQ(v.objects.at(skin)->props.at(2).s, "Skin");
  EXPECT_EQ(v.Parents(skin), std::vector<int64_t>{geom});

  // Geometry: centimetres, the last index of each triangle as -(i + 1).
  const FbxNode* g = v.objects.at(geom);
  const auto& verts = g->Find("Vertices")->props.at(0).reals;
  ASSERT_EQ(verts.size(), 24u);
  for (size_t i = 0; i < 8; ++i)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(verts[3 * i + c], 100.0 * s.actor_mesh.positions[i][c], 1e-4);
  const auto& pvi = g->Find("PolygonVertexIndex")->props.at(0).ints;
  ASSERT_EQ(pvi.size(), 36u);
  for (size_t t = 0; t < 12; ++t) {
    EXPECT_EQ(pvi[3 * t], s.actor_mesh.triangles[t][0]);
    EXPECT_EQ(pvi[3 * t + 1], s.actor_mesh.triangles[t][1]);
    EXPECT_EQ(pvi[3 * t + 2], -int64_t(s.actor_mesh.triangles[t][2]) - 1);
  }
  EXPECT_EQ(g->Find("LayerElementNormal")->Find("Normals")->props.at(0).reals.size(), 24u);
  const auto& colors = g->Find("LayerElementColor")->Find("Colors")->props.at(0).reals;
  ASSERT_EQ(colors.size(), 32u);
  EXPECT_NEAR(colors[4 * 3 + 1], (255 - 90) / 255.0, 1e-12);

  // One cluster per joint; the end site's carries no weights (no Indexes/Weights).
  for (size_t j = 0; j < 3; ++j) {
    const std::string& name = s.joints[j].name;
    const int64_t cl = v.Id("Deformer", name, "SubDeformer");
    ASSERT_GT(cl, 0) << name;
    EXPECT_EQ(v.objects.at(cl)->props.at(2).s, "Cluster");
    EXPECT_EQ(v.Parents(cl), std::vector<int64_t>{skin});
    const auto joint_parents = v.Parents(v.Model(name));
    EXPECT_NE(std::find(joint_parents.begin(), joint_parents.end(), cl), joint_parents.end());
    const FbxNode* c = v.objects.at(cl);
    const Mat4 link = MatrixOf(c->Find("TransformLink")->props.at(0).reals);
    const Mat4 transform = MatrixOf(c->Find("Transform")->props.at(0).reals);
    Mat4 expect = bind[j].ToMatrix();
    expect.block<3, 1>(0, 3) *= 100.0;
    EXPECT_LE((link - expect).cwiseAbs().maxCoeff(), 1e-9) << name << "\n" << link << "\n" << expect;
    EXPECT_LE((transform * link - Mat4::Identity()).cwiseAbs().maxCoeff(), 1e-9) << name;
    if (j == 2) {
      EXPECT_EQ(c->Find("Indexes"), nullptr);
      EXPECT_EQ(c->Find("Weights"), nullptr);
      continue;
    }
    // Weights as written by the mesh.
    ASSERT_NE(c->Find("Indexes"), nullptr);
    const auto& idx = c->Find("Indexes")->props.at(0).ints;
    const auto& w = c->Find("Weights")->props.at(0).reals;
    ASSERT_EQ(idx.size(), w.size());
    std::map<int64_t, double> expect_w;
    for (size_t vtx = 0; vtx < 8; ++vtx)
      for (int i = 0; i < 4; ++i)
        if (s.actor_mesh.joints[vtx][i] == j && s.actor_mesh.weights[vtx][i] > 0)
          expect_w[int64_t(vtx)] += s.actor_mesh.weights[vtx][i];
    ASSERT_EQ(idx.size(), expect_w.size()) << name;
    for (size_t i = 0; i < idx.size(); ++i) EXPECT_NEAR(w[i], expect_w.at(idx[i]), 1e-7);
  }

  // The bind pose lists the mesh, the armature and every joint with its global bind matrix.
  const int64_t pose = v.Id("Pose", "ActorMesh", "Pose");
  ASSERT_GT(pose, 0);
  const FbxNode* p = v.objects.at(pose);
  EXPECT_EQ(p->props.at(2).s, "BindPose");
  EXPECT_EQ(p->Find("NbPoseNodes")->props.at(0).i, 5);
  std::map<int64_t, Mat4> pm;
  for (const auto* pn : p->All("PoseNode"))
    pm[pn->Find("Node")->props.at(0).i] = MatrixOf(pn->Find("Matrix")->props.at(0).reals);
  ASSERT_EQ(pm.size(), 5u);
  EXPECT_EQ(pm.at(mesh), Mat4::Identity());
  EXPECT_EQ(pm.at(v.Model("Armature")), Mat4::Identity());
  for (size_t j = 0; j < 3; ++j) {
    Mat4 expect = bind[j].ToMatrix();
    expect.block<3, 1>(0, 3) *= 100.0;
    EXPECT_LE((pm.at(v.Model(s.joints[j].name)) - expect).cwiseAbs().maxCoeff(), 1e-9);
  }
  // The end site is a LimbNode without curves.
  EXPECT_EQ(v.objects.at(v.Model("Spine_end"))->props.at(2).s, "LimbNode");
  EXPECT_EQ(v.SourceOf(v.Model("Spine_end"), "Lcl Rotation"), -1);
}

TEST(FbxWriter, ObjectsAreAnimatedMeshesOrNulls) {
  const ExportScene s = FullScene(6);
  SceneView v(Encode(s));
  const int64_t cup = v.Model("cup"), probe = v.Model("probe");
  ASSERT_GT(cup, 0);
  ASSERT_GT(probe, 0);
  EXPECT_EQ(v.objects.at(cup)->props.at(2).s, "Mesh");
  EXPECT_EQ(v.objects.at(probe)->props.at(2).s, "Null");
  EXPECT_EQ(v.Parents(cup), std::vector<int64_t>{0});
  EXPECT_EQ(v.Parents(probe), std::vector<int64_t>{0});
  const int64_t cup_geom = v.Id("Geometry", "cup", "Geometry");
  ASSERT_GT(cup_geom, 0);
  EXPECT_EQ(v.Parents(cup_geom), std::vector<int64_t>{cup});
  const auto& verts = v.objects.at(cup_geom)->Find("Vertices")->props.at(0).reals;
  EXPECT_NEAR(verts[3 * 7 + 1], 10.0, 1e-5);  // corner 7 at y = 0.1 m in the object frame
  EXPECT_EQ(v.Id("Geometry", "probe", "Geometry"), -1);
  for (size_t i = 0; i < 2; ++i) {
    const int64_t id = i == 0 ? cup : probe;
    const auto t = v.CurvesOf(id, "Lcl Translation");
    const auto r = v.CurvesOf(id, "Lcl Rotation");
    ASSERT_EQ(t.values[0].size(), 6u);
    ASSERT_EQ(r.values[0].size(), 6u);
    for (int k = 0; k < 6; ++k) {
      const Rigid3& p = s.objects[i].export_from_object[k];
      for (int a = 0; a < 3; ++a) EXPECT_NEAR(t.values[a][k], 100.0 * p.translation[a], 1e-4);
      EXPECT_LE(AngleRad(QuatFromEulerXyzDeg(Vec3(r.values[0][k], r.values[1][k], r.values[2][k])), p.rotation), 1e-6);
    }
    EXPECT_LE((v.P70Vec(id, "Lcl Translation") - 100.0 * s.objects[i].export_from_object[0].translation).norm(), 1e-9);
  }
}

TEST(FbxWriter, DeterministicBytesAndUniqueIds) {
  const ExportScene s = FullScene();
  const std::string a = Encode(s), b = Encode(s);
  ASSERT_FALSE(a.empty());
  EXPECT_EQ(a, b);
  SceneView v(a);
  size_t n = 0;
  for (const auto& o : v.file.Find("Objects")->children) {
    EXPECT_NE(o.props.at(0).i, 0);
    EXPECT_EQ(o.props.at(0).type, 'L');
    ++n;
  }
  EXPECT_EQ(v.objects.size(), n);  // no duplicate ids
  // Every connection refers to existing objects (or the root 0).
  for (const auto& c : v.conns) {
    EXPECT_TRUE(v.objects.count(c.src)) << c.src;
    EXPECT_TRUE(c.dst == 0 || v.objects.count(c.dst)) << c.dst;
  }
}

TEST(FbxWriter, LengthScaleOption) {
  FbxOptions o;
  EXPECT_EQ(o.length_scale, 100.0);
  EXPECT_TRUE(o.Check().ok());
  for (double bad : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    o.length_scale = bad;
    EXPECT_EQ(o.Check().code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_EQ(EncodeFbx(TwoJointScene(), o).status().code(), StatusCode::kInvalidArgument) << bad;
  }
  o.length_scale = 1.0;  // metres: one file unit is 100 cm
  SceneView v(Encode(TwoJointScene(), o));
  EXPECT_NEAR(v.P70Vec(v.Model("Spine"), "Lcl Translation").y(), 0.3, 1e-12);
  int factors = 0;
  for (const auto* p : v.file.Find("GlobalSettings")->Find("Properties70")->All("P")) {
    if (p->props[0].s == "UnitScaleFactor" || p->props[0].s == "OriginalUnitScaleFactor") {
      EXPECT_EQ(p->props.at(4).d, 100.0);
      ++factors;
    }
  }
  EXPECT_EQ(factors, 2);
}

TEST(FbxWriter, RejectsInvalidScene) {
  ExportScene s = TwoJointScene();
  s.local.pop_back();  // fewer poses than keys
  EXPECT_EQ(EncodeFbx(s).status().code(), StatusCode::kInvalidArgument);
}

TEST(FbxWriter, WriteFbxWritesTheEncodedBytes) {
  const fs::path dir = fs::temp_directory_path() / ("fbx_writer_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const ExportScene s = FullScene();
  ASSERT_TRUE(WriteFbx(dir / "take.fbx", s).ok());
  auto read = ReadFile(dir / "take.fbx");
  ASSERT_TRUE(read.ok());
  EXPECT_EQ(*read, Encode(s));
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 1u);  // no temporary left behind
  fs::remove_all(dir);
}

}  // namespace
}  // namespace closecap::exporter
