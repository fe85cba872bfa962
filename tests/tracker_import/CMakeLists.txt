closecap_add_gtest(tracker_import_test
  SOURCES tracker_import_test.cpp
  LIBS closecap_core closecap_tracker_import "$<LINK_LIBRARY:WHOLE_ARCHIVE,closecap_stage_tracker_import>"
  LABEL unit)
