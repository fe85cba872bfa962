// The engine's commands: check, plan, run, status, clean, reproduce, verify.
// Exit status: 0 ok, 1 a node failed (or reproduction differs), 2 bad config
// or arguments, 130 interrupted.
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <memory>
#include <sstream>

#include "pipeline/cli.h"
#include "pipeline/engine.h"
#include "pipeline/fs.h"
#include "pipeline/log.h"
#include "pipeline/slurm_executor.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;

struct Loaded {
  DatabaseConfig config;
  Dag dag;
};

// Loads the config and builds the DAG, or exits 2 with the errors.
std::unique_ptr<Loaded> LoadOrExit(const std::string& file) {
  auto cfg = LoadDatabaseConfig(file);
  if (!cfg.ok()) {
    std::fprintf(stderr, "config error:\n%s\n", cfg.status().message().c_str());
    ExitWith(2);
  }
  auto l = std::make_unique<Loaded>();
  l->config = std::move(cfg).value();
  auto dag = BuildDag(l->config, StageRegistry::Global());
  if (!dag.ok()) {
    std::fprintf(stderr, "config error:\n%s\n", dag.status().message().c_str());
    ExitWith(2);
  }
  l->dag = std::move(dag).value();
  l->dag.config = &l->config;
  return l;
}

// Node states for plan/status, or exits 1 with the error.
Result<std::vector<NodeState>> PlanOrExit(const Loaded& l, const fs::path& output) {
  auto states = PlanDag(l.dag, output);
  if (!states.ok()) {
    std::fprintf(stderr, "%s\n", states.status().message().c_str());
    ExitWith(1);
  }
  return states;
}

fs::path OutputOf(const Loaded& l, const std::string& flag) {
  return flag.empty() ? DefaultOutput(l.config) : fs::absolute(flag).lexically_normal();
}

void AddCheck(CLI::App& app) {
  auto* cmd = app.add_subcommand("check", "Validate a database config without running anything");
  auto file = std::make_shared<std::string>();
  cmd->add_option("config", *file, "database YAML")->required();
  cmd->callback([file] {
    auto l = LoadOrExit(*file);
    int takes = 0, objects = 0;
    for (const auto& s : l->config.sessions) takes += s.takes.size(), objects += s.objects.size();
    int problems = 0;
    for (const auto& n : l->dag.nodes) {
      if (!n.raw_inputs_error.empty()) {
        std::fprintf(stderr, "%s: %s\n", n.id.c_str(), n.raw_inputs_error.c_str());
        ++problems;
        continue;
      }
      for (const auto& rel : n.raw_inputs) {
        fs::path p = n.scope.session.empty() ? l->config.base_dir / rel
                                              : l->config.FindSession(n.scope.session)->path / rel;
        if (!fs::exists(p)) {
          std::fprintf(stderr, "%s: missing raw file %s\n", n.id.c_str(), p.string().c_str());
          ++problems;
        }
      }
    }
    std::printf("%s: %zu sessions, %d objects, %d takes, %zu nodes; %s\n", file->c_str(), l->config.sessions.size(),
                objects, takes, l->dag.nodes.size(), problems ? "PROBLEMS FOUND" : "OK");
    if (problems) ExitWith(2);
  });
}

