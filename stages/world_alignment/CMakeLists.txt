# World alignment: ArUco floor markers -> camera pose; landmark sensors ->
# world_from_magnetic. OpenCV and Ceres stay inside the .cpp files.
add_library(closecap_world_alignment STATIC
  aruco.cpp
  camera.cpp
  magnetic_alignment.cpp
)
target_link_libraries(closecap_world_alignment
  PUBLIC closecap_core
  PRIVATE ${OpenCV_LIBS} Ceres::ceres)
target_include_directories(closecap_world_alignment PRIVATE ${OpenCV_INCLUDE_DIRS})

closecap_add_plugin(closecap_world_alignment_cmd
  SOURCES commands.cpp
  LIBS closecap_world_alignment)
