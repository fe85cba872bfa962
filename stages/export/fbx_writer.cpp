#include "stages/export/fbx_writer.h"

#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <set>
#include <utility>

namespace closecap::exporter {
namespace fbx {

namespace {

// ---- little-endian byte writers -------------------------------------------

void PutU8(std::string& out, uint8_t v) { out.push_back(static_cast<char>(v)); }

void PutU32(std::string& out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

void PutU64(std::string& out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

void PatchU32(std::string& out, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) out[at + i] = static_cast<char>((v >> (8 * i)) & 0xff);
}

void PutF32(std::string& out, float v) {
  uint32_t bits;
  std::memcpy(&bits, &v, 4);
  PutU32(out, bits);
}

void PutF64(std::string& out, double v) {
  uint64_t bits;
  std::memcpy(&bits, &v, 8);
  PutU64(out, bits);
}

// Array payload: length, encoding 0 (raw), byte length, then the elements.
template <typename T, typename Put>
std::string ArrayPayload(const std::vector<T>& v, size_t elem_size, Put put) {
  std::string p;
  p.reserve(12 + v.size() * elem_size);
  PutU32(p, static_cast<uint32_t>(v.size()));
  PutU32(p, 0);
  PutU32(p, static_cast<uint32_t>(v.size() * elem_size));
  for (const T& x : v) put(p, x);
  return p;
}

// Fixed constants of Blender's encode_bin.py: the FBX SDK ties FileId,
// CreationTime and the footer id together, and Blender's fixed triple is
// accepted by every reader. Keeping them fixed makes the output deterministic.
constexpr char kHeadMagic[] = "Kaydara FBX Binary  \x00\x1a\x00";  // 23 bytes
constexpr unsigned char kFileId[16] = {0x28, 0xb3, 0x2a, 0xeb, 0xb6, 0x24, 0xcc, 0xc2,
                                       0xbf, 0xc8, 0xb0, 0x2a, 0xa9, 0x2b, 0xfc, 0xf1};
constexpr char kCreationTime[] = "1970-01-01 10:00:00:000";
constexpr unsigned char kFootId[16] = {0xfa, 0xbc, 0xab, 0x09, 0xd0, 0xc8, 0xd4, 0x66,
                                       0xb1, 0x76, 0xfb, 0x83, 0x1c, 0xf7, 0x26, 0x7e};
constexpr unsigned char kFootMagic[16] = {0xf8, 0x5a, 0x8c, 0x6a, 0xde, 0xf5, 0xd9, 0x7e,
                                          0xec, 0xe9, 0x0c, 0xe3, 0x75, 0x8f, 0x29, 0x0b};
constexpr size_t kNullRecord = 13;  // 3 x uint32 + uint8 name length, all zero

Status EncodeNode(const Node& n, std::string& out) {
  if (n.name.size() > 255) return InvalidArgument("FBX node name longer than 255 bytes: " + n.name.substr(0, 40));
  const size_t start = out.size();
  PutU32(out, 0);  // end_offset, patched below
  PutU32(out, static_cast<uint32_t>(n.props.size()));
  PutU32(out, 0);  // property_list_len, patched below
  PutU8(out, static_cast<uint8_t>(n.name.size()));
  out += n.name;
  const size_t props_start = out.size();
  for (const Property& p : n.props) {
    out.push_back(p.type());
    out += p.payload();
  }
  const size_t props_len = out.size() - props_start;
  for (const Node& c : n.children) CLOSECAP_RETURN_IF_ERROR(EncodeNode(c, out));
  // The FBX SDK (and Blender) close a scope with a null record when the node
  // has children or no properties at all.
  if (!n.children.empty() || n.props.empty() || n.empty_scope) out.append(kNullRecord, '\0');
  if (out.size() > std::numeric_limits<uint32_t>::max() || props_len > std::numeric_limits<uint32_t>::max())
    return InvalidArgument("FBX output passes 4 GiB, beyond the 32-bit offsets of FBX 7400");
  PatchU32(out, start, static_cast<uint32_t>(out.size()));
  PatchU32(out, start + 8, static_cast<uint32_t>(props_len));
  return Status::Ok();
}

}  // namespace

int64_t SecondsToTicks(double seconds) {
  return static_cast<int64_t>(std::llround(seconds * static_cast<double>(kTicksPerSecond)));
}

Property Property::Bool(bool v) { return Property('C', std::string(1, v ? '\1' : '\0')); }
Property Property::Int16(int16_t v) {
  std::string p;
  p.push_back(static_cast<char>(static_cast<uint16_t>(v) & 0xff));
  p.push_back(static_cast<char>(static_cast<uint16_t>(v) >> 8));
  return Property('Y', p);
}
Property Property::Int32(int32_t v) {
  std::string p;
  PutU32(p, static_cast<uint32_t>(v));
  return Property('I', p);
}
Property Property::Int64(int64_t v) {
  std::string p;
  PutU64(p, static_cast<uint64_t>(v));
  return Property('L', p);
}
Property Property::Float(float v) {
  std::string p;
  PutF32(p, v);
  return Property('F', p);
}
Property Property::Double(double v) {
  std::string p;
  PutF64(p, v);
  return Property('D', p);
}
Property Property::String(std::string_view v) {
  std::string p;
  PutU32(p, static_cast<uint32_t>(v.size()));
  p.append(v.data(), v.size());
  return Property('S', p);
}
Property Property::Raw(std::string_view v) {
  Property p = String(v);
  p.type_ = 'R';
  return p;
}
Property Property::FloatArray(const std::vector<float>& v) {
  return Property('f', ArrayPayload(v, 4, [](std::string& o, float x) { PutF32(o, x); }));
}
Property Property::DoubleArray(const std::vector<double>& v) {
  return Property('d', ArrayPayload(v, 8, [](std::string& o, double x) { PutF64(o, x); }));
}
Property Property::Int64Array(const std::vector<int64_t>& v) {
  return Property('l', ArrayPayload(v, 8, [](std::string& o, int64_t x) { PutU64(o, static_cast<uint64_t>(x)); }));
}
Property Property::Int32Array(const std::vector<int32_t>& v) {
  return Property('i', ArrayPayload(v, 4, [](std::string& o, int32_t x) { PutU32(o, static_cast<uint32_t>(x)); }));
}
Property Property::BoolArray(const std::vector<uint8_t>& v) {
  return Property('b', ArrayPayload(v, 1, [](std::string& o, uint8_t x) { PutU8(o, x ? 1 : 0); }));
}

Node& Node::Child(std::string child_name) {
  children.emplace_back(std::move(child_name));
  return children.back();
}

std::string NameClass(std::string_view name, std::string_view cls) {
  std::string s(name);
  s.push_back('\0');
  s.push_back('\1');
  s.append(cls.data(), cls.size());
  return s;
}

Result<std::string> EncodeBinary(const std::list<Node>& top_level, uint32_t version) {
  if (version < 7100 || version >= 7500)
    return InvalidArgument("FBX binary version " + std::to_string(version) + " not supported (7100..7400)");
  std::string out(kHeadMagic, sizeof(kHeadMagic) - 1);
  PutU32(out, version);
  for (const Node& n : top_level) CLOSECAP_RETURN_IF_ERROR(EncodeNode(n, out));
  out.append(kNullRecord, '\0');
  // Footer, as Blender's encode_bin.write() and the FBX SDK lay it out.
  out.append(reinterpret_cast<const char*>(kFootId), sizeof(kFootId));
  out.append(4, '\0');
  size_t pad = ((out.size() + 15) & ~size_t{15}) - out.size();
  if (pad == 0) pad = 16;
  out.append(pad, '\0');
  PutU32(out, version);
  out.append(120, '\0');
  out.append(reinterpret_cast<const char*>(kFootMagic), sizeof(kFootMagic));
  if (out.size() > std::numeric_limits<uint32_t>::max())
    return InvalidArgument("FBX output passes 4 GiB, beyond the 32-bit offsets of FBX 7400");
  return out;
}

namespace {

double WrapNear(double a, double ref) { return a + 2.0 * M_PI * std::round((ref - a) / (2.0 * M_PI)); }

// R = Rz(z) Ry(y) Rx(x):
//   R(2,0) = -sin y, R(2,1) = sin x cos y, R(2,2) = cos x cos y,
//   R(1,0) = sin z cos y, R(0,0) = cos z cos y.
// In gimbal lock (cos y ~ 0) only x - z (y = +90) or x + z (y = -90) is
// defined; x is then taken as `x_lock`.
Vec3 EulerXyz(const Mat3& r, double x_lock) {
  const double cy = std::hypot(r(0, 0), r(1, 0));
  const double y = std::atan2(-r(2, 0), cy);
  if (cy > 1e-12) return Vec3(std::atan2(r(2, 1), r(2, 2)), y, std::atan2(r(1, 0), r(0, 0)));
  // y = +90: R(0,1) = sin(x - z), R(1,1) = cos(x - z); y = -90: R(0,1) = -sin(x + z), R(1,1) = cos(x + z).
  if (y > 0) return Vec3(x_lock, y, x_lock - std::atan2(r(0, 1), r(1, 1)));
  return Vec3(x_lock, y, std::atan2(-r(0, 1), r(1, 1)) - x_lock);
}

}  // namespace

Vec3 EulerXyzFromRotation(const Mat3& r) { return EulerXyz(r, 0.0); }

Vec3 EulerXyzNear(const Mat3& r, const Vec3& previous) {
  const Vec3 a = EulerXyz(r, previous.x());
  // The other solution of the same rotation: (x + pi, pi - y, z + pi).
  const Vec3 b(a.x() + M_PI, M_PI - a.y(), a.z() + M_PI);
  Vec3 best = a;
  double best_d = std::numeric_limits<double>::infinity();
  for (const Vec3& c : {a, b}) {
    Vec3 w(WrapNear(c.x(), previous.x()), WrapNear(c.y(), previous.y()), WrapNear(c.z(), previous.z()));
    const double d = (w - previous).squaredNorm();
    if (d < best_d) {
      best_d = d;
      best = w;
    }
  }
  return best;
}

}  // namespace fbx

// ---------------------------------------------------------------------------
// Scene content.

namespace {

using fbx::NameClass;
using fbx::Node;
using fbx::Property;

constexpr double kRadToDeg = 180.0 / M_PI;
constexpr const char* kArmatureName = "Armature";
constexpr const char* kActorMeshName = "ActorMesh";
constexpr const char* kMaterialName = "closecap_default";

// Deterministic object ids: FNV-1a 64 of "kind\0name", folded into
// [1, 2^62); a collision moves to the next free id (creation order is fixed,
// so the result is too). Stable across takes for the same joint or object.
class FbxIds {
 public:
  int64_t Make(std::string_view kind, std::string_view name) {
    uint64_t h = 1469598103934665603ull;
    auto mix = [&h](std::string_view s) {
      for (unsigned char c : s) {
        h ^= c;
        h *= 1099511628211ull;
      }
    };
    mix(kind);
    mix(std::string_view("\0", 1));
    mix(name);
    int64_t id = static_cast<int64_t>(h & ((uint64_t{1} << 62) - 1));
    if (id == 0) id = 1;
    while (!used_.insert(id).second) id = id + 1 == (int64_t{1} << 62) ? 1 : id + 1;
    return id;
  }

