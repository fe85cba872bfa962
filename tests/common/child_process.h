// Test helper: spawn a program with its output in files, wait with a timeout.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "pipeline/fs.h"

namespace closecap::testing {

// Runs a shell command; exit status (128 + signal when killed) and stdout+stderr.
inline std::pair<int, std::string> Sh(const std::string& cmd) {
  std::string out;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return {127, "popen failed: " + cmd};
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  int st = ::pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st), out};
}

inline int64_t MonoNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

struct Child {
  pid_t pid = -1;
  std::filesystem::path out, err;
  int status = 0;
  rusage usage{};
  double wall_s = 0;
  int64_t start_ns = 0;

  int ExitCode() const { return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status); }
  std::string Stdout() const {
    auto s = ReadFile(out);
    return s.ok() ? *s : "";
  }
  std::string Stderr() const {
    auto s = ReadFile(err);
    return s.ok() ? *s : "";
  }
  double CpuSeconds() const {
    return usage.ru_utime.tv_sec + usage.ru_utime.tv_usec * 1e-6 + usage.ru_stime.tv_sec + usage.ru_stime.tv_usec * 1e-6;
  }
};

inline Child Spawn(const std::vector<std::string>& args, const std::filesystem::path& log_stem,
                   const std::string& stdin_path = "/dev/null") {
  Child c;
  c.out = log_stem.string() + ".out";
  c.err = log_stem.string() + ".err";
  c.start_ns = MonoNs();
  c.pid = fork();
  if (c.pid == 0) {
    int in = open(stdin_path.c_str(), O_RDWR);
    int o = open(c.out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    int e = open(c.err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(in, 0);
    dup2(o, 1);
    dup2(e, 2);
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return c;
}

inline void Wait(Child* c) {
  if (c->pid <= 0) return;
  wait4(c->pid, &c->status, 0, &c->usage);
  c->wall_s = (MonoNs() - c->start_ns) * 1e-9;
  c->pid = -1;
}

// Waits for `c` at most `seconds`; kills it and returns false when it hangs.
inline bool WaitFor(Child* c, double seconds) {
  const int64_t end = MonoNs() + static_cast<int64_t>(seconds * 1e9);
  while (MonoNs() < end) {
    int st;
    rusage ru;
    pid_t r = wait4(c->pid, &st, WNOHANG, &ru);
    if (r == c->pid) {
      c->status = st;
      c->usage = ru;
      c->wall_s = (MonoNs() - c->start_ns) * 1e-9;
      c->pid = -1;
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  kill(c->pid, SIGKILL);
  Wait(c);
  return false;
}

}  // namespace closecap::testing
