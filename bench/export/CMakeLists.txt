add_executable(export_bench export_bench.cpp)
target_link_libraries(export_bench PRIVATE closecap_export closecap_skeleton benchmark::benchmark)
target_compile_definitions(export_bench PRIVATE CLOSECAP_SOURCE_DIR_BENCH="${CMAKE_SOURCE_DIR}")
