# Runs the world_alignment stage through the engine (in process: the stage
# plugins linked whole-archive, as in build/bin/closecap) on sample session s01
# and compares with the simulator's truth (gt/).
closecap_add_gtest(world_alignment_stage_test
  SOURCES world_alignment_stage_test.cpp
  LIBS closecap_core closecap_eval_report
       "$<LINK_LIBRARY:WHOLE_ARCHIVE,closecap_stage_world_alignment,closecap_stage_field_calibration>"
  LABEL e2e)
