# World alignment: ArUco floor markers -> camera pose; landmark sensors ->
# world_from_magnetic. OpenCV and Ceres stay inside the .cpp files.
add_library(closecap_world_alignment STATIC
  aruco.cpp
  camera.cpp
  floor_refinement.cpp
  qa_image.cpp
  magnetic_alignment.cpp
)
target_link_libraries(closecap_world_alignment
  PUBLIC closecap_core
  PRIVATE ${OpenCV_LIBS} Ceres::ceres)
target_include_directories(closecap_world_alignment PRIVATE ${OpenCV_INCLUDE_DIRS})

closecap_add_plugin(closecap_world_alignment_cmd
  SOURCES commands.cpp
  LIBS closecap_world_alignment)

# The pipeline stage (session scope): world-scan frames -> world_from_camera,
# landmark sensors -> world_from_magnetic (world.json, markers.csv).
closecap_add_plugin(closecap_stage_world_alignment
  SOURCES world_alignment_stage.cpp
  LIBS closecap_world_alignment closecap_tracker_import closecap_field_calibration closecap_session)
