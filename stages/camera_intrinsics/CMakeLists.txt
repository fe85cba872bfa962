# Stage camera_intrinsics (session scope): ChArUco calibration of the Kinect
# colour camera from the session's camera_calibration recordings, and the depth
# scale from the board seen in depth (closecap_camera_depth_scale).
add_library(closecap_camera_depth_scale STATIC depth_scale.cpp)
target_link_libraries(closecap_camera_depth_scale PUBLIC closecap_core closecap_world_alignment
  PRIVATE ${OpenCV_LIBS})
target_include_directories(closecap_camera_depth_scale SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

closecap_add_plugin(closecap_stage_camera_intrinsics
  SOURCES camera_intrinsics_stage.cpp
  LIBS closecap_camera_depth_scale closecap_world_alignment closecap_session yaml-cpp ${OpenCV_LIBS})
