# The layering rule of the project (README, "Layout"): pipeline/ is the engine and the shared foundation and
# never includes stages/ (nor recorder/ or tools/). Fails naming every file and line that does.
#   cmake -DROOT=<source dir> -P check_layering.cmake
file(GLOB_RECURSE files RELATIVE ${ROOT} ${ROOT}/pipeline/*.h ${ROOT}/pipeline/*.cpp)
list(SORT files)
set(bad "")
foreach(f ${files})
  file(STRINGS ${ROOT}/${f} lines REGEX "^[ \t]*#[ \t]*include[ \t]*[<\"](stages|recorder|tools)/")
  foreach(l ${lines})
    string(APPEND bad "  ${f}: ${l}\n")
  endforeach()
endforeach()
list(LENGTH files n)
if(bad)
  message(FATAL_ERROR "pipeline/ must not include stages/, recorder/ or tools/:\n${bad}")
endif()
message(STATUS "layering: ${n} files of pipeline/ include nothing above them")
