# closecap_synth: the simulator that writes raw sessions with ground truth
# (docs/synth_scene.md, docs/ground_truth.md); closecap-synth: its command line.
if(NOT CLOSECAP_WITH_HEAVY)
  return()
endif()
find_package(PNG REQUIRED)
add_library(closecap_synth STATIC
  scene.cpp
  distortion.cpp
  mesh.cpp
  render.cpp
  calibration.cpp
  motion.cpp
  rom_motion.cpp
  actor_mesh.cpp
  synth.cpp
)
target_link_libraries(closecap_synth PUBLIC closecap_core closecap_liberty closecap_session closecap_skeleton
  PRIVATE opencv_core opencv_imgproc opencv_aruco PNG::PNG)
target_include_directories(closecap_synth PRIVATE ${OpenCV_INCLUDE_DIRS})

add_executable(closecap-synth main.cpp)
target_link_libraries(closecap-synth PRIVATE closecap_synth)
