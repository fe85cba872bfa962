#include "stages/export/gltf_writer.h"

// Debian's libtinygltf-dev ships the implementation as libtinygltf.so: the
// header only declares it here.
#include <tiny_gltf.h>

#include <cstring>
#include <sstream>

namespace closecap::exporter {
namespace {

// Appends typed data to buffer 0 as its own bufferView (4-byte aligned) and an
// accessor over it with min/max from the stored values.
class GlbBuilder {
 public:
  explicit GlbBuilder(tinygltf::Model* model) : model_(model) { model_->buffers.resize(1); }

  // `components` values per element, `count` elements; T float, uint8_t, uint16_t or uint32_t.
  template <typename T>
  int Accessor(const std::vector<T>& flat, int components, int type, int target, bool normalized = false,
               bool minmax = true) {
    auto& data = model_->buffers[0].data;
    while (data.size() % 4) data.push_back(0);
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = data.size();
    view.byteLength = flat.size() * sizeof(T);
    if (target) view.target = target;
    const auto* bytes = reinterpret_cast<const unsigned char*>(flat.data());
    data.insert(data.end(), bytes, bytes + view.byteLength);
    model_->bufferViews.push_back(view);

    tinygltf::Accessor a;
    a.bufferView = static_cast<int>(model_->bufferViews.size()) - 1;
    a.byteOffset = 0;
    a.componentType = ComponentType<T>();
    a.normalized = normalized;
    a.count = flat.size() / static_cast<size_t>(components);
    a.type = type;
    if (minmax && a.count > 0) {
      a.minValues.assign(static_cast<size_t>(components), 0.0);
      a.maxValues.assign(static_cast<size_t>(components), 0.0);
      for (int c = 0; c < components; ++c) {
        double lo = static_cast<double>(flat[static_cast<size_t>(c)]), hi = lo;
        for (size_t i = static_cast<size_t>(c); i < flat.size(); i += static_cast<size_t>(components)) {
          lo = std::min(lo, static_cast<double>(flat[i]));
          hi = std::max(hi, static_cast<double>(flat[i]));
        }
        a.minValues[static_cast<size_t>(c)] = lo;
        a.maxValues[static_cast<size_t>(c)] = hi;
      }
    }
    model_->accessors.push_back(a);
    return static_cast<int>(model_->accessors.size()) - 1;
  }

