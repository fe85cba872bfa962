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
