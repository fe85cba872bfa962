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

# Contact-aware IK post-pass on a synthetic grasp of a cylinder mesh (issue 15).
closecap_add_gtest(contact_test
  SOURCES contact_test.cpp
  LIBS closecap_actor_contact closecap_skeleton closecap_eval closecap_ply
  LABEL unit)

# `closecap ik` on plain files: drives build/bin/closecap (actor-motion's take solved back; bad input).
closecap_add_gtest(ik_command_test
  SOURCES ik_command_test.cpp
  LIBS closecap_skeleton
  LABEL integration)
if(TARGET closecap)
  add_dependencies(ik_command_test closecap)
endif()

# Real human motion (CMU 131_01, tests/data/mocap) retargeted to adult.yaml, full-body rig, LIBERTY noise.
closecap_add_gtest(real_motion_test
  SOURCES real_motion_test.cpp
  LIBS closecap_actor_ik
  LABEL unit)

# Offline smoother (issue 15): jitter vs the truth's on a generated take, no lag, gaps.
closecap_add_gtest(actor_smoother_test
  SOURCES smoother_test.cpp
  LIBS closecap_actor_ik closecap_skeleton
  LABEL unit)
