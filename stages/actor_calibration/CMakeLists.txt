# Actor calibration (issue 15): a range-of-motion recording -> the actor's bone
# lengths and sensor placements. Ceres stays inside actor_calibration.cpp.
add_library(closecap_actor_calibration STATIC actor_calibration.cpp)
target_link_libraries(closecap_actor_calibration PUBLIC closecap_actor_ik PRIVATE Ceres::ceres)

closecap_add_plugin(closecap_stage_actor_calibration
  SOURCES actor_calibration_stage.cpp
  LIBS closecap_actor_calibration closecap_tracker_import closecap_session)

# `closecap actor-calibrate SENSORS.csv --skeleton S --marker-set M -o DIR`: the stage on plain files.
closecap_add_plugin(closecap_actor_calibrate_command
  SOURCES calibrate_command.cpp
  LIBS closecap_actor_calibration)
