closecap_add_gtest(poisson_mesh_test
  SOURCES poisson_mesh_test.cpp
  LIBS closecap_poisson_mesh closecap_ply
  LABEL integration)
