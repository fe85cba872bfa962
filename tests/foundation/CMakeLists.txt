closecap_add_gtest(foundation_test
  SOURCES hash_test.cpp fs_test.cpp config_test.cpp polygon2d_test.cpp
  LIBS closecap_core
  LABEL unit)
