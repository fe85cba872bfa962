# Colour refinement of resting poses: a rendered coloured strip moved by a known shift (unit).
if(NOT CLOSECAP_WITH_HEAVY)
  return()
endif()
closecap_add_gtest(colour_refinement_test
  SOURCES colour_refinement_test.cpp ../world_alignment/render.cpp  # its LookAt
  LIBS closecap_colour_refinement closecap_world_alignment ${OpenCV_LIBS}
  LABEL unit)
target_include_directories(colour_refinement_test PRIVATE ${OpenCV_INCLUDE_DIRS})
