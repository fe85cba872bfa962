# Stand-alone tools with their own folder (closecap-synth).
add_subdirectory(synth)

# build/bin/closecap: every plugin (stages and commands) linked whole-archive,
# so their self-registration runs.
get_property(_plugins GLOBAL PROPERTY CLOSECAP_PLUGINS)
add_executable(closecap closecap_main.cpp)
target_link_libraries(closecap PRIVATE closecap_core)
if(_plugins)
  target_link_libraries(closecap PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,${_plugins}>")
endif()
