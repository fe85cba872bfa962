// closecap-synth SCENE.yaml -o SESSION_DIR: writes a synthetic raw session and its ground truth.
#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>

#include "pipeline/log.h"
#include "tools/synth/synth.h"

int main(int argc, char** argv) {
  CLI::App app{"closecap-synth: writes a synthetic raw session (LIBERTY + Kinect) with ground truth in gt/"};
  std::string scene_file, out_dir;
  closecap::synth::GenerateOptions options;
  long long seed = -1;
  app.add_option("scene", scene_file, "scene YAML (docs/synth_scene.md)")->required();
  app.add_option("-o,--output", out_dir, "session folder to write (must not exist or be empty)")->required();
  app.add_option("--seed", seed, "override the scene's seed");
  app.add_option("--threads", options.threads, "worker threads (0 = all); the output does not depend on it");
  app.add_flag("--force", options.force, "replace an existing session folder");
  CLI11_PARSE(app, argc, argv);
  closecap::InitLogging();
  auto scene = closecap::synth::LoadScene(scene_file);
  if (!scene.ok()) {
    std::fprintf(stderr, "closecap-synth: %s\n", scene.status().message().c_str());
    return 2;
  }
  if (seed >= 0) scene->seed = static_cast<uint64_t>(seed);
  auto t0 = std::chrono::steady_clock::now();
  auto r = closecap::synth::GenerateSession(*scene, out_dir, options);
  if (!r.ok()) {
    std::fprintf(stderr, "closecap-synth: %s\n", r.status().message().c_str());
    return 1;
  }
  double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("closecap-synth: %s: %d recordings, %d Kinect frames, LIBERTY %.2f MB, gt %.2f MB, total %.2f MB, %.1f s\n",
              out_dir.c_str(), r->recordings, r->kinect_frames, r->liberty_bytes / 1e6, r->gt_bytes / 1e6,
              r->total_bytes / 1e6, secs);
  return 0;
}