 private:
  std::set<int64_t> used_;
};

// A Properties70 entry: P: name, type, label, flags, values...
Node& P(Node& p70, std::string_view name, std::string_view type, std::string_view label, std::string_view flags) {
  return p70.Child("P").Str(name).Str(type).Str(label).Str(flags);
}

Node& P3(Node& p70, std::string_view name, std::string_view type, std::string_view label, std::string_view flags,
         const Vec3& v) {
  // + 0.0 turns -0 into 0 (cosmetic: dumps read "0", not "-0").
  return P(p70, name, type, label, flags).F64(v.x() + 0.0).F64(v.y() + 0.0).F64(v.z() + 0.0);
}

// 4x4 in FBX units (translation scaled), column-major as Blender writes it.
Mat4 ScaledMatrix(const Rigid3& r, double scale) {
  Mat4 m = r.ToMatrix();
  m.block<3, 1>(0, 3) *= scale;
  return m;
}

std::vector<double> ColumnMajor(const Mat4& m) {
  std::vector<double> v(16);
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r) v[4 * c + r] = m(r, c);
  return v;
}

Vec3 EulerDeg(const Quat& q) { return fbx::EulerXyzFromRotation(q.normalized().toRotationMatrix()) * kRadToDeg; }

// Rotations per key as unwrapped Euler degrees.
std::vector<Vec3> UnwrappedEulerDeg(const std::vector<Quat>& qs) {
  std::vector<Vec3> out;
  out.reserve(qs.size());
  Vec3 prev = Vec3::Zero();
  for (size_t k = 0; k < qs.size(); ++k) {
    const Mat3 r = qs[k].normalized().toRotationMatrix();
    prev = k == 0 ? fbx::EulerXyzFromRotation(r) : fbx::EulerXyzNear(r, prev);
    out.push_back(prev * kRadToDeg);
  }
  return out;
}

struct Builder {
  Builder(const ExportScene& s, const FbxOptions& o) : scene(s), opt(o) {}
  const ExportScene& scene;
  const FbxOptions& opt;
  FbxIds ids;
  Node objects{"Objects"};
  Node connections{"Connections"};
  std::vector<int64_t> key_ticks;
  int64_t layer_id = 0;
  int64_t material_id = 0;

