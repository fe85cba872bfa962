closecap_add_gtest(actor_ik_test
  SOURCES actor_ik_test.cpp object_motion_test.cpp
  LIBS closecap_actor_ik closecap_object_motion
  LABEL unit)

# Runs build/bin/closecap on the sample sessions (skeleton_ik, object_motion, eval).
closecap_add_gtest(skeleton_ik_e2e_test
  SOURCES skeleton_ik_e2e_test.cpp
  LIBS closecap_object_motion yaml-cpp
  LABEL e2e)
if(TARGET closecap)
  add_dependencies(skeleton_ik_e2e_test closecap)
endif()
