add_executable(eval_bench eval_bench.cpp)
target_link_libraries(eval_bench PRIVATE closecap_eval closecap_skeleton benchmark::benchmark)
target_compile_definitions(eval_bench PRIVATE CLOSECAP_SOURCE_DIR_BENCH="${CMAKE_SOURCE_DIR}")
