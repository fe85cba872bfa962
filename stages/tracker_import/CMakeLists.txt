# Stage tracker_import: a take's raw LIBERTY bytes -> samples with host times.
closecap_add_plugin(closecap_stage_tracker_import
  SOURCES tracker_import.cpp tracker_import_stage.cpp
  LIBS closecap_liberty closecap_session)
