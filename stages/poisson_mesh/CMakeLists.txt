# closecap_poisson_mesh: Poisson meshing of object scans. PCL's octree Poisson only in octree_poisson.cpp,
# CGAL (normals, Delaunay Poisson, decimation) only in poisson_mesh.cpp.
find_package(PCL REQUIRED COMPONENTS common surface)
add_library(closecap_poisson_mesh STATIC poisson_mesh.cpp octree_poisson.cpp mesh_utils.cpp deterministic_arena.cpp)
set_source_files_properties(octree_poisson.cpp PROPERTIES INCLUDE_DIRECTORIES "${PCL_INCLUDE_DIRS}")
target_link_libraries(closecap_poisson_mesh PUBLIC closecap_core closecap_ply
  PRIVATE CGAL::CGAL TBB::tbb ${PCL_SURFACE_LIBRARIES} ${PCL_COMMON_LIBRARIES})

# `closecap mesh POINTS.ply -o MESH.ply [--faces N] [--no-trim]`
closecap_add_plugin(closecap_mesh_command SOURCES mesh_command.cpp LIBS closecap_poisson_mesh)

# The pipeline stage (object scope): scan_fusion/cloud.ply -> mesh.ply, report.json.
closecap_add_plugin(closecap_stage_poisson_mesh
  SOURCES poisson_mesh_stage.cpp
  LIBS closecap_poisson_mesh closecap_ply)