void AddPlan(CLI::App& app) {
  auto* cmd = app.add_subcommand("plan", "Show the nodes, their edges and which are cached or stale, and why");
  auto file = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto edges = std::make_shared<bool>(false);
  auto json = std::make_shared<bool>(false);
  cmd->add_option("config", *file, "database YAML")->required();
  cmd->add_option("--output,-o", *out, "output folder (default: from the config)");
  cmd->add_flag("--edges", *edges, "list each node's inputs");
  cmd->add_flag("--json", *json, "machine-readable output on stdout");
  cmd->callback([=] {
    auto l = LoadOrExit(*file);
    fs::path output = OutputOf(*l, *out);
    auto states = PlanOrExit(*l, output);
    int cached = 0, stale = 0, blocked = 0, other_build = 0;
    nlohmann::json j = nlohmann::json::array();
    std::string text;
    for (int i : l->dag.topo_order) {
      const Node& n = l->dag.nodes[i];
      const NodeState& s = (*states)[i];
      const char* kind = s.kind == NodeState::kCached ? "cached" : s.kind == NodeState::kStale ? "stale" : "pending";
      cached += s.kind == NodeState::kCached;
      other_build += s.kind == NodeState::kCached && s.reason.rfind("made by another build", 0) == 0;
      stale += s.kind == NodeState::kStale;
      blocked += s.kind == NodeState::kBlocked;
      if (*json) {
        nlohmann::json deps = nlohmann::json::array();
        for (int d : n.deps) deps.push_back(l->dag.nodes[d].id);
        j.push_back({{"node", n.id}, {"state", kind}, {"reason", s.reason}, {"key", s.key}, {"deps", deps}});
        continue;
      }
      text += std::string(kind) + "  " + n.id;
      if (!s.reason.empty()) text += "  (" + s.reason + ")";
      text += "\n";
      if (*edges)
        for (int d : n.deps) text += "    <- " + l->dag.nodes[d].id + "\n";
    }
    if (*json) {
      std::cout << j.dump(2) << "\n";
    } else {
      std::fwrite(text.data(), 1, text.size(), stdout);
      std::printf("plan: %zu nodes: %d cached, %d stale, %d pending on stale inputs; output %s\n",
                  l->dag.nodes.size(), cached, stale, blocked, output.string().c_str());
      if (other_build > 0)
        std::printf("plan: %d cached entries were made by another build (see their lines); `run --force GLOB` "
                    "recomputes them\n", other_build);
    }
  });
}

void AddRun(CLI::App& app) {
  auto* cmd = app.add_subcommand("run", "Process a database: run every stale node, in parallel");
  auto file = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto opt = std::make_shared<RunOptions>();
  auto log_json = std::make_shared<std::string>();
  auto no_bar = std::make_shared<bool>(false);
  auto bar = std::make_shared<bool>(false);
  cmd->add_option("config", *file, "database YAML")->required();
  cmd->add_option("--output,-o", *out, "output folder (default: from the config)");
  cmd->add_option("--jobs,-j", opt->jobs, "threads for the whole run (default: all cores)")->check(CLI::NonNegativeNumber);
  cmd->add_option("--only", opt->only, "run only nodes matching this glob (and what they need); repeatable");
  cmd->add_option("--force", opt->force, "rerun nodes matching this glob even when cached; repeatable");
  cmd->add_option("--log-json", *log_json, "write node events as JSON lines to this file");
  cmd->add_flag("--no-progress", *no_bar, "one log line per node event even on a terminal");
  cmd->add_flag("--progress", *bar, "progress bar even when stderr is not a terminal");
  cmd->add_flag("--quiet,-q", opt->quiet, "only failures and the summary");
  cmd->add_flag("--verify", opt->verify_cached,
                "hash every cached output before using it; recompute entries that fail (reads the whole cache)");
  cmd->add_option("--executor", opt->executor, "where nodes run: local (this machine) or slurm (a job per node, "
                                               "docs/slurm.md)")
      ->check(CLI::IsMember({"local", "slurm"}));
  cmd->add_option("--partition", opt->slurm.partition, "with --executor slurm: the partition to submit to");
  cmd->add_option("--max-jobs", opt->slurm.max_jobs, "with --executor slurm: jobs queued or running at once")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--group-seconds", opt->slurm.group_seconds,
                  "with --executor slurm: pack small nodes of a stage into one job until their expected time (the "
                  "stage's mean so far) reaches this (default 0: a job per node)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--sbatch-args", opt->slurm.sbatch_args,
                  "with --executor slurm: more sbatch options, e.g. \"--time=2:00:00 --mem=8G\"");
  cmd->callback([=] {
    auto l = LoadOrExit(*file);
    RunOptions ro = *opt;
    ro.output = OutputOf(*l, *out);
    if (!log_json->empty()) ro.log_json = fs::absolute(*log_json);
    if (*no_bar) ro.progress = 0;
    if (*bar) ro.progress = 1;
    auto sum = RunDag(l->dag, ro);
    if (!sum.ok()) {
      std::fprintf(stderr, "error: %s\n", sum.status().message().c_str());
      ExitWith(2);
    }
    if (!sum->failures.empty()) {
      std::fprintf(stderr, "failed nodes:\n");
      for (const auto& f : sum->failures) std::fprintf(stderr, "  %s\n", f.c_str());
    }
    if (!sum->warnings.empty()) {
      std::fprintf(stderr, "%zu warning%s (look at these):\n", sum->warnings.size(), sum->warnings.size() == 1 ? "" : "s");
      for (const auto& w : sum->warnings) std::fprintf(stderr, "  %s\n", w.c_str());
    }
    std::printf("summary: executed %d, cached %d, failed %d, skipped %d, warnings %zu\n", sum->executed, sum->cached,
                sum->failed, sum->skipped, sum->warnings.size());
    std::printf("outputs: %s\nlogs: %s\n", (ro.output / "database").string().c_str(), sum->log_file.string().c_str());
    std::fflush(stdout);
    if (sum->interrupted) ExitWith(130);
    if (sum->failed > 0) ExitWith(1);
  });
}

