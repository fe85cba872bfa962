#include "pipeline/cli.h"

#include <map>

#include "pipeline/log.h"
#include "pipeline/status.h"

namespace closecap {

namespace {
std::map<std::string, CommandAdder>& Commands() {
  static std::map<std::string, CommandAdder> m;
  return m;
}
}  // namespace

CommandRegistrar::CommandRegistrar(const char* name, CommandAdder adder) { Commands()[name] = adder; }

void ExitWith(int code) { throw CLI::RuntimeError(code); }

int RunCli(int argc, char** argv, const std::string& description) {
  InitLogging();
  CLI::App app{description};
  app.require_subcommand(1);
  app.set_version_flag("--version", CLOSECAP_VERSION);
  for (const auto& [name, add] : Commands()) add(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return 0;
}

ReleaseReproduceHandler& ReleaseReproducer() {
  static ReleaseReproduceHandler handler = nullptr;
  return handler;
}

}  // namespace closecap
