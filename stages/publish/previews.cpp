#include "stages/publish/previews.h"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <sstream>

extern char** environ;

namespace closecap::publish {
namespace {

namespace fs = std::filesystem;

bool Executable(const std::string& cmd) {
  if (cmd.find('/') != std::string::npos) return ::access(cmd.c_str(), X_OK) == 0;
  const char* path = std::getenv("PATH");
  std::istringstream in(path ? path : "/usr/bin:/bin");
  std::string dir;
  while (std::getline(in, dir, ':'))
    if (!dir.empty() && ::access((fs::path(dir) / cmd).c_str(), X_OK) == 0) return true;
  return false;
}

}  // namespace

std::vector<std::string> MissingPreviewTools(const PreviewTools& t) {
  std::vector<std::string> missing;
  if (!Executable(t.node)) missing.push_back(t.node);
  if (!Executable(t.ffmpeg)) missing.push_back(t.ffmpeg);
  if (!Executable(t.chromium)) missing.push_back(t.chromium);
  if (!fs::exists(t.script)) missing.push_back(t.script.string());
  else if (!fs::exists(t.script.parent_path() / "node_modules" / "playwright-core"))
    missing.push_back((t.script.parent_path() / "node_modules" / "playwright-core").string());
  return missing;
}

Status RenderPreviews(const PreviewTools& t, const fs::path& release, const std::vector<std::string>& takes) {
  if (takes.empty()) return Status::Ok();
  std::string list;
  for (const auto& id : takes) list += (list.empty() ? "" : ",") + id;
  std::vector<std::string> args = {t.node,       t.script.string(), release.string(), "--takes", list,
                                   "--chromium", t.chromium,        "--ffmpeg",       t.ffmpeg,  "--size",
                                   std::to_string(t.width) + "x" + std::to_string(t.height),
                                   "--fps",      std::to_string(t.fps)};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  // The renderer's progress lines go to stderr: publish's stdout is its summary (and --list).
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, STDERR_FILENO, STDOUT_FILENO);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) return IoError("cannot run " + t.node + ": " + std::strerror(rc));
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return IoError(std::string("waiting for the preview renderer: ") + std::strerror(errno));
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return Status::Ok();
  return Internal(t.script.string() + " failed (" +
                  (WIFEXITED(status) ? "exit " + std::to_string(WEXITSTATUS(status))
                                     : "signal " + std::to_string(WTERMSIG(status))) +
                  ") rendering the previews of " + list);
}

}  // namespace closecap::publish
