# Magnetic field distortion correction (issue 5): library + closecap commands.
add_library(closecap_field_calibration STATIC
  field_calibration.cpp
  field_model.cpp
  fit_families.cpp
  qa_svg.cpp
  field_calibration_csv.cpp
  pole_survey.cpp
)
target_link_libraries(closecap_field_calibration PUBLIC closecap_core)
# The RBF evaluation loop vectorises only when sqrt need not set errno.
target_compile_options(closecap_field_calibration PRIVATE -fno-math-errno)

closecap_add_plugin(closecap_field_calibration_cli
  SOURCES field_calibration_cli.cpp
  LIBS closecap_field_calibration)

# The pipeline stage (session scope): pole recordings -> correction.json.
closecap_add_plugin(closecap_stage_field_calibration
  SOURCES field_calibration_stage.cpp
  LIBS closecap_field_calibration closecap_tracker_import)
