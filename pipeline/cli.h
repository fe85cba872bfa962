// Command-line commands of build/bin/closecap. Each module adds its own
// subcommand with CLOSECAP_REGISTER_COMMAND(AddXCommand), where
//   void AddXCommand(CLI::App& app);
// creates the subcommand and its callback. A callback that fails calls
// ExitWith(code) after printing a clear message.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <string>

namespace closecap {

using CommandAdder = void (*)(CLI::App& app);

struct CommandRegistrar {
  CommandRegistrar(const char* name, CommandAdder adder);
};

// Ends the command with this exit status (thrown through CLI11).
[[noreturn]] void ExitWith(int code);

// `closecap reproduce --release DIR --take SESSION/TAKE [--config C] [--jobs N]`
// is served by the publish plugin (it knows the release layout; pipeline/ never
// includes stages/): it installs this handler at start-up. The handler prints
// what it found and returns the exit status (0 identical, 1 a difference,
// 2 a usage or input error). Null when the plugin is not linked.
using ReleaseReproduceHandler = int (*)(const std::string& release, const std::string& take,
                                        const std::string& config, int jobs, const std::string& keep);
ReleaseReproduceHandler& ReleaseReproducer();

// Builds the app from every registered command and runs it.
int RunCli(int argc, char** argv, const std::string& description);

}  // namespace closecap

#define CLOSECAP_REGISTER_COMMAND(fn) \
  static ::closecap::CommandRegistrar CLOSECAP_CONCAT(_closecap_cmd_, __LINE__)(#fn, &fn)
