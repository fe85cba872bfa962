# closecap_scan_fusion: posed RGB-D frames -> coloured oriented point cloud.
# PCL only in scan_fusion.cpp, OpenCV (imgcodecs) only in rgbd_io.cpp.
add_library(closecap_scan_fusion STATIC scan_fusion.cpp rgbd_io.cpp)
target_link_libraries(closecap_scan_fusion PUBLIC closecap_core closecap_ply
  PRIVATE ${PCL_LIBRARIES} opencv_core opencv_imgcodecs)
target_include_directories(closecap_scan_fusion SYSTEM PRIVATE ${PCL_INCLUDE_DIRS} ${OpenCV_INCLUDE_DIRS})
target_compile_definitions(closecap_scan_fusion PRIVATE ${PCL_DEFINITIONS})

# `closecap fuse FRAMES_DIR --trajectory trajectory.log --intrinsics fx,fy,cx,cy -o cloud.ply`
closecap_add_plugin(closecap_fuse_command SOURCES fuse_command.cpp LIBS closecap_scan_fusion)

# The pipeline stage (object scope): marker poses + fusion -> cloud.ply, qa.json.
closecap_add_plugin(closecap_stage_scan_fusion
  SOURCES scan_fusion_stage.cpp
  LIBS closecap_scan_fusion closecap_world_alignment closecap_ply closecap_session)
