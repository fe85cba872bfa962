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
# One ctest test for the whole program (not one per case, as closecap_add_gtest discovers them): every case reads
# the same `closecap run` of the suite's setup (~2.5 min), which would otherwise be repeated per case.
add_executable(export_clients_test export_clients_test.cpp)
target_link_libraries(export_clients_test PRIVATE closecap_export yaml-cpp GTest::gtest GTest::gtest_main)
target_compile_definitions(export_clients_test PRIVATE
  CLOSECAP_SHARED_DATA="${CLOSECAP_SHARED_DATA}"
  CLOSECAP_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  CLOSECAP_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
set_target_properties(export_clients_test PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
add_dependencies(export_clients_test closecap assimp_check)
add_test(NAME ExportClients.AllCases COMMAND export_clients_test)
set_tests_properties(ExportClients.AllCases PROPERTIES LABELS e2e TIMEOUT 1800)
