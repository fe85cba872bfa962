closecap_add_gtest(poisson_mesh_test
  SOURCES poisson_mesh_test.cpp
  LIBS closecap_poisson_mesh closecap_ply TBB::tbb
  LABEL integration)

# Runs build/bin/closecap mesh end to end.
closecap_add_gtest(mesh_cli_test
  SOURCES mesh_cli_test.cpp
  LIBS closecap_poisson_mesh closecap_ply
  LABEL e2e)
add_dependencies(mesh_cli_test closecap)
