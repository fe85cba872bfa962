# closecap_liberty: Polhemus LIBERTY ASCII formatter + streaming parser
# (used by the recorder, the pseudo-terminal simulator, the synthetic session
# generator and the stages that read raw LIBERTY recordings).
add_library(closecap_liberty STATIC
  liberty_format.cpp
  liberty_parser.cpp
  liberty_synthetic.cpp
)
target_link_libraries(closecap_liberty PUBLIC closecap_core)

# `closecap liberty2csv` (linked whole-archive into build/bin/closecap).
closecap_add_plugin(closecap_liberty_cli
  SOURCES liberty2csv_command.cpp
  LIBS closecap_liberty yaml-cpp)
