# closecap_liberty: Polhemus LIBERTY ASCII formatter + streaming parser
# (used by the recorder, the pseudo-terminal simulator, the synthetic session
# generator and the stages that read raw LIBERTY recordings).
add_library(closecap_liberty STATIC
  liberty_format.cpp
)
target_link_libraries(closecap_liberty PUBLIC closecap_core)