// One node of a Slurm run: what each job of `run --executor slurm` runs (docs/slurm.md).
void AddRunNode(CLI::App& app) {
  auto* cmd = app.add_subcommand("run-node", "Run nodes from job specs written by `run --executor slurm` "
                                             "(what its Slurm jobs run)");
  auto files = std::make_shared<std::vector<std::string>>();
  auto list = std::make_shared<std::string>();
  auto jobs = std::make_shared<int>(0);
  cmd->add_option("spec", *files, "job specs (<output>/logs/slurm-*/a<n>-<task>.<k>.json), run in order");
  cmd->add_option("--list", *list, "a file naming the specs, one a line");
  cmd->add_option("--jobs,-j", *jobs, "threads (default: SLURM_CPUS_PER_TASK, else all cores)")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([=] {
    std::vector<std::string> paths = *files;
    if (!list->empty()) {
      auto text = ReadFile(*list);
      if (!text.ok()) {
        std::fprintf(stderr, "run-node: %s\n", text.status().message().c_str());
        ExitWith(2);
      }
      std::istringstream in(*text);
      for (std::string line; std::getline(in, line);)
        if (!line.empty()) paths.push_back(line);
    }
    if (paths.empty()) {
      std::fprintf(stderr, "run-node: no job spec given\n");
      ExitWith(2);
    }
    std::vector<slurm::NodeJobSpec> specs;
    for (const auto& p : paths) {
      auto spec = slurm::ReadNodeJobSpec(p);
      if (!spec.ok()) {
        std::fprintf(stderr, "run-node: %s\n", spec.status().message().c_str());
        ExitWith(2);
      }
      if (!specs.empty() && (spec->config != specs[0].config || spec->cwd != specs[0].cwd)) {
        std::fprintf(stderr, "run-node: %s: another config than %s\n", p.c_str(), specs[0].file.c_str());
        ExitWith(2);
      }
      specs.push_back(std::move(*spec));
    }
    // The config path as the driver gave it, from the driver's folder: the manifests record it as a local run does.
    if (::chdir(specs[0].cwd.c_str()) != 0) {
      std::fprintf(stderr, "run-node: cannot enter %s: %s\n", specs[0].cwd.c_str(), std::strerror(errno));
      ExitWith(2);
    }
    auto l = LoadOrExit(specs[0].config.string());
    const int code = slurm::RunNodeJobs(l->dag, specs, *jobs);
    if (code != 0) ExitWith(code);
  });
}

