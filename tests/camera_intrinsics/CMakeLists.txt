# camera_intrinsics stage through the engine (in process, plugins whole-archive):
# synthetic ChArUco frames with known intrinsics in a temporary session; and
# world_alignment on sample session s01 with deliberately wrong nominal
# intrinsics, corrected by the calibration.
closecap_add_gtest(camera_intrinsics_stage_test
  SOURCES camera_intrinsics_stage_test.cpp ../world_alignment/render.cpp
  LIBS closecap_core closecap_session ${OpenCV_LIBS}
       "$<LINK_LIBRARY:WHOLE_ARCHIVE,closecap_stage_camera_intrinsics,closecap_stage_world_alignment>"
  LABEL e2e)
target_include_directories(camera_intrinsics_stage_test PRIVATE ${OpenCV_INCLUDE_DIRS}
  ${CMAKE_CURRENT_SOURCE_DIR}/../world_alignment)

# The simulator's imperfect Kinect (true intrinsics, distortion, depth scale,
# registration) against the lens model and the calibration/depth-scale estimators.
if(CLOSECAP_WITH_HEAVY)
  closecap_add_gtest(synth_calibration_test
    SOURCES synth_calibration_test.cpp
    LIBS closecap_synth closecap_camera_depth_scale closecap_world_alignment ${OpenCV_LIBS}
    LABEL unit)
  target_include_directories(synth_calibration_test PRIVATE ${OpenCV_INCLUDE_DIRS})
endif()

# camera_intrinsics through the engine on a simulated calibration recording (tools/synth renderer):
# intrinsics.yaml against the drawn truth.
if(CLOSECAP_WITH_HEAVY)
  closecap_add_gtest(camera_intrinsics_synth_stage_test
    SOURCES synth_stage_test.cpp
    LIBS closecap_core closecap_session closecap_synth yaml-cpp
         "$<LINK_LIBRARY:WHOLE_ARCHIVE,closecap_stage_camera_intrinsics>"
    LABEL integration)
endif()
