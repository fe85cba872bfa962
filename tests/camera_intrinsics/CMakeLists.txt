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
