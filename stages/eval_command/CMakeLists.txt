# `closecap eval` (issue 4): compares a processed database with a simulated
# session's ground truth. closecap_eval_report is the testable library; the
# plugin only adds the command line.
add_library(closecap_eval_report STATIC eval_report.cpp eval_actor.cpp eval_actor_calibration.cpp eval_io.cpp)
target_link_libraries(closecap_eval_report PUBLIC closecap_core closecap_field_calibration
  closecap_eval closecap_ply closecap_tracker_import closecap_skeleton)

closecap_add_plugin(closecap_eval_command
  SOURCES eval_command.cpp
  LIBS closecap_eval_report)
