closecap_add_gtest(liberty_test
  SOURCES format_test.cpp
  LIBS closecap_liberty
  LABEL unit)
