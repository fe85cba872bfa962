# Export (issue 13): unit tests of the scene, the glTF and FBX writers, and the
# real clients (Khronos validator, Blender, assimp) on exported sample takes.
closecap_add_gtest(export_test
  SOURCES take_scene_test.cpp fbx_writer_test.cpp
  LIBS closecap_export TinyGLTF::TinyGLTF
  LABEL unit)

# A second, independent reader of take.glb / take.fbx (prints JSON: meshes, bones, keys).
find_package(assimp CONFIG REQUIRED)  # scripts/install_deps.sh installs libassimp-dev
add_executable(assimp_check assimp_check.cpp)
target_link_libraries(assimp_check PRIVATE assimp::assimp nlohmann_json::nlohmann_json)
set_target_properties(assimp_check PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)

# The real clients on sample takes exported by `closecap run` (validator, Blender, assimp).
closecap_add_gtest(export_clients_test
  SOURCES export_clients_test.cpp
  LIBS closecap_export yaml-cpp
  LABEL e2e)
add_dependencies(export_clients_test closecap assimp_check)
