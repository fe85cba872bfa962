# Actor IK (issue 4): tracker samples -> skeleton motion. closecap_actor_ik is
# the testable library; the plugin adds the take-scope stage skeleton_ik.
add_library(closecap_actor_ik STATIC actor_ik.cpp smoother.cpp take_frames.cpp sensors_csv.cpp take_outputs.cpp)
target_link_libraries(closecap_actor_ik PUBLIC closecap_core closecap_skeleton closecap_field_calibration
  closecap_tracker_import closecap_take_input)

closecap_add_plugin(closecap_stage_skeleton_ik
  SOURCES skeleton_ik_stage.cpp
  LIBS closecap_actor_ik)

# `closecap ik SENSORS.csv --skeleton S --marker-set M [--actor DIR] -o DIR`: the stage's solve on plain files.
closecap_add_plugin(closecap_ik_command
  SOURCES ik_command.cpp
  LIBS closecap_actor_ik)
# Contact-aware IK post-pass (issue 15): finger capsules vs the objects' Poisson meshes.
add_library(closecap_actor_contact STATIC contact.cpp)
target_link_libraries(closecap_actor_contact PUBLIC closecap_actor_ik closecap_eval closecap_ply)
target_link_libraries(closecap_stage_skeleton_ik PUBLIC closecap_actor_contact)
