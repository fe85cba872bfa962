if(NOT CLOSECAP_WITH_HEAVY)
  return()
endif()
closecap_add_gtest(template_alignment_test
  SOURCES template_alignment_test.cpp
  LIBS closecap_template_alignment
  LABEL integration)
# The command-line test runs build/bin/closecap align.
add_dependencies(template_alignment_test closecap)

# Global registration on real bunny scan pairs and pairs made from them (issue 16).
closecap_add_gtest(global_registration_test
  SOURCES global_registration_test.cpp
  LIBS closecap_template_alignment
  LABEL integration)

closecap_add_gtest(prior_decision_test
  SOURCES prior_decision_test.cpp
  LIBS closecap_template_alignment
  LABEL unit)
