# scan_fusion + poisson_mesh stages through the engine on sample session s01's bottle scan.
closecap_add_gtest(object_stages_test
  SOURCES object_stages_test.cpp
  LIBS closecap_core closecap_ply closecap_eval
    "$<LINK_LIBRARY:WHOLE_ARCHIVE,closecap_stage_scan_fusion,closecap_stage_poisson_mesh>"
  LABEL e2e)
