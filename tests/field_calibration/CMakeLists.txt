closecap_add_gtest(field_calibration_test
  SOURCES field_calibration_test.cpp
  LIBS closecap_field_calibration
  LABEL unit)

closecap_add_gtest(field_calibration_cli_test
  SOURCES field_calibration_cli_test.cpp
  LIBS closecap_field_calibration
  LABEL integration)
# The CLI test runs build/bin/closecap.
add_dependencies(field_calibration_cli_test closecap)

closecap_add_gtest(pole_survey_test
  SOURCES pole_survey_test.cpp
  LIBS closecap_field_calibration
  LABEL unit)
