# Template alignment (issue 6): object template -> scene pose with PCL.
# PCL stays PRIVATE: the public header uses Eigen/std types only.
if(NOT CLOSECAP_WITH_HEAVY)
  return()
endif()
add_library(closecap_template_alignment STATIC
  template_alignment.cpp
  global_registration.cpp
  prior_decision.cpp
  cloud_io.cpp
  pose_file.cpp
  options_json.cpp)
target_include_directories(closecap_template_alignment PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(closecap_template_alignment PRIVATE ${PCL_DEFINITIONS})
target_link_libraries(closecap_template_alignment PUBLIC closecap_core PRIVATE closecap_ply ${PCL_LIBRARIES})

# Colour refinement of resting poses (Eigen only; the stage and its unit test use it).
add_library(closecap_colour_refinement STATIC colour_refinement.cpp)
target_link_libraries(closecap_colour_refinement PUBLIC closecap_core closecap_template_alignment closecap_world_alignment PRIVATE opencv_core opencv_imgproc)
target_include_directories(closecap_colour_refinement SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

closecap_add_plugin(closecap_align_command
  SOURCES align_command.cpp
  LIBS closecap_template_alignment)

# The pipeline stage (take scope): tracker + world alignment + scans + initial
# Kinect frames -> poses.json, qa.png, qa.json. OpenCV only for the QA image.
closecap_add_plugin(closecap_stage_template_alignment
  SOURCES template_alignment_stage.cpp
  LIBS closecap_template_alignment closecap_colour_refinement closecap_scan_fusion closecap_world_alignment closecap_tracker_import closecap_take_input
    closecap_field_calibration closecap_session opencv_core opencv_imgproc opencv_imgcodecs)
target_include_directories(closecap_stage_template_alignment SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
