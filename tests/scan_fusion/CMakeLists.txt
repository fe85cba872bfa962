closecap_add_gtest(scan_fusion_test
  SOURCES scan_fusion_test.cpp
  LIBS closecap_scan_fusion closecap_ply
  LABEL integration)
