closecap_add_gtest(eval_report_test
  SOURCES eval_report_test.cpp eval_actor_test.cpp eval_io_test.cpp
  LIBS closecap_eval_report
  LABEL unit)

# Runs build/bin/closecap (run + eval) on sample session s01.
closecap_add_gtest(eval_e2e_test
  SOURCES eval_e2e_test.cpp
  LIBS closecap_core yaml-cpp
  LABEL e2e)
add_dependencies(eval_e2e_test closecap)
