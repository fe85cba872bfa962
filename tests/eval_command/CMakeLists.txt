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

# The transmitter-frame survey schema through the field_calibration stage (s01, the survey taken from gt).
closecap_add_gtest(transmitter_frame_survey_test
  SOURCES transmitter_frame_survey_test.cpp
  LIBS closecap_core yaml-cpp
  LABEL e2e)
add_dependencies(transmitter_frame_survey_test closecap)
