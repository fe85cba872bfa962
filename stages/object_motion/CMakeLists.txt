# Object motion (issue 4): the object sensors' samples + template_alignment's
# object_from_marker -> world_from_object per tracker frame.
add_library(closecap_object_motion STATIC object_motion.cpp)
target_link_libraries(closecap_object_motion PUBLIC closecap_core closecap_take_input)

closecap_add_plugin(closecap_stage_object_motion
  SOURCES object_motion_stage.cpp
  LIBS closecap_object_motion)
