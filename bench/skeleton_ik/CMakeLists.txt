# skeleton_ik solver speed: sparse vs the pre-issue-15 dense solver vs Ceres, same run (issue 15).
if(NOT CLOSECAP_WITH_HEAVY)
  return()  # Ceres comes with the heavy dependencies
endif()
add_executable(skeleton_ik_bench skeleton_ik_bench.cpp ceres_ik.cpp)
target_link_libraries(skeleton_ik_bench PRIVATE closecap_actor_ik closecap_skeleton Ceres::ceres benchmark::benchmark)
target_compile_definitions(skeleton_ik_bench PRIVATE CLOSECAP_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
set_target_properties(skeleton_ik_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
