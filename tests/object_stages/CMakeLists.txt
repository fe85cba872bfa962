# scan_fusion + poisson_mesh stages through the engine on every sample object
# (s01 bottle, cup; s02 box, pen), measured with closecap eval's code.
closecap_add_gtest(object_stages_test
  SOURCES object_stages_test.cpp
  LIBS closecap_core closecap_eval_report yaml-cpp
    "$<LINK_LIBRARY:WHOLE_ARCHIVE,closecap_stage_scan_fusion,closecap_stage_poisson_mesh>"
  LABEL e2e)
