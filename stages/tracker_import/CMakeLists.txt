# Tracker import: a recording's raw LIBERTY bytes -> samples with host times.
add_library(closecap_tracker_import STATIC tracker_import.cpp)
target_link_libraries(closecap_tracker_import PUBLIC closecap_core closecap_liberty closecap_session)

# The pipeline stage (take scope).
closecap_add_plugin(closecap_stage_tracker_import
  SOURCES tracker_import_stage.cpp
  LIBS closecap_tracker_import)
