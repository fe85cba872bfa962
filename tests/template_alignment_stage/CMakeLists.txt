# template_alignment stage: build/bin/closecap run + eval on the sample sessions (e2e),
# and the stage's RawInputs error on a missing Kinect frame (linked in directly).
if(NOT CLOSECAP_WITH_HEAVY)
  return()
endif()
closecap_add_gtest(template_alignment_stage_test
  SOURCES template_alignment_stage_test.cpp
  LIBS closecap_core closecap_eval_report yaml-cpp "$<LINK_LIBRARY:WHOLE_ARCHIVE,closecap_stage_template_alignment>"
  LABEL e2e)
add_dependencies(template_alignment_stage_test closecap)
