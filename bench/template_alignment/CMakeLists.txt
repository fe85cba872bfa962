if(NOT CLOSECAP_WITH_HEAVY)
  return()
endif()
add_executable(bench_template_alignment bench_template_alignment.cpp)
target_link_libraries(bench_template_alignment PRIVATE closecap_template_alignment benchmark::benchmark)
target_compile_definitions(bench_template_alignment PRIVATE CLOSECAP_SHARED_DATA="${CLOSECAP_SHARED_DATA}")

# The stage on the sample takes (needs a processed configs/sample.yaml database, TA_BENCH_DB).
add_executable(bench_template_alignment_takes bench_template_alignment_takes.cpp)
target_link_libraries(bench_template_alignment_takes PRIVATE closecap_core closecap_eval_report benchmark::benchmark
  "$<LINK_LIBRARY:WHOLE_ARCHIVE,closecap_stage_template_alignment>")
target_compile_definitions(bench_template_alignment_takes PRIVATE CLOSECAP_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# Global registration vs Open3D's RANSAC on the real bunny scan pairs, same run (issue 16).
add_executable(global_registration_bench bench_global_registration.cpp)
target_link_libraries(global_registration_bench PRIVATE closecap_template_alignment benchmark::benchmark nlohmann_json::nlohmann_json)
target_compile_definitions(global_registration_bench PRIVATE CLOSECAP_SHARED_DATA="${CLOSECAP_SHARED_DATA}"
  CLOSECAP_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
set_target_properties(global_registration_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
