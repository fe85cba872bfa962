closecap_add_gtest(session_test
  SOURCES session_test.cpp
  LIBS closecap_session
  LABEL unit)
