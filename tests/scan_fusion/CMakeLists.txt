closecap_add_gtest(scan_fusion_test
  SOURCES scan_fusion_test.cpp
  LIBS closecap_scan_fusion closecap_ply
  LABEL integration)

# Scan fusion of a simulated box scan (tools/synth) with a depth scale error and
# lens distortion: the cloud is on the box only when both are honoured.
if(CLOSECAP_WITH_HEAVY)
  closecap_add_gtest(scan_fusion_synth_test
    SOURCES synth_depth_scale_test.cpp
    LIBS closecap_scan_fusion closecap_synth
    LABEL integration)
endif()