  void ConnectOO(int64_t child, int64_t parent) { connections.Child("C").Str("OO").I64(child).I64(parent); }
  void ConnectOP(int64_t child, int64_t parent, std::string_view prop) {
    connections.Child("C").Str("OP").I64(child).I64(parent).Str(prop);
  }

  // Model with the Properties70 Blender writes; `t` in FBX units, `r_deg` Euler XYZ degrees.
  int64_t AddModel(const std::string& name, std::string_view type, const Vec3& t, const Vec3& r_deg) {
    const int64_t id = ids.Make("Model", name);
    Node& m = objects.Child("Model").I64(id).Str(NameClass(name, "Model")).Str(type);
    m.Child("Version").I32(232);
    Node& p70 = m.Child("Properties70");
    P(p70, "RotationOrder", "enum", "", "").I32(0);  // eEulerXYZ
    P(p70, "RotationActive", "bool", "", "").I32(1);
    P(p70, "InheritType", "enum", "", "").I32(1);  // eInheritRSrs
    P(p70, "ScalingMax", "Vector3D", "Vector", "").F64(0).F64(0).F64(0);
    P(p70, "DefaultAttributeIndex", "int", "Integer", "").I32(0);
    P3(p70, "Lcl Translation", "Lcl Translation", "", "A", t);
    P3(p70, "Lcl Rotation", "Lcl Rotation", "", "A", r_deg);
    P3(p70, "Lcl Scaling", "Lcl Scaling", "", "A", Vec3::Ones());
    m.Child("MultiLayer").I32(0);
    m.Child("MultiTake").I32(0);
    m.Child("Shading").Bool(true);
    m.Child("Culling").Str("CullingOff");
    return id;
  }

