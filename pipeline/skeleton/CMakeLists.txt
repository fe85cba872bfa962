# closecap_skeleton: the actor model (skeleton, marker sets, forward kinematics,
# IK, BVH export) and the synthetic motion generator. Eigen + yaml-cpp only.
add_library(closecap_skeleton STATIC
  skeleton.cpp
  marker_set.cpp
  bvh.cpp
  ik.cpp
  motion.cpp
)
target_link_libraries(closecap_skeleton PUBLIC closecap_core)

# `closecap actor-motion`: generate a grasp take and write BVH (for Blender) and
# per-frame sensor poses (CSV), to look at what the generator produces.
closecap_add_plugin(closecap_actor_command
  SOURCES actor_command.cpp
  LIBS closecap_skeleton)
