# actor_calibration on a synthetic true actor (issue 15); the range of motion comes from the simulator.
if(NOT CLOSECAP_WITH_HEAVY)
  return()
endif()
closecap_add_gtest(actor_calibration_test
  SOURCES actor_calibration_test.cpp
  LIBS closecap_actor_calibration closecap_synth
  LABEL unit)
if(TARGET closecap)
  add_dependencies(actor_calibration_test closecap)  # the CLI test drives build/bin/closecap
endif()
