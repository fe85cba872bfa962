# Issue 19: the arrow between layers points one way. pipeline/ never includes stages/ (nor recorder/, tools/).
add_test(NAME Architecture.PipelineNeverIncludesStages
  COMMAND ${CMAKE_COMMAND} -DROOT=${CMAKE_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layering.cmake)
set_tests_properties(Architecture.PipelineNeverIncludesStages PROPERTIES LABELS unit TIMEOUT 60)
