if(TARGET closecap-record AND TARGET closecap-liberty-sim)
  closecap_add_gtest(record_process_test
    SOURCES record_process_test.cpp
    LIBS closecap_core closecap_tracker_import
    LABEL e2e
    SERIAL)
  add_dependencies(record_process_test closecap closecap-record closecap-liberty-sim)
endif()
