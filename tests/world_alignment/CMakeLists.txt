closecap_add_gtest(world_aruco_photos_test
  SOURCES aruco_photos_test.cpp
  LIBS closecap_world_alignment ${OpenCV_LIBS}
  LABEL integration)
target_include_directories(world_aruco_photos_test PRIVATE ${OpenCV_INCLUDE_DIRS})
add_dependencies(world_aruco_photos_test closecap)

closecap_add_gtest(world_camera_pose_test
  SOURCES camera_pose_test.cpp render.cpp
  LIBS closecap_world_alignment ${OpenCV_LIBS}
  LABEL unit)
target_include_directories(world_camera_pose_test PRIVATE ${OpenCV_INCLUDE_DIRS})
add_dependencies(world_camera_pose_test closecap)

closecap_add_gtest(world_magnetic_alignment_test
  SOURCES magnetic_alignment_test.cpp
  LIBS closecap_world_alignment
  LABEL unit)

# Camera pose refined with the floor plane seen in depth: synthetic recovery (unit)
# and the sample sessions' takes against their gt camera (integration).
closecap_add_gtest(world_floor_refinement_test
  SOURCES floor_refinement_test.cpp render.cpp
  LIBS closecap_world_alignment ${OpenCV_LIBS}
  LABEL unit)
target_include_directories(world_floor_refinement_test PRIVATE ${OpenCV_INCLUDE_DIRS})

closecap_add_gtest(world_floor_refinement_samples_test
  SOURCES floor_refinement_samples_test.cpp
  LIBS closecap_world_alignment ${OpenCV_LIBS}
  LABEL integration)
target_include_directories(world_floor_refinement_samples_test PRIVATE ${OpenCV_INCLUDE_DIRS})
