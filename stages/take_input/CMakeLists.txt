# Not a stage: the take loader shared by the take-scope stages. It lives under stages/ because it builds on
# two of them (field_calibration, tracker_import), and pipeline/ never includes stages/ (tests/architecture).
# Tracker samples of one take in the world frame: the one loader (tracker.csv +
# field correction + world_from_magnetic) shared by the take stages
# (template_alignment, skeleton_ik, object_motion), plus sensor queries at a host time.
add_library(closecap_take_input STATIC take_input.cpp)
target_link_libraries(closecap_take_input PUBLIC closecap_core closecap_field_calibration closecap_tracker_import)
