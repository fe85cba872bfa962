if(TARGET closecap-record)
  closecap_add_gtest(recorder_test
    SOURCES recorder_test.cpp
    LIBS closecap_session closecap_liberty closecap_core opencv_core opencv_imgcodecs
    LABEL integration
    SERIAL)
  target_include_directories(recorder_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  # The test runs the binaries: build them first.
  add_dependencies(recorder_test closecap-record closecap-liberty-sim)
endif()
