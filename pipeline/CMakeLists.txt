# closecap_core: the engine and the foundation every stage shares.
# No PCL, CGAL or OpenCV here: those stay inside the stages that need them.
add_library(closecap_core STATIC
  status.cpp
  hash.cpp
  fs.cpp
  log.cpp
  config.cpp
  stage.cpp
  cli.cpp
  engine_dag.cpp
  engine_run.cpp
  engine_tools.cpp
  polygon2d.cpp
)
target_include_directories(closecap_core PUBLIC ${CMAKE_SOURCE_DIR})
target_compile_definitions(closecap_core PUBLIC CLOSECAP_VERSION="${CLOSECAP_GIT_DESCRIBE}")
target_link_libraries(closecap_core PUBLIC
  Eigen3::Eigen TBB::tbb yaml-cpp nlohmann_json::nlohmann_json spdlog::spdlog
  CLI11::CLI11 OpenSSL::Crypto Threads::Threads)

closecap_add_subfolders()