  void AddNodeAttribute(int64_t model, const std::string& name, std::string_view type, std::string_view flags) {
    const int64_t id = ids.Make("NodeAttribute", name);
    Node& a = objects.Child("NodeAttribute").I64(id).Str(NameClass(name, "NodeAttribute")).Str(type);
    a.Child("TypeFlags").Str(flags);
    ConnectOO(id, model);
  }

  int64_t AddGeometry(int64_t model, const std::string& name, const SceneMesh& mesh) {
    const int64_t id = ids.Make("Geometry", name);
    Node& g = objects.Child("Geometry").I64(id).Str(NameClass(name, "Geometry")).Str("Mesh");
    g.Child("Properties70");
    g.Child("GeometryVersion").I32(124);
    std::vector<double> verts;
    verts.reserve(mesh.positions.size() * 3);
    for (const auto& p : mesh.positions)
      for (int c = 0; c < 3; ++c) verts.push_back(static_cast<double>(p[c]) * opt.length_scale);
    g.Child("Vertices").Add(Property::DoubleArray(verts));
    std::vector<int32_t> index;
    index.reserve(mesh.triangles.size() * 3);
    for (const auto& t : mesh.triangles) {
      index.push_back(static_cast<int32_t>(t[0]));
      index.push_back(static_cast<int32_t>(t[1]));
      index.push_back(-static_cast<int32_t>(t[2]) - 1);  // last vertex of a polygon: -(i + 1)
    }
    g.Child("PolygonVertexIndex").Add(Property::Int32Array(index));
    std::vector<std::string> layers;
    if (!mesh.normals.empty()) {
      Node& n = g.Child("LayerElementNormal").I32(0);
      n.Child("Version").I32(101);
      n.Child("Name").Str("");
      n.Child("MappingInformationType").Str("ByVertice");
      n.Child("ReferenceInformationType").Str("Direct");
      std::vector<double> normals;
      normals.reserve(mesh.normals.size() * 3);
      for (const auto& v : mesh.normals)
        for (int c = 0; c < 3; ++c) normals.push_back(v[c]);
      n.Child("Normals").Add(Property::DoubleArray(normals));
      layers.push_back("LayerElementNormal");
    }
    if (!mesh.colors.empty()) {
      Node& n = g.Child("LayerElementColor").I32(0);
      n.Child("Version").I32(101);
      n.Child("Name").Str("Col");
      n.Child("MappingInformationType").Str("ByVertice");
      n.Child("ReferenceInformationType").Str("Direct");
      std::vector<double> colors;
      colors.reserve(mesh.colors.size() * 4);
      for (const auto& c : mesh.colors)
        for (int i = 0; i < 4; ++i) colors.push_back(c[i] / 255.0);
      n.Child("Colors").Add(Property::DoubleArray(colors));
      layers.push_back("LayerElementColor");
    }
    {
      // One material for the whole mesh (readers warn about meshes without one).
      Node& n = g.Child("LayerElementMaterial").I32(0);
      n.Child("Version").I32(101);
      n.Child("Name").Str("");
      n.Child("MappingInformationType").Str("AllSame");
      n.Child("ReferenceInformationType").Str("IndexToDirect");
      n.Child("Materials").Add(Property::Int32Array({0}));
      layers.push_back("LayerElementMaterial");
    }
    Node& layer = g.Child("Layer").I32(0);
    layer.Child("Version").I32(100);
    for (const std::string& type : layers) {
      Node& e = layer.Child("LayerElement");
      e.Child("Type").Str(type);
      e.Child("TypedIndex").I32(0);
    }
    ConnectOO(id, model);
    ConnectOO(Material(), model);
    return id;
  }

