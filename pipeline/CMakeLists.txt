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
  slurm_executor.cpp
  polygon2d.cpp
)
target_include_directories(closecap_core PUBLIC ${CMAKE_SOURCE_DIR})
# The version string reaches only the two files that print or record it: as a PUBLIC definition it was on
# every compile line of the project, so each commit (a new `git describe`) recompiled everything.
set_source_files_properties(cli.cpp engine_run.cpp PROPERTIES
  COMPILE_DEFINITIONS "CLOSECAP_VERSION=\"${CLOSECAP_GIT_DESCRIBE}\"")
target_link_libraries(closecap_core PUBLIC
  Eigen3::Eigen TBB::tbb yaml-cpp nlohmann_json::nlohmann_json spdlog::spdlog
  CLI11::CLI11 OpenSSL::Crypto Threads::Threads)

closecap_add_subfolders()