 private:
  template <typename T>
  static int ComponentType() {
    if constexpr (std::is_same_v<T, float>) return TINYGLTF_COMPONENT_TYPE_FLOAT;
    else if constexpr (std::is_same_v<T, uint8_t>) return TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
    else if constexpr (std::is_same_v<T, uint16_t>) return TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
    else return TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
  }
  tinygltf::Model* model_;
};

std::vector<double> Vec(const Vec3& v) { return {v.x(), v.y(), v.z()}; }
std::vector<double> QuatXyzw(const Quat& q) { return {q.x(), q.y(), q.z(), q.w()}; }

// Float unit quaternion (x, y, z, w) appended to `out`, renormalised after the cast.
void PushQuat(const Quat& q, std::vector<float>* out) {
  Eigen::Vector4f v(static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z()),
                    static_cast<float>(q.w()));
  v.normalize();
  out->insert(out->end(), {v[0], v[1], v[2], v[3]});
}

void SetTrs(const Rigid3& p, tinygltf::Node* n) {
  if (p.translation.squaredNorm() > 0) n->translation = Vec(p.translation);
  Quat q = p.rotation.normalized();
  if (q.w() < 0) q.coeffs() *= -1;
  if (q.coeffs() != Quat::Identity().coeffs()) n->rotation = QuatXyzw(q);  // the identity is glTF's default
}

int AddMaterial(tinygltf::Model* model, const std::string& name, const std::array<double, 4>& rgba) {
  tinygltf::Material m;
  m.name = name;
  m.pbrMetallicRoughness.baseColorFactor = {rgba[0], rgba[1], rgba[2], rgba[3]};
  m.pbrMetallicRoughness.metallicFactor = 0.0;
  m.pbrMetallicRoughness.roughnessFactor = 0.9;
  model->materials.push_back(m);
  return static_cast<int>(model->materials.size()) - 1;
}

int AddMesh(tinygltf::Model* model, GlbBuilder* b, const SceneMesh& mesh, const std::string& name, int material) {
  tinygltf::Primitive prim;
  std::vector<float> pos, nrm;
  for (size_t i = 0; i < mesh.positions.size(); ++i) {
    pos.insert(pos.end(), {mesh.positions[i].x(), mesh.positions[i].y(), mesh.positions[i].z()});
    const Eigen::Vector3f n = mesh.normals[i].normalized();
    nrm.insert(nrm.end(), {n.x(), n.y(), n.z()});
  }
  prim.attributes["POSITION"] = b->Accessor(pos, 3, TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER);
  prim.attributes["NORMAL"] = b->Accessor(nrm, 3, TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER);
  if (!mesh.colors.empty()) {
    std::vector<uint8_t> rgba;
    for (const auto& c : mesh.colors) rgba.insert(rgba.end(), c.begin(), c.end());
    prim.attributes["COLOR_0"] =
        b->Accessor(rgba, 4, TINYGLTF_TYPE_VEC4, TINYGLTF_TARGET_ARRAY_BUFFER, /*normalized=*/true);
  }
  if (mesh.skinned()) {
    std::vector<uint16_t> j;
    std::vector<float> w;
    for (size_t i = 0; i < mesh.joints.size(); ++i)
      for (int c = 0; c < 4; ++c) {
        // Unused influences point at joint 0 with weight 0 (the spec's convention).
        j.push_back(mesh.weights[i][c] > 0 ? mesh.joints[i][c] : 0);
        w.push_back(mesh.weights[i][c]);
      }
    prim.attributes["JOINTS_0"] = b->Accessor(j, 4, TINYGLTF_TYPE_VEC4, TINYGLTF_TARGET_ARRAY_BUFFER);
    prim.attributes["WEIGHTS_0"] = b->Accessor(w, 4, TINYGLTF_TYPE_VEC4, TINYGLTF_TARGET_ARRAY_BUFFER);
  }
  std::vector<uint32_t> idx;
  for (const auto& t : mesh.triangles) idx.insert(idx.end(), t.begin(), t.end());
  prim.indices = b->Accessor(idx, 1, TINYGLTF_TYPE_SCALAR, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  prim.material = material;
  tinygltf::Mesh m;
  m.name = name;
  m.primitives.push_back(prim);
  model->meshes.push_back(m);
  return static_cast<int>(model->meshes.size()) - 1;
}

void AddChannel(tinygltf::Animation* anim, int input, int output, int node, const char* path) {
  tinygltf::AnimationSampler s;
  s.input = input;
  s.output = output;
  s.interpolation = "LINEAR";
  anim->samplers.push_back(s);
  tinygltf::AnimationChannel c;
  c.sampler = static_cast<int>(anim->samplers.size()) - 1;
  c.target_node = node;
  c.target_path = path;
  anim->channels.push_back(c);
}

}  // namespace

Status GltfOptions::Check() const {
  if (generator.empty()) return InvalidArgument("glTF generator must not be empty");
  return Status::Ok();
}

Result<std::string> EncodeGlb(const ExportScene& scene, const GltfOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  CLOSECAP_RETURN_IF_ERROR(scene.Check());
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = options.generator;
  GlbBuilder b(&model);
  const int num_joints = static_cast<int>(scene.joints.size());

  // Joints.
  for (const auto& j : scene.joints) {
    tinygltf::Node n;
    n.name = j.name;
    SetTrs(j.rest, &n);
    model.nodes.push_back(n);
  }
  for (int j = 1; j < num_joints; ++j) model.nodes[static_cast<size_t>(scene.joints[j].parent)].children.push_back(j);

  tinygltf::Scene sc;
  sc.name = scene.name;
  sc.nodes.push_back(0);

  // The skinned actor.
  if (!scene.actor_mesh.empty()) {
    tinygltf::Skin skin;
    skin.name = "actor";
    skin.skeleton = 0;
    std::vector<float> ibm;
    for (const Rigid3& g : scene.BindPoses()) {
      const Eigen::Matrix4f m = g.Inverse().ToMatrix().cast<float>();
      for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 4; ++r) ibm.push_back(r == 3 ? (c == 3 ? 1.0f : 0.0f) : m(r, c));  // column-major
    }
    for (int j = 0; j < num_joints; ++j) skin.joints.push_back(j);
    skin.inverseBindMatrices = b.Accessor(ibm, 16, TINYGLTF_TYPE_MAT4, 0, false, /*minmax=*/false);
    model.skins.push_back(skin);
    tinygltf::Node n;
    n.name = "actor_mesh";
    n.mesh = AddMesh(&model, &b, scene.actor_mesh, "actor", AddMaterial(&model, "actor", {0.80, 0.62, 0.50, 1.0}));
    n.skin = 0;
    model.nodes.push_back(n);
    sc.nodes.push_back(static_cast<int>(model.nodes.size()) - 1);
  }

