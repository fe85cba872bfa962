cmake_minimum_required(VERSION 3.22)
project(closecap VERSION 0.1.0 LANGUAGES C CXX)

# closecap: magnetic mocap + RGB-D capture pipeline (see README.md).
# All third-party code comes from Debian packages found with find_package.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(CLOSECAP_WITH_HEAVY "Build stages that need PCL, CGAL and OpenCV" ON)

find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
if(CLOSECAP_WITH_HEAVY)
  find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d aruco)
  find_package(PCL REQUIRED COMPONENTS common io kdtree search features registration filters sample_consensus segmentation)
  find_package(CGAL REQUIRED)
  find_package(Ceres REQUIRED)
  find_package(TinyGLTF REQUIRED)
endif()

# The version recorded in every manifest.
find_package(Git QUIET)
set(CLOSECAP_GIT_DESCRIBE "${PROJECT_VERSION}")
if(GIT_FOUND)
  execute_process(COMMAND ${GIT_EXECUTABLE} describe --always --dirty --tags
                  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
                  OUTPUT_VARIABLE _desc OUTPUT_STRIP_TRAILING_WHITESPACE
                  ERROR_QUIET RESULT_VARIABLE _rc)
  if(_rc EQUAL 0 AND _desc)
    set(CLOSECAP_GIT_DESCRIBE "${_desc}")
  endif()
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/cmake)
include(closecap)

enable_testing()
include(GoogleTest)

# Real third-party test data shipped in the repository (tests/data/SOURCES.md).
set(CLOSECAP_SHARED_DATA "${CMAKE_SOURCE_DIR}/tests/data")

add_subdirectory(pipeline)
add_subdirectory(stages)
add_subdirectory(recorder)
add_subdirectory(tools)
add_subdirectory(tests)
add_subdirectory(bench)
