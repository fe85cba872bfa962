// take.fbx: an ExportScene as a binary FBX 7.4 file (version 7400), written
// natively (no FBX SDK): a generic node tree + encoder (namespace fbx) and the
// scene content on top of it.
//
// Binary format (as Blender's io_scene_fbx and assimp read and write it):
// header "Kaydara FBX Binary  \0\x1a\0" + uint32 version; then node records
// {uint32 end_offset (absolute), uint32 num_properties, uint32
// property_list_len, uint8 name_len, name, properties, children, and a
// 13-byte null record after the children (also written for nodes without
// properties, and for nodes flagged empty_scope)}; a null record ends the
// top level; then the footer (Blender's fixed footer id, zero padding to 16-byte
// alignment, version, 120 zero bytes, footer magic). Properties: C bool, Y
// int16, I int32, L int64, F float32, D float64, S string, R raw bytes, and
// arrays f/d/l/i/b {uint32 length, uint32 encoding (always 0: uncompressed),
// uint32 byte length, data}. All little-endian.
//
// Output is deterministic: equal scenes give equal bytes (fixed FileId,
// CreationTime and timestamp, the constants Blender writes; object ids derived
// from each object's kind and name, see FbxIds in fbx_writer.cpp).
//
// Content (docs/export.md):
// - GlobalSettings: y-up (UpAxis 1, FrontAxis 2, CoordAxis 0, all signs +1),
//   lengths = scene metres * length_scale, UnitScaleFactor = 100 / length_scale
//   (centimetres per file unit: 1 for the default length_scale 100),
//   TimeMode 14 (custom) with CustomFrameRate = scene.fps, TimeSpan = the keys.
// - Model "Null" "Armature" at the scene root (identity), holding the joints:
//   one Model "LimbNode" (+ NodeAttribute "LimbNode") per ExportScene joint,
//   parented as the hierarchy (joints[0] under Armature). Properties70 hold the
//   bind pose (rest locals, the root at key 0): Lcl Translation (cm), Lcl
//   Rotation (degrees, RotationOrder 0 = eEulerXYZ, R = Rz * Ry * Rx), Lcl
//   Scaling 1.
// - The actor mesh (when not empty) as Model "Mesh" "ActorMesh" at the scene
//   root (identity) + Geometry (Vertices in cm, triangles, normals and colours
//   ByVertice/Direct), a Deformer "Skin" with one SubDeformer "Cluster" per
//   joint (Indexes/Weights omitted for joints without weights, as Blender
//   does, so that assimp counts every joint as a bone, as for take.glb's
//   skin). TransformLink = the joint's global bind matrix in cm,
//   Transform = inverse(TransformLink) * mesh global, TransformAssociateModel =
//   the Armature's global matrix; 16 doubles column-major), and a Pose
//   "BindPose" listing the mesh, the Armature and every joint.
// - One Model per object at the scene root: "Mesh" with its Geometry, or
//   "Null" (+ NodeAttribute "Null") when its mesh is empty. Every mesh uses
//   one shared grey Lambert Material "closecap_default" (LayerElementMaterial
//   AllSame): the vertex colours carry the appearance.
// - One AnimationStack and AnimationLayer named scene.name. Curve nodes "T"
//   (Lcl Translation) for the root joint and every object, "R" (Lcl Rotation)
//   for every non-end-site joint and every object; three AnimationCurves each
//   (d|X, d|Y, d|Z), one linear key per ExportScene key at round(t * 46186158000)
//   ticks. Euler angles are unwrapped between keys (the closer of the two Euler
//   solutions, shifted by multiples of 360 deg), so curves never jump by 360
//   deg or switch branch; near gimbal lock (y = +-90 deg) x and z still change
//   fast between keys, as any Euler XYZ curve must. Key values are float32
//   (KeyValueFloat); static Properties70 values are doubles.
#pragma once

#include <cstdint>
#include <list>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/fs.h"
#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "stages/export/export_scene.h"

