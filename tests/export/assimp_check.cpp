// assimp_check FILE: imports FILE (glTF 2.0 / GLB, FBX, BVH, ... anything the
// Open Asset Import Library reads) and prints what assimp saw as one JSON
// object, for the export tests to compare with what closecap wrote:
//
//   {"file", "num_meshes", "num_vertices", "num_faces",
//    "meshes": [{"name", "num_vertices", "num_faces", "num_bones"}],
//    "num_bones": distinct aiMesh::mBones names over all meshes, "bones": [...],
//    "num_nodes", "num_animations",
//    "animations": [{"name", "ticks_per_second", "duration_ticks", "num_channels",
//                    "channels": [{"node", "num_position_keys", "num_rotation_keys",
//                                  "num_scaling_keys"}]}],
//    "metadata": {key: value}}   (the scene's metadata, e.g. FBX UnitScaleFactor)
//
// Only aiProcess_ValidateDataStructure is applied, so faces are the file's
// polygons and vertices are assimp's (FBX and OBJ split them per face corner).
// Exit status: 0 imported, 1 import failed (prints {"file", "error"}), 2 usage.
//
// Build: g++ -std=c++17 assimp_check.cpp -lassimp  (Debian 12: libassimp-dev,
// nlohmann-json3-dev); in CMake: find_package(assimp CONFIG REQUIRED) and
// target_link_libraries(assimp_check PRIVATE assimp::assimp).

#include <cstdio>
#include <iostream>
#include <set>
#include <string>

#include <assimp/Importer.hpp>
#include <assimp/metadata.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <nlohmann/json.hpp>

namespace {

using nlohmann::json;

std::string Str(const aiString& s) { return std::string(s.C_Str(), s.length); }

unsigned CountNodes(const aiNode* node) {
  if (node == nullptr) return 0;
  unsigned n = 1;
  for (unsigned i = 0; i < node->mNumChildren; ++i) n += CountNodes(node->mChildren[i]);
  return n;
}

json MetadataValue(const aiMetadata& md, unsigned i) {
  const aiMetadataEntry& e = md.mValues[i];
  if (e.mData == nullptr) return nullptr;
  switch (e.mType) {
    case AI_BOOL: return *static_cast<const bool*>(e.mData);
    case AI_INT32: return *static_cast<const int32_t*>(e.mData);
    case AI_UINT64: return *static_cast<const uint64_t*>(e.mData);
    case AI_FLOAT: return *static_cast<const float*>(e.mData);
    case AI_DOUBLE: return *static_cast<const double*>(e.mData);
    case AI_AISTRING: return Str(*static_cast<const aiString*>(e.mData));
    case AI_AIVECTOR3D: {
      const auto& v = *static_cast<const aiVector3D*>(e.mData);
      return json::array({v.x, v.y, v.z});
    }
    case AI_AIMETADATA: {
      const auto& sub = *static_cast<const aiMetadata*>(e.mData);
      json o = json::object();
      for (unsigned k = 0; k < sub.mNumProperties; ++k) o[Str(sub.mKeys[k])] = MetadataValue(sub, k);
      return o;
    }
    default: return nullptr;
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2 || std::string(argv[1]) == "-h" || std::string(argv[1]) == "--help") {
    std::fprintf(stderr, "usage: assimp_check FILE\n");
    return 2;
  }
  const std::string file = argv[1];
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(file, aiProcess_ValidateDataStructure);
  if (scene == nullptr) {
    std::cout << json{{"file", file}, {"error", importer.GetErrorString()}}.dump() << "\n";
    return 1;
  }

  json out;
  out["file"] = file;
  out["incomplete"] = (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE) != 0;
  unsigned vertices = 0, faces = 0;
  std::set<std::string> bones;
  json meshes = json::array();
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* mesh = scene->mMeshes[m];
    vertices += mesh->mNumVertices;
    faces += mesh->mNumFaces;
    for (unsigned b = 0; b < mesh->mNumBones; ++b) bones.insert(Str(mesh->mBones[b]->mName));
    meshes.push_back({{"name", Str(mesh->mName)},
                      {"num_vertices", mesh->mNumVertices},
                      {"num_faces", mesh->mNumFaces},
                      {"num_bones", mesh->mNumBones}});
  }
  out["num_meshes"] = scene->mNumMeshes;
  out["num_vertices"] = vertices;
  out["num_faces"] = faces;
  out["meshes"] = meshes;
  out["num_bones"] = bones.size();
  out["bones"] = bones;
  out["num_nodes"] = CountNodes(scene->mRootNode);

  json animations = json::array();
  for (unsigned a = 0; a < scene->mNumAnimations; ++a) {
    const aiAnimation* anim = scene->mAnimations[a];
    json channels = json::array();
    for (unsigned c = 0; c < anim->mNumChannels; ++c) {
      const aiNodeAnim* ch = anim->mChannels[c];
      channels.push_back({{"node", Str(ch->mNodeName)},
                          {"num_position_keys", ch->mNumPositionKeys},
                          {"num_rotation_keys", ch->mNumRotationKeys},
                          {"num_scaling_keys", ch->mNumScalingKeys}});
    }
    animations.push_back({{"name", Str(anim->mName)},
                          {"ticks_per_second", anim->mTicksPerSecond},
                          {"duration_ticks", anim->mDuration},
                          {"num_channels", anim->mNumChannels},
                          {"channels", channels}});
  }
  out["num_animations"] = scene->mNumAnimations;
  out["animations"] = animations;

  json metadata = json::object();
  if (scene->mMetaData != nullptr) {
    for (unsigned i = 0; i < scene->mMetaData->mNumProperties; ++i)
      metadata[Str(scene->mMetaData->mKeys[i])] = MetadataValue(*scene->mMetaData, i);
  }
  out["metadata"] = metadata;
  std::cout << out.dump() << "\n";
  return 0;
}