  // The material shared by every mesh (created on first use): plain Lambert,
  // grey; the vertex colours carry the appearance.
  int64_t Material() {
    if (material_id != 0) return material_id;
    material_id = ids.Make("Material", kMaterialName);
    Node& m = objects.Child("Material").I64(material_id).Str(NameClass(kMaterialName, "Material")).Str("");
    m.Child("Version").I32(102);
    m.Child("ShadingModel").Str("Lambert");
    m.Child("MultiLayer").I32(0);
    Node& p70 = m.Child("Properties70");
    P3(p70, "DiffuseColor", "Color", "", "A", Vec3(0.8, 0.8, 0.8));
    P(p70, "DiffuseFactor", "Number", "", "A").F64(1.0);
    return material_id;
  }

  // Curve node `kind` ("T" or "R") on `model` property `prop`, one key per scene key.
  void AddCurves(int64_t model, const std::string& model_name, std::string_view kind, std::string_view prop,
                 const std::vector<Vec3>& values) {
    const std::string key = model_name + "|" + std::string(kind);
    const int64_t cn = ids.Make("AnimationCurveNode", key);
    Node& n = objects.Child("AnimationCurveNode").I64(cn).Str(NameClass(kind, "AnimCurveNode")).Str("");
    Node& p70 = n.Child("Properties70");
    static const char* kAxis[3] = {"d|X", "d|Y", "d|Z"};
    for (int c = 0; c < 3; ++c) P(p70, kAxis[c], "Number", "", "A").F64(values[0][c]);
    ConnectOO(cn, layer_id);
    ConnectOP(cn, model, prop);
    for (int c = 0; c < 3; ++c) {
      const int64_t id = ids.Make("AnimationCurve", key + "|" + kAxis[c]);
      Node& curve = objects.Child("AnimationCurve").I64(id).Str(NameClass("", "AnimCurve")).Str("");
      std::vector<float> v(values.size());
      for (size_t k = 0; k < values.size(); ++k) v[k] = static_cast<float>(values[k][c]);
      curve.Child("Default").F64(values[0][c]);
      curve.Child("KeyVer").I32(4008);
      curve.Child("KeyTime").Add(Property::Int64Array(key_ticks));
      curve.Child("KeyValueFloat").Add(Property::FloatArray(v));
      // One attribute shared by all keys, as Blender writes it: linear
      // interpolation (1 << 2) with generic clamp-progressive tangents (1 << 8 |
      // 1 << 13 | 1 << 14); KeyAttrDataFloat its (unused) tangent data.
      curve.Child("KeyAttrFlags").Add(Property::Int32Array({1 << 2 | 1 << 8 | 1 << 13 | 1 << 14}));
      curve.Child("KeyAttrDataFloat").Add(Property::FloatArray({0.0f, 0.0f, 9.419963346924634e-30f, 0.0f}));
      curve.Child("KeyAttrRefCount").Add(Property::Int32Array({static_cast<int32_t>(values.size())}));
      ConnectOP(id, cn, kAxis[c]);
    }
  }

