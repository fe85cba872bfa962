if(NOT CLOSECAP_WITH_HEAVY)
  return()
endif()
closecap_add_gtest(synth_physics_test
  SOURCES render_test.cpp distortion_test.cpp
  LIBS closecap_synth opencv_core opencv_imgproc opencv_aruco
  LABEL unit)
closecap_add_gtest(synth_session_test
  SOURCES session_test.cpp
  LIBS closecap_synth closecap_liberty closecap_session
  LABEL integration)
closecap_add_gtest(synth_samples_test
  SOURCES samples_test.cpp
  LIBS closecap_core closecap_skeleton closecap_eval closecap_ply
  LABEL e2e)
add_dependencies(synth_samples_test closecap-synth)
closecap_add_gtest(synth_actor_render_test
  SOURCES actor_render_test.cpp
  LIBS closecap_synth closecap_skeleton opencv_core opencv_imgproc opencv_aruco  # render.h includes calibration.h (OpenCV)
  LABEL integration)
closecap_add_gtest(synth_honest_test
  SOURCES honest_test.cpp
  LIBS closecap_synth closecap_skeleton closecap_session opencv_core opencv_imgproc opencv_imgcodecs opencv_aruco
  LABEL integration)
