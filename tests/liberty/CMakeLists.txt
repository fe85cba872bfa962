closecap_add_gtest(liberty_test
  SOURCES format_test.cpp parser_test.cpp
  LIBS closecap_liberty
  LABEL unit)

# Runs build/bin/closecap liberty2csv on generated recordings.
closecap_add_gtest(liberty_cli_test
  SOURCES cli_test.cpp
  LIBS closecap_liberty
  LABEL unit)
add_dependencies(liberty_cli_test closecap)