  Vec3 Cm(const Vec3& metres) const { return metres * opt.length_scale; }
};

void AddHeaderExtension(std::list<Node>& top) {
  Node& h = top.emplace_back("FBXHeaderExtension");
  h.Child("FBXHeaderVersion").I32(1003);
  h.Child("FBXVersion").I32(static_cast<int32_t>(fbx::kVersion));
  h.Child("EncryptionType").I32(0);
  Node& ts = h.Child("CreationTimeStamp");  // fixed, matching CreationTime below
  ts.Child("Version").I32(1000);
  ts.Child("Year").I32(1970);
  ts.Child("Month").I32(1);
  ts.Child("Day").I32(1);
  ts.Child("Hour").I32(10);
  ts.Child("Minute").I32(0);
  ts.Child("Second").I32(0);
  ts.Child("Millisecond").I32(0);
  h.Child("Creator").Str("closecap");
  top.emplace_back("FileId").Add(Property::Raw(std::string_view(reinterpret_cast<const char*>(fbx::kFileId), 16)));
  top.emplace_back("CreationTime").Str(fbx::kCreationTime);
  top.emplace_back("Creator").Str("closecap");
}

void AddGlobalSettings(std::list<Node>& top, const ExportScene& scene, double length_scale, int64_t stop) {
  const double cm_per_unit = 100.0 / length_scale;
  Node& g = top.emplace_back("GlobalSettings");
  g.Child("Version").I32(1000);
  Node& p70 = g.Child("Properties70");
  P(p70, "UpAxis", "int", "Integer", "").I32(1);
  P(p70, "UpAxisSign", "int", "Integer", "").I32(1);
  P(p70, "FrontAxis", "int", "Integer", "").I32(2);
  P(p70, "FrontAxisSign", "int", "Integer", "").I32(1);
  P(p70, "CoordAxis", "int", "Integer", "").I32(0);
  P(p70, "CoordAxisSign", "int", "Integer", "").I32(1);
  P(p70, "OriginalUpAxis", "int", "Integer", "").I32(1);
  P(p70, "OriginalUpAxisSign", "int", "Integer", "").I32(1);
  P(p70, "UnitScaleFactor", "double", "Number", "").F64(cm_per_unit);
  P(p70, "OriginalUnitScaleFactor", "double", "Number", "").F64(cm_per_unit);
  P(p70, "TimeMode", "enum", "", "").I32(14);  // eCustom
  P(p70, "TimeSpanStart", "KTime", "Time", "").I64(0);
  P(p70, "TimeSpanStop", "KTime", "Time", "").I64(stop);
  P(p70, "CustomFrameRate", "double", "Number", "").F64(scene.fps);
}

// Definitions: one ObjectType per kind present in Objects, in a fixed order,
// with the property templates readers fall back to.
void AddDefinitions(std::list<Node>& top, const Node& objects) {
  std::map<std::string, int> count;
  for (const Node& n : objects.children) ++count[n.name];
  static const char* kOrder[] = {"NodeAttribute", "Geometry", "Model", "Pose", "Material", "Deformer",
                                 "AnimationStack", "AnimationLayer", "AnimationCurveNode", "AnimationCurve"};
  int total = 1;  // GlobalSettings
  for (const auto& kv : count) total += kv.second;
  Node& d = top.emplace_back("Definitions");
  d.Child("Version").I32(100);
  d.Child("Count").I32(total);
  d.Child("ObjectType").Str("GlobalSettings").Child("Count").I32(1);
  for (const char* type : kOrder) {
    auto it = count.find(type);
    if (it == count.end()) continue;
    Node& ot = d.Child("ObjectType").Str(type);
    ot.Child("Count").I32(it->second);
    const std::string t = type;
    if (t == "Model") {
      Node& p70 = ot.Child("PropertyTemplate").Str("FbxNode").Child("Properties70");
      P(p70, "RotationOrder", "enum", "", "").I32(0);
      P(p70, "RotationActive", "bool", "", "").I32(0);
      P(p70, "InheritType", "enum", "", "").I32(0);
      P(p70, "DefaultAttributeIndex", "int", "Integer", "").I32(-1);
      P3(p70, "Lcl Translation", "Lcl Translation", "", "A", Vec3::Zero());
      P3(p70, "Lcl Rotation", "Lcl Rotation", "", "A", Vec3::Zero());
      P3(p70, "Lcl Scaling", "Lcl Scaling", "", "A", Vec3::Ones());
      P(p70, "Visibility", "Visibility", "", "A").F64(1.0);
      P(p70, "Visibility Inheritance", "Visibility Inheritance", "", "").I32(1);
    } else if (t == "AnimationStack") {
      Node& p70 = ot.Child("PropertyTemplate").Str("FbxAnimStack").Child("Properties70");
      P(p70, "Description", "KString", "", "").Str("");
      P(p70, "LocalStart", "KTime", "Time", "").I64(0);
      P(p70, "LocalStop", "KTime", "Time", "").I64(0);
      P(p70, "ReferenceStart", "KTime", "Time", "").I64(0);
      P(p70, "ReferenceStop", "KTime", "Time", "").I64(0);
    } else if (t == "AnimationLayer") {
      Node& p70 = ot.Child("PropertyTemplate").Str("FbxAnimLayer").Child("Properties70");
      P(p70, "Weight", "Number", "", "A").F64(100.0);
      P(p70, "Mute", "bool", "", "").I32(0);
      P(p70, "Solo", "bool", "", "").I32(0);
      P(p70, "Lock", "bool", "", "").I32(0);
      P(p70, "BlendMode", "enum", "", "").I32(0);
    } else if (t == "AnimationCurveNode") {
      Node& p70 = ot.Child("PropertyTemplate").Str("FbxAnimCurveNode").Child("Properties70");
      P(p70, "d", "Compound", "", "");
    }
  }
}

}  // namespace

Status FbxOptions::Check() const {
  if (!std::isfinite(length_scale) || !(length_scale > 0))
    return InvalidArgument("fbx: length_scale must be finite and > 0 (got " + std::to_string(length_scale) + ")");
  return Status::Ok();
}

Result<std::string> EncodeFbx(const ExportScene& scene, const FbxOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  CLOSECAP_RETURN_IF_ERROR(scene.Check().WithContext("fbx"));
  const size_t nk = scene.keys();
  const size_t nj = scene.joints.size();
  if (scene.actor_mesh.positions.size() > static_cast<size_t>(std::numeric_limits<int32_t>::max()))
    return InvalidArgument("fbx: actor mesh has too many vertices for 32-bit indices");
  for (const auto& o : scene.objects)
    if (o.mesh.positions.size() > static_cast<size_t>(std::numeric_limits<int32_t>::max()))
      return InvalidArgument("fbx: object " + o.name + " has too many vertices for 32-bit indices");
  const double s = options.length_scale;
  const std::string take = scene.name.empty() ? std::string("take") : scene.name;

  Builder b(scene, options);
  b.key_ticks.reserve(nk);
  for (double t : scene.key_times_s) b.key_ticks.push_back(fbx::SecondsToTicks(t));
  const int64_t stop = b.key_ticks.back();

  // Animation stack and layer first, so the curve nodes can connect to the layer.
  const int64_t stack_id = b.ids.Make("AnimationStack", take);
  b.layer_id = b.ids.Make("AnimationLayer", take);

  // Armature null at the scene root, identity.
  const int64_t armature = b.AddModel(kArmatureName, "Null", Vec3::Zero(), Vec3::Zero());
  b.AddNodeAttribute(armature, kArmatureName, "Null", "Null");
  b.ConnectOO(armature, 0);

  // Joints: bind-pose locals in Properties70.
  const std::vector<Rigid3> bind = scene.BindPoses();
  std::vector<int64_t> joint_ids(nj);
  for (size_t j = 0; j < nj; ++j) {
    const SceneJoint& jt = scene.joints[j];
    const Rigid3& local_bind = j == 0 ? scene.local[0][0] : jt.rest;
    joint_ids[j] = b.AddModel(jt.name, "LimbNode", b.Cm(local_bind.translation), EulerDeg(local_bind.rotation));
    b.AddNodeAttribute(joint_ids[j], jt.name, "LimbNode", "Skeleton");
    b.ConnectOO(joint_ids[j], jt.parent < 0 ? armature : joint_ids[static_cast<size_t>(jt.parent)]);
  }

  // Actor mesh, skin and bind pose.
  if (!scene.actor_mesh.empty()) {
    const SceneMesh& mesh = scene.actor_mesh;
    const int64_t mesh_model = b.AddModel(kActorMeshName, "Mesh", Vec3::Zero(), Vec3::Zero());
    b.ConnectOO(mesh_model, 0);
    const int64_t geom = b.AddGeometry(mesh_model, kActorMeshName, mesh);
    const Mat4 mesh_global = Mat4::Identity();
    const Mat4 armature_global = Mat4::Identity();
    if (mesh.skinned()) {
      // Per joint: (vertex, weight), vertices ascending, repeated joints of one vertex merged.
      std::vector<std::vector<std::pair<int32_t, double>>> influence(nj);
      for (size_t v = 0; v < mesh.joints.size(); ++v) {
        for (int i = 0; i < 4; ++i) {
          const float w = mesh.weights[v][i];
          if (!(w > 0)) continue;
          auto& list = influence[mesh.joints[v][i]];
          if (!list.empty() && list.back().first == static_cast<int32_t>(v)) list.back().second += w;
          else list.emplace_back(static_cast<int32_t>(v), w);
        }
      }
      const int64_t skin = b.ids.Make("Deformer", kActorMeshName);
      Node& sk = b.objects.Child("Deformer").I64(skin).Str(NameClass(kActorMeshName, "Deformer")).Str("Skin");
      sk.Child("Version").I32(101);
      sk.Child("Link_DeformAcuracy").F64(50.0);
      b.ConnectOO(skin, geom);
      // A cluster for every joint, also those without weights (end sites,
      // unweighted bones): it carries the joint's bind matrix, and assimp then
      // counts every joint as a bone, as it does for take.glb's skin. Blender
      // writes such clusters too, without Indexes/Weights.
      for (size_t j = 0; j < nj; ++j) {
        const std::string& jname = scene.joints[j].name;
        const int64_t cl = b.ids.Make("SubDeformer", jname);
        Node& c = b.objects.Child("Deformer").I64(cl).Str(NameClass(jname, "SubDeformer")).Str("Cluster");
        c.Child("Version").I32(100);
        c.Child("UserData").Str("").Str("");
        std::vector<int32_t> idx;
        std::vector<double> wts;
        for (const auto& [v, w] : influence[j]) {
          idx.push_back(v);
          wts.push_back(w);
        }
        if (!idx.empty()) {
          c.Child("Indexes").Add(Property::Int32Array(idx));
          c.Child("Weights").Add(Property::DoubleArray(wts));
        }
        const Mat4 link = ScaledMatrix(bind[j], s);
        const Mat4 transform = ScaledMatrix(bind[j].Inverse(), s) * mesh_global;
        c.Child("Transform").Add(Property::DoubleArray(ColumnMajor(transform)));
        c.Child("TransformLink").Add(Property::DoubleArray(ColumnMajor(link)));
        c.Child("TransformAssociateModel").Add(Property::DoubleArray(ColumnMajor(armature_global)));
        b.ConnectOO(cl, skin);
        b.ConnectOO(joint_ids[j], cl);
      }
    }
    const int64_t pose = b.ids.Make("Pose", kActorMeshName);
    Node& p = b.objects.Child("Pose").I64(pose).Str(NameClass(kActorMeshName, "Pose")).Str("BindPose");
    p.Child("Type").Str("BindPose");
    p.Child("Version").I32(100);
    p.Child("NbPoseNodes").I32(static_cast<int32_t>(nj + 2));
    auto pose_node = [&p](int64_t id, const Mat4& m) {
      Node& pn = p.Child("PoseNode");
      pn.Child("Node").I64(id);
      pn.Child("Matrix").Add(Property::DoubleArray(ColumnMajor(m)));
    };
    pose_node(mesh_model, mesh_global);
    pose_node(armature, armature_global);
    for (size_t j = 0; j < nj; ++j) pose_node(joint_ids[j], ScaledMatrix(bind[j], s));
  }

  // Objects at the scene root, static transform = key 0.
  std::vector<int64_t> object_ids;
  for (const SceneObject& o : scene.objects) {
    const Rigid3& p0 = o.export_from_object[0];
    const bool has_mesh = !o.mesh.empty();
    const int64_t id = b.AddModel(o.name, has_mesh ? "Mesh" : "Null", b.Cm(p0.translation), EulerDeg(p0.rotation));
    if (has_mesh) b.AddGeometry(id, o.name, o.mesh);
    else b.AddNodeAttribute(id, o.name, "Null", "Null");
    b.ConnectOO(id, 0);
    object_ids.push_back(id);
  }

  // Animation.
  {
    Node& st = b.objects.Child("AnimationStack").I64(stack_id).Str(NameClass(take, "AnimStack")).Str("");
    Node& p70 = st.Child("Properties70");
    P(p70, "LocalStart", "KTime", "Time", "").I64(0);
    P(p70, "LocalStop", "KTime", "Time", "").I64(stop);
    P(p70, "ReferenceStart", "KTime", "Time", "").I64(0);
    P(p70, "ReferenceStop", "KTime", "Time", "").I64(stop);
    b.objects.Child("AnimationLayer").I64(b.layer_id).Str(NameClass(take, "AnimLayer")).Str("").empty_scope = true;
    b.ConnectOO(b.layer_id, stack_id);
  }
  for (size_t j = 0; j < nj; ++j) {
    if (scene.joints[j].end_site) continue;
    const std::string& jname = scene.joints[j].name;
    if (j == 0) {
      std::vector<Vec3> t(nk);
      for (size_t k = 0; k < nk; ++k) t[k] = b.Cm(scene.local[k][0].translation);
      b.AddCurves(joint_ids[0], jname, "T", "Lcl Translation", t);
    }
    std::vector<Quat> q(nk);
    for (size_t k = 0; k < nk; ++k) q[k] = scene.local[k][j].rotation;
    b.AddCurves(joint_ids[j], jname, "R", "Lcl Rotation", UnwrappedEulerDeg(q));
  }
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    const SceneObject& o = scene.objects[i];
    std::vector<Vec3> t(nk);
    std::vector<Quat> q(nk);
    for (size_t k = 0; k < nk; ++k) {
      t[k] = b.Cm(o.export_from_object[k].translation);
      q[k] = o.export_from_object[k].rotation;
    }
    b.AddCurves(object_ids[i], o.name, "T", "Lcl Translation", t);
    b.AddCurves(object_ids[i], o.name, "R", "Lcl Rotation", UnwrappedEulerDeg(q));
  }