  // Objects.
  std::vector<int> object_node;
  int object_material = -1;
  for (const auto& o : scene.objects) {
    tinygltf::Node n;
    n.name = o.name;
    SetTrs(o.export_from_object.front(), &n);
    if (!o.mesh.empty()) {
      if (object_material < 0) object_material = AddMaterial(&model, "object", {1.0, 1.0, 1.0, 1.0});
      n.mesh = AddMesh(&model, &b, o.mesh, o.name, object_material);
    }
    model.nodes.push_back(n);
    object_node.push_back(static_cast<int>(model.nodes.size()) - 1);
    sc.nodes.push_back(object_node.back());
  }
  model.scenes.push_back(sc);
  model.defaultScene = 0;

  // The animation.
  tinygltf::Animation anim;
  anim.name = scene.name;
  std::vector<float> times;
  for (double t : scene.key_times_s) times.push_back(static_cast<float>(t));
  const int input = b.Accessor(times, 1, TINYGLTF_TYPE_SCALAR, 0);
  for (int j = 0; j < num_joints; ++j) {
    if (scene.joints[j].end_site) continue;
    std::vector<float> rot;
    for (size_t k = 0; k < scene.keys(); ++k) PushQuat(scene.local[k][static_cast<size_t>(j)].rotation, &rot);
    AddChannel(&anim, input, b.Accessor(rot, 4, TINYGLTF_TYPE_VEC4, 0), j, "rotation");
    if (j == 0) {
      std::vector<float> tr;
      for (size_t k = 0; k < scene.keys(); ++k) {
        const Vec3& t = scene.local[k][0].translation;
        tr.insert(tr.end(), {static_cast<float>(t.x()), static_cast<float>(t.y()), static_cast<float>(t.z())});
      }
      AddChannel(&anim, input, b.Accessor(tr, 3, TINYGLTF_TYPE_VEC3, 0), 0, "translation");
    }
  }
  for (size_t o = 0; o < scene.objects.size(); ++o) {
    std::vector<float> tr, rot;
    for (const Rigid3& p : scene.objects[o].export_from_object) {
      tr.insert(tr.end(), {static_cast<float>(p.translation.x()), static_cast<float>(p.translation.y()),
                           static_cast<float>(p.translation.z())});
      PushQuat(p.rotation, &rot);
    }
    AddChannel(&anim, input, b.Accessor(tr, 3, TINYGLTF_TYPE_VEC3, 0), object_node[o], "translation");
    AddChannel(&anim, input, b.Accessor(rot, 4, TINYGLTF_TYPE_VEC4, 0), object_node[o], "rotation");
  }
  model.animations.push_back(anim);
  while (model.buffers[0].data.size() % 4) model.buffers[0].data.push_back(0);

  tinygltf::TinyGLTF writer;
  std::ostringstream os;
  if (!writer.WriteGltfSceneToStream(&model, os, /*prettyPrint=*/false, /*writeBinary=*/true))
    return Internal("export scene " + scene.name + ": tinygltf failed to write the glb");
  return os.str();
}

Result<std::string> EncodeStaticMeshGlb(const SceneMesh& mesh, const std::string& name, const GltfOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  if (mesh.empty() || mesh.triangles.empty()) return InvalidArgument("mesh " + name + ": no triangles");
  if (mesh.skinned()) return InvalidArgument("mesh " + name + ": a static mesh has no skin");
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = options.generator;
  GlbBuilder b(&model);
  tinygltf::Node n;
  n.name = name;
  n.mesh = AddMesh(&model, &b, mesh, name, AddMaterial(&model, "object", {1.0, 1.0, 1.0, 1.0}));
  model.nodes.push_back(n);
  tinygltf::Scene sc;
  sc.name = name;
  sc.nodes.push_back(0);
  model.scenes.push_back(sc);
  model.defaultScene = 0;
  while (model.buffers[0].data.size() % 4) model.buffers[0].data.push_back(0);
  tinygltf::TinyGLTF writer;
  std::ostringstream os;
  if (!writer.WriteGltfSceneToStream(&model, os, /*prettyPrint=*/false, /*writeBinary=*/true))
    return Internal("mesh " + name + ": tinygltf failed to write the glb");
  return os.str();
}

Status WriteGlb(const fs::path& path, const ExportScene& scene, const GltfOptions& options) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string bytes, EncodeGlb(scene, options));
  return WriteFileAtomic(path, bytes);
}

}  // namespace closecap::exporter
