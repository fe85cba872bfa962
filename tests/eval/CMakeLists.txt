closecap_add_gtest(eval_test
  SOURCES metrics_test.cpp
  LIBS closecap_eval
  LABEL unit)

# The motion generator grasping a triangle mesh through MeshSignedDistance.
closecap_add_gtest(eval_grasp_test
  SOURCES mesh_grasp_test.cpp
  LIBS closecap_eval closecap_skeleton
  LABEL unit)
