// Installs the handler of `closecap reproduce --release DIR --take SESSION/TAKE`
// (pipeline/cli.h): the reproduce command lives in the engine, the release
// layout here.
#include <cstdio>

#include "pipeline/cli.h"
#include "pipeline/stage.h"
#include "stages/publish/reproduce_release.h"

namespace closecap::publish {
namespace {

int Handle(const std::string& release, const std::string& take, const std::string& config, int jobs,
           const std::string& keep) {
  ReproduceReleaseOptions o;
  o.release = release;
  o.take = take;
  o.config = config;
  o.jobs = jobs;
  o.keep = keep;
  auto r = ReproduceRelease(o, StageRegistry::Global());
  if (!r.ok()) {
    std::fprintf(stderr, "reproduce: %s\n", r.status().ToString().c_str());
    return 2;
  }
  if (r->identical()) {
    std::printf("reproduced %s from the raw sessions: %d nodes re-run, all %d published files identical\n",
                take.c_str(), r->nodes, r->files);
    return 0;
  }
  std::printf("NOT reproduced %s: %zu problem(s):\n", take.c_str(), r->problems.size());
  for (const auto& p : r->problems) std::printf("  %s\n", p.c_str());
  return 1;
}

struct Install {
  Install() { ReleaseReproducer() = &Handle; }
} install;

}  // namespace
}  // namespace closecap::publish
