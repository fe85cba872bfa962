# Stage camera_intrinsics (session scope): ChArUco calibration of the Kinect
# colour camera from the session's camera_calibration recordings.
closecap_add_plugin(closecap_stage_camera_intrinsics
  SOURCES camera_intrinsics_stage.cpp
  LIBS closecap_world_alignment closecap_session yaml-cpp)