namespace closecap::exporter {

struct FbxOptions {
  // Scene metres -> FBX units. 100 writes centimetres, the unit of
  // MotionBuilder, Maya and the FBX SDK (GlobalSettings UnitScaleFactor 1.0:
  // "1 unit is 1 cm"); Blender's importer turns it back into metres. Other
  // values set UnitScaleFactor = 100 / length_scale (1 -> metres, factor 100).
  double length_scale = 100.0;
  // InvalidArgument unless length_scale is finite and > 0.
  Status Check() const;
};

// The bytes of take.fbx (deterministic). InvalidArgument when scene.Check() or
// options.Check() fails, or when the file would exceed the 4 GiB that 32-bit
// FBX 7400 offsets can address.
Result<std::string> EncodeFbx(const ExportScene& scene, const FbxOptions& options = {});
// EncodeFbx, written atomically (temp file in the same folder, then rename).
Status WriteFbx(const fs::path& path, const ExportScene& scene, const FbxOptions& options = {});

namespace fbx {

constexpr uint32_t kVersion = 7400;
constexpr int64_t kTicksPerSecond = 46186158000;  // FBX time (KTime) units per second

// round(seconds * kTicksPerSecond).
int64_t SecondsToTicks(double seconds);

// One typed property of a node, stored already encoded (type code + payload).
class Property {
 public:
  static Property Bool(bool v);        // C
  static Property Int16(int16_t v);    // Y
  static Property Int32(int32_t v);    // I
  static Property Int64(int64_t v);    // L
  static Property Float(float v);      // F
  static Property Double(double v);    // D
  static Property String(std::string_view v);  // S (may hold "\0\1" name/class separators)
  static Property Raw(std::string_view v);     // R
  static Property FloatArray(const std::vector<float>& v);     // f
  static Property DoubleArray(const std::vector<double>& v);   // d
  static Property Int64Array(const std::vector<int64_t>& v);   // l
  static Property Int32Array(const std::vector<int32_t>& v);   // i
  static Property BoolArray(const std::vector<uint8_t>& v);    // b (0 or 1 per entry)

  char type() const { return type_; }
  const std::string& payload() const { return payload_; }  // the bytes after the type code

 private:
  Property(char type, std::string payload) : type_(type), payload_(std::move(payload)) {}
  char type_;
  std::string payload_;
};

// A node record. Children live in a std::list so references returned by
// Child() stay valid while siblings are added.
struct Node {
  std::string name;
  std::vector<Property> props;
  std::list<Node> children;
  // Write the null record even without children: an explicit empty scope
  // ("Name: props {}"), which assimp requires of AnimationLayer and Blender
  // writes for AnimationStack/AnimationLayer.
  bool empty_scope = false;

  Node() = default;
  explicit Node(std::string n) : name(std::move(n)) {}

  Node& Child(std::string child_name);  // appends an empty child, returns it
  // Property appenders (chainable).
  Node& Bool(bool v) { props.push_back(Property::Bool(v)); return *this; }
  Node& I32(int32_t v) { props.push_back(Property::Int32(v)); return *this; }
  Node& I64(int64_t v) { props.push_back(Property::Int64(v)); return *this; }
  Node& F64(double v) { props.push_back(Property::Double(v)); return *this; }
  Node& Str(std::string_view v) { props.push_back(Property::String(v)); return *this; }
  Node& Add(Property p) { props.push_back(std::move(p)); return *this; }
};

// Header + top-level nodes + null record + footer. InvalidArgument when a
// name is longer than 255 bytes, or the output passes 4 GiB (32-bit offsets
// of versions < 7500; only 7100..7400 are accepted).
Result<std::string> EncodeBinary(const std::list<Node>& top_level, uint32_t version = kVersion);

// "name\0\1class": how FBX binaries spell an object's "Class::name".
std::string NameClass(std::string_view name, std::string_view cls);

// Euler angles (x, y, z) in radians with R = Rz(z) * Ry(y) * Rx(x) (FBX
// eEulerXYZ), y in [-pi/2, pi/2].
Vec3 EulerXyzFromRotation(const Mat3& r);
// The Euler angles of `r` closest to `previous` (radians): the better of the
// two Euler solutions, each angle shifted by multiples of 2 pi; in gimbal lock
// x is kept at previous.x.
Vec3 EulerXyzNear(const Mat3& r, const Vec3& previous);

}  // namespace fbx
}  // namespace closecap::exporter
