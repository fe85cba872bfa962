closecap_add_gtest(take_input_test
  SOURCES take_input_test.cpp
  LIBS closecap_take_input
  LABEL unit)
