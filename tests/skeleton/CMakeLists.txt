closecap_add_gtest(skeleton_test
  SOURCES skeleton_test.cpp motion_test.cpp bvh_test.cpp
  LIBS closecap_skeleton
  LABEL unit)
