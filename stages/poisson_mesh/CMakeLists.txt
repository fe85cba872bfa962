# closecap_poisson_mesh: CGAL Poisson meshing of object scans (CGAL only in poisson_mesh.cpp).
add_library(closecap_poisson_mesh STATIC poisson_mesh.cpp mesh_utils.cpp deterministic_arena.cpp)
target_link_libraries(closecap_poisson_mesh PUBLIC closecap_core closecap_ply PRIVATE CGAL::CGAL)

# `closecap mesh POINTS.ply -o MESH.ply [--faces N] [--no-trim]`
closecap_add_plugin(closecap_mesh_command SOURCES mesh_command.cpp LIBS closecap_poisson_mesh)

# The pipeline stage (object scope): scan_fusion/cloud.ply -> mesh.ply, report.json.
closecap_add_plugin(closecap_stage_poisson_mesh
  SOURCES poisson_mesh_stage.cpp
  LIBS closecap_poisson_mesh closecap_ply)