  // Assemble the file.
  std::list<Node> top;
  AddHeaderExtension(top);
  AddGlobalSettings(top, scene, s, stop);
  {
    Node& docs = top.emplace_back("Documents");
    docs.Child("Count").I32(1);
    Node& doc = docs.Child("Document").I64(b.ids.Make("Document", take)).Str("Scene").Str("Scene");
    Node& p70 = doc.Child("Properties70");
    P(p70, "SourceObject", "object", "", "");
    P(p70, "ActiveAnimStackName", "KString", "", "").Str(take);
    doc.Child("RootNode").I64(0);
  }
  top.emplace_back("References");
  AddDefinitions(top, b.objects);
  top.push_back(std::move(b.objects));
  top.push_back(std::move(b.connections));
  {
    Node& takes = top.emplace_back("Takes");
    takes.Child("Current").Str(take);
    Node& t = takes.Child("Take").Str(take);
    t.Child("FileName").Str(take + ".tak");
    t.Child("LocalTime").I64(0).I64(stop);
    t.Child("ReferenceTime").I64(0).I64(stop);
  }
  auto bytes = fbx::EncodeBinary(top, fbx::kVersion);
  if (!bytes.ok()) return bytes.status().WithContext("fbx " + take);
  return bytes;
}

Status WriteFbx(const fs::path& path, const ExportScene& scene, const FbxOptions& options) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string bytes, EncodeFbx(scene, options));
  return WriteFileAtomic(path, bytes);
}

}  // namespace closecap::exporter
