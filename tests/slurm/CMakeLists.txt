# The Slurm executor (issue 17) on a real single-node cluster that the tests start (scripts/slurm_local.sh; needs
# root, as CI runs). RESOURCE_LOCK: the tests share the cluster's 2 CPUs and watch their own jobs.
add_executable(slurm_engine_test slurm_engine_test.cpp)
target_link_libraries(slurm_engine_test PRIVATE closecap_core GTest::gtest GTest::gtest_main)
target_compile_definitions(slurm_engine_test PRIVATE
  CLOSECAP_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  CLOSECAP_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
set_target_properties(slurm_engine_test PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
add_dependencies(slurm_engine_test closecap-teststages)
gtest_discover_tests(slurm_engine_test PROPERTIES LABELS integration RESOURCE_LOCK slurm_local TIMEOUT 300
  DISCOVERY_TIMEOUT 60)

# The sample database through Slurm against a local run (one ctest test: the cases share the two runs).
add_executable(slurm_sample_test slurm_sample_test.cpp)
target_link_libraries(slurm_sample_test PRIVATE closecap_core GTest::gtest GTest::gtest_main)
target_compile_definitions(slurm_sample_test PRIVATE
  CLOSECAP_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  CLOSECAP_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
set_target_properties(slurm_sample_test PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
add_dependencies(slurm_sample_test closecap)
add_test(NAME SlurmSample.AllCases COMMAND slurm_sample_test)
set_tests_properties(SlurmSample.AllCases PROPERTIES LABELS e2e TIMEOUT 1800 RESOURCE_LOCK slurm_local)
