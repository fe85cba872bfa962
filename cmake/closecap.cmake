# closecap_add_plugin(NAME SOURCES ... [LIBS ...])
# A plugin is a static library whose objects self-register stages and/or
# command-line commands (CLOSECAP_REGISTER_STAGE / CLOSECAP_REGISTER_COMMAND).
# Every plugin is linked whole-archive into build/bin/closecap, so adding a
# stage never means editing a central list.
function(closecap_add_plugin name)
  cmake_parse_arguments(P "" "" "SOURCES;LIBS" ${ARGN})
  add_library(${name} STATIC ${P_SOURCES})
  target_link_libraries(${name} PUBLIC closecap_core ${P_LIBS})
  set_property(GLOBAL APPEND PROPERTY CLOSECAP_PLUGINS ${name})
endfunction()

# closecap_add_gtest(NAME SOURCES ... LIBS ... LABEL unit|integration|e2e [SERIAL])
# SERIAL: real-time tests (device pacing, recorder throughput) run alone, so a
# parallel ctest does not starve them of CPU.
function(closecap_add_gtest name)
  cmake_parse_arguments(T "SERIAL" "LABEL" "SOURCES;LIBS" ${ARGN})
  set(_serial FALSE)
  if(T_SERIAL)
    set(_serial TRUE)
  endif()
  if(NOT T_LABEL)
    set(T_LABEL unit)
  endif()
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    CLOSECAP_SHARED_DATA="${CLOSECAP_SHARED_DATA}"
    CLOSECAP_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    CLOSECAP_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${name} PROPERTIES LABELS ${T_LABEL} RUN_SERIAL ${_serial} DISCOVERY_TIMEOUT 60)
endfunction()

# Adds every immediate subfolder that has a CMakeLists.txt, in sorted order.
macro(closecap_add_subfolders)
  file(GLOB _cc_subs LIST_DIRECTORIES true RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/*)
  list(SORT _cc_subs)
  foreach(_cc_s ${_cc_subs})
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${_cc_s}/CMakeLists.txt)
      add_subdirectory(${_cc_s})
    endif()
  endforeach()
endmacro()