void AddStatus(CLI::App& app) {
  auto* cmd = app.add_subcommand("status", "Per stage: how many nodes are up to date, stale, or failed last run");
  auto file = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  cmd->add_option("config", *file, "database YAML")->required();
  cmd->add_option("--output,-o", *out, "output folder (default: from the config)");
  cmd->callback([=] {
    auto l = LoadOrExit(*file);
    fs::path output = OutputOf(*l, *out);
    auto states = PlanOrExit(*l, output);
    nlohmann::json last;
    try {
      std::ifstream in(output / "logs" / "last_run.json");
      if (in) in >> last;
    } catch (const std::exception&) {
    }
    std::map<std::string, std::array<int, 3>> per_stage;
    std::vector<std::string> order;
    for (const Node& n : l->dag.nodes) {
      auto& c = per_stage[n.stage->Name()];
      if (c[0] + c[1] + c[2] == 0 && std::find(order.begin(), order.end(), n.stage->Name()) == order.end())
        order.push_back(n.stage->Name());
      const NodeState& s = (*states)[n.index];
      if (s.kind == NodeState::kCached) ++c[0];
      else ++c[1];
      if (last.contains("failures") && last["failures"].contains(n.id)) ++c[2];
    }
    std::printf("%-28s %8s %8s %8s\n", "stage", "done", "to do", "failed");
    for (const auto& st : order) {
      const auto& c = per_stage[st];
      std::printf("%-28s %8d %8d %8d\n", st.c_str(), c[0], c[1], c[2]);
    }
    if (last.contains("finished"))
      std::printf("last run finished %s: executed %d, cached %d, failed %d, skipped %d%s\n",
                  last["finished"].get<std::string>().c_str(), last.value("executed", 0), last.value("cached", 0),
                  last.value("failed", 0), last.value("skipped", 0), last.value("interrupted", false) ? " (interrupted)" : "");
    if (last.contains("failures"))
      for (auto it = last["failures"].begin(); it != last["failures"].end(); ++it)
        std::printf("  failed %s: %s\n", it.key().c_str(), it.value().get<std::string>().c_str());
  });
}

void AddClean(CLI::App& app) {
  auto* cmd = app.add_subcommand("clean", "Drop cache entries the database tree no longer refers to");
  auto file = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto dry = std::make_shared<bool>(false);
  cmd->add_option("config", *file, "database YAML")->required();
  cmd->add_option("--output,-o", *out, "output folder (default: from the config)");
  cmd->add_flag("--dry-run,-n", *dry, "only report what would be removed");
  cmd->callback([=] {
    auto l = LoadOrExit(*file);
    auto s = CleanCache(l->dag, OutputOf(*l, *out), *dry);
    if (!s.ok()) {
      // Like run: the command could not start (the output folder is in use).
      std::fprintf(stderr, "error: %s\n", s.status().message().c_str());
      ExitWith(2);
    }
    std::printf("clean: %s %d entries (%.1f MB), kept %d\n", *dry ? "would remove" : "removed", s->removed,
                s->bytes_freed / 1e6, s->kept);
  });
}

