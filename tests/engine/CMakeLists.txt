add_library(closecap_test_stages STATIC test_stages.cpp)
target_link_libraries(closecap_test_stages PUBLIC closecap_core)

# closecap-teststages: the real CLI with the test stages (for child-process tests).
add_executable(closecap-teststages teststages_main.cpp)
target_link_libraries(closecap-teststages PRIVATE closecap_core
  "$<LINK_LIBRARY:WHOLE_ARCHIVE,closecap_test_stages,closecap_engine_commands>")

closecap_add_gtest(engine_test
  SOURCES engine_test.cpp
  LIBS closecap_core "$<LINK_LIBRARY:WHOLE_ARCHIVE,closecap_test_stages>"
  LABEL integration)
add_dependencies(engine_test closecap-teststages)
