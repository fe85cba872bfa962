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