void AddReproduce(CLI::App& app) {
  auto* cmd = app.add_subcommand("reproduce", "Re-run one node from its manifest and verify every output's SHA-256, "
                                              "or re-derive a published take from a release (--release, --take)");
  auto file = std::make_shared<std::string>();
  auto scratch = std::make_shared<std::string>();
  auto release = std::make_shared<std::string>();
  auto take = std::make_shared<std::string>();
  auto config = std::make_shared<std::string>();
  auto jobs = std::make_shared<int>(0);
  cmd->add_option("manifest", *file, "a node's manifest.json (cache/<key>/manifest.json)");
  cmd->add_option("--scratch", *scratch, "folder for the re-run (default: a temporary folder)");
  cmd->add_option("--release", *release, "a release folder written by closecap publish");
  cmd->add_option("--take", *take, "with --release: the take to re-derive, SESSION/TAKE");
  cmd->add_option("--config", *config, "with --release: the database config (default: the one the release records)");
  cmd->add_option("--jobs", *jobs, "with --release: threads for the re-run (0 = all cores)");
  cmd->callback([=] {
    if (!release->empty() || !take->empty()) {
      if (release->empty() || take->empty() || !file->empty()) {
        std::fprintf(stderr, "reproduce: --release DIR --take SESSION/TAKE go together, without a manifest\n");
        ExitWith(2);
      }
      if (!ReleaseReproducer()) {
        std::fprintf(stderr, "reproduce: this build has no publish plugin (reproduce --release needs it)\n");
        ExitWith(2);
      }
      const int code = ReleaseReproducer()(*release, *take, *config, *jobs, *scratch);
      if (code != 0) ExitWith(code);
      return;
    }
    if (file->empty()) {
      std::fprintf(stderr, "reproduce: give a manifest.json, or --release DIR --take SESSION/TAKE\n");
      ExitWith(2);
    }
    // Without --scratch the re-run goes to a fresh mkdtemp folder that is removed
    // whatever happens; with --scratch, into <scratch>/<key>, created fresh and kept.
    fs::path dir;
    if (scratch->empty()) {
      std::string tmpl = (fs::temp_directory_path() / "closecap-reproduce-XXXXXX").string();
      if (!::mkdtemp(tmpl.data())) {
        std::fprintf(stderr, "reproduce: cannot create a temporary folder %s: %s\n", tmpl.c_str(), std::strerror(errno));
        ExitWith(2);
      }
      dir = tmpl;
    } else {
      dir = fs::absolute(*scratch);
    }
    auto r = Reproduce(*file, StageRegistry::Global(), dir);
    if (scratch->empty()) {
      std::error_code ec;
      fs::remove_all(dir, ec);
    }
    if (!r.ok()) {
      std::fprintf(stderr, "reproduce: %s\n", r.status().message().c_str());
      ExitWith(2);
    }
    if (r->identical) {
      std::printf("reproduced: all %d outputs identical (SHA-256), re-run and stored\n", r->outputs);
      return;
    }
    std::printf("NOT reproduced: %zu of %d outputs differ:\n", r->differing.size(), r->outputs);
    for (const auto& d : r->differing) std::printf("  %s\n", d.c_str());
    ExitWith(1);
  });
}

void AddVerify(CLI::App& app) {
  auto* cmd = app.add_subcommand("verify", "Check every cache entry: outputs against outputs.sha256 and the manifest, "
                                           "the key against its parts");
  auto out = std::make_shared<std::string>(".");
  cmd->add_option("output", *out, "output folder, or a database YAML for its default output (default: .)");
  cmd->callback([=] {
    fs::path output = fs::absolute(*out).lexically_normal();
    if (fs::is_regular_file(output)) output = OutputOf(*LoadOrExit(*out), "");
    auto s = VerifyCache(output, StageRegistry::Global());
    if (!s.ok()) {
      std::fprintf(stderr, "verify: %s\n", s.status().message().c_str());
      ExitWith(2);
    }
    for (const auto& p : s->problems) std::printf("%s\n", p.c_str());
    std::printf("verify: %d entries, %d files hashed: %s\n", s->entries, s->files,
                s->problems.empty() ? "OK" : (std::to_string(s->problems.size()) + " problems").c_str());
    std::fflush(stdout);
    if (!s->problems.empty()) ExitWith(1);
  });
}

void AddEngineCommands(CLI::App& app) {
  AddCheck(app);
  AddPlan(app);
  AddRun(app);
  AddRunNode(app);
  AddStatus(app);
  AddClean(app);
  AddReproduce(app);
  AddVerify(app);
}

}  // namespace
}  // namespace closecap

CLOSECAP_REGISTER_COMMAND(closecap::AddEngineCommands);
