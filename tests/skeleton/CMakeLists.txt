closecap_add_gtest(skeleton_test
  SOURCES skeleton_test.cpp motion_test.cpp bvh_test.cpp ik_test.cpp
  LIBS closecap_skeleton
  LABEL unit)

# Runs build/bin/closecap actor-motion end to end.
closecap_add_gtest(actor_command_test
  SOURCES actor_command_test.cpp
  LIBS closecap_core
  LABEL integration)
if(TARGET closecap)
  add_dependencies(actor_command_test closecap)
endif()
