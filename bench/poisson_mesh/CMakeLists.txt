add_executable(poisson_mesh_bench poisson_mesh_bench.cpp)
target_link_libraries(poisson_mesh_bench PRIVATE closecap_poisson_mesh closecap_ply benchmark::benchmark)
target_compile_definitions(poisson_mesh_bench PRIVATE CLOSECAP_SHARED_DATA="${CLOSECAP_SHARED_DATA}"
  CLOSECAP_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
