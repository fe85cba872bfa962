# Actor IK (issue 4): tracker samples -> skeleton motion. closecap_actor_ik is
# the testable library; the plugin adds the take-scope stage skeleton_ik.
add_library(closecap_actor_ik STATIC actor_ik.cpp take_frames.cpp)
target_link_libraries(closecap_actor_ik PUBLIC closecap_core closecap_skeleton closecap_field_calibration
  closecap_tracker_import closecap_take_input)

closecap_add_plugin(closecap_stage_skeleton_ik
  SOURCES skeleton_ik_stage.cpp
  LIBS closecap_actor_ik)
