# closecap_session: the raw session folder format (docs/session_format.md).
add_library(closecap_session STATIC session.cpp)
target_link_libraries(closecap_session PUBLIC closecap_core)
