# Export (issue 13): a take as take.glb (tinygltf), take.fbx (native binary
# FBX 7.4 writer, fbx_writer.cpp) and motion.bvh. closecap_export is the
# testable library; the plugins add the take-scope stage `export` and the
# `closecap export` command on plain files.
add_library(closecap_export STATIC export_scene.cpp take_scene.cpp gltf_writer.cpp fbx_writer.cpp take_export.cpp)
target_link_libraries(closecap_export PUBLIC closecap_core closecap_skeleton closecap_ply PRIVATE TinyGLTF::TinyGLTF)

closecap_add_plugin(closecap_stage_export SOURCES export_stage.cpp LIBS closecap_export closecap_session)
closecap_add_plugin(closecap_export_command SOURCES export_command.cpp LIBS closecap_export)
