# Colour refinement of resting poses: a rendered coloured strip moved by a known shift (unit).
if(NOT CLOSECAP_WITH_HEAVY)
  return()
endif()
closecap_add_gtest(colour_refinement_test
  SOURCES colour_refinement_test.cpp
  LIBS closecap_colour_refinement
  LABEL unit)
