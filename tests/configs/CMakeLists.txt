# Issue 12: the database configs carry only the operator's knowledge (tests/configs/config_leak_test.py).
find_package(Python3 COMPONENTS Interpreter)
if(NOT Python3_Interpreter_FOUND)
  message(STATUS "tests/configs: no python3, config leak checks not registered")
  return()
endif()

# Always: scripts/make_sample_configs.py's output (generated into the build dir, twice: byte-identical) has no
# value of a sample session's gt/ that is not also in the operator plan (configs/scenes).
add_test(NAME ConfigLeak.GeneratedConfigs
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/config_leak_test.py
          --configs ${CMAKE_CURRENT_BINARY_DIR}/generated_configs --generate
          --sessions ${CMAKE_SOURCE_DIR}/sample_sessions --scenes ${CMAKE_SOURCE_DIR}/configs/scenes)
set_tests_properties(ConfigLeak.GeneratedConfigs PROPERTIES LABELS unit TIMEOUT 120)

# The checker itself: gt values planted in clean generated configs are flagged (and nothing else).
add_test(NAME ConfigLeak.CatchesPlantedGtValues
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/config_leak_test.py --self-test
          --sessions ${CMAKE_SOURCE_DIR}/sample_sessions --scenes ${CMAKE_SOURCE_DIR}/configs/scenes)
set_tests_properties(ConfigLeak.CatchesPlantedGtValues PROPERTIES LABELS unit TIMEOUT 120)

# The repository's own configs/: no gt leak and configs/sample.yaml + configs/layouts equal the generator's
# output (on by default since configs/ is generated).
option(CLOSECAP_CONFIG_LEAK_CHECK_REPO "Check configs/ for values read from gt/ (issue 12)" ON)
if(CLOSECAP_CONFIG_LEAK_CHECK_REPO)
  add_test(NAME ConfigLeak.RepositoryConfigs
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/config_leak_test.py
            --configs ${CMAKE_SOURCE_DIR}/configs --expect-generated
            --sessions ${CMAKE_SOURCE_DIR}/sample_sessions --scenes ${CMAKE_SOURCE_DIR}/configs/scenes)
  set_tests_properties(ConfigLeak.RepositoryConfigs PROPERTIES LABELS unit TIMEOUT 120)
endif()
