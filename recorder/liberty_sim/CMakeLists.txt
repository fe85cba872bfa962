# closecap-liberty-sim: pseudo-terminal LIBERTY simulator (tests, demos).
add_executable(closecap-liberty-sim liberty_sim.cpp)
target_link_libraries(closecap-liberty-sim PRIVATE closecap_liberty closecap_core)
