# closecap_eval: accuracy metrics against ground truth (pose errors, mesh and
# point-cloud distances, watertightness, penetration). Eigen + closecap_core only.
add_library(closecap_eval STATIC
  mesh.cpp
  triangle_tree.cpp
  metrics.cpp
)
target_link_libraries(closecap_eval PUBLIC closecap_core)
