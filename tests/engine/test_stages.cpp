// Small stages that exercise the engine: they read raw text files, combine
// them along every kind of edge, fail on demand and use the node seed and
// parallel loops, so tests can check caching, failure isolation, resume and
// determinism without the real (heavy) stages.
#include <tbb/parallel_for.h>
#include <tbb/blocked_range.h>

#include <chrono>
#include <random>
#include <thread>

#include "pipeline/fs.h"
#include "pipeline/stage.h"

namespace closecap::test {
namespace {

Status Sleep(const StageContext& ctx) {
  int ms = ctx.options.value("sleep_ms", 0);
  auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  // ignore_cancel: a stage that cannot check for cancellation inside its work (as CGAL's Poisson solver).
  const bool check = !ctx.options.value("ignore_cancel", false);
  while (std::chrono::steady_clock::now() < until) {
    if (check && ctx.Cancelled()) return Interrupted("cancelled");
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return Status::Ok();
}

// take: raw takes/<recording>.txt -> data.txt (upper-cased + suffix).
class Ingest : public Stage {
 public:
  std::string Name() const override { return "t_ingest"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kTake; }
  std::vector<std::string> Outputs() const override { return {"data.txt"}; }
  nlohmann::json DefaultOptions() const override {
    return {{"suffix", ""}, {"sleep_ms", 0}, {"ignore_cancel", false}, {"fail_on", "CORRUPT"}, {"warn_on", "DUBIOUS"}};
  }
  Status CheckOptions(const nlohmann::json& o) const override {
    if (o["sleep_ms"].get<int>() < 0) return InvalidArgument("sleep_ms must be >= 0");
    return Status::Ok();
  }
  Result<std::vector<std::string>> RawInputs(const StageContext& ctx) const override {
    return std::vector<std::string>{"takes/" + ctx.take->recording + ".txt"};
  }
  Status Run(const StageContext& ctx) const override {
    CLOSECAP_RETURN_IF_ERROR(Sleep(ctx));
    CLOSECAP_ASSIGN_OR_RETURN(const InputFile* in, ctx.Input("raw:takes/" + ctx.take->recording + ".txt"));
    CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(in->path));
    std::string bad = ctx.options["fail_on"];
    if (!bad.empty() && text.find(bad) != std::string::npos)
      return DataLoss(in->path.string() + ": corrupt recording (contains " + bad + ")");
    std::string dubious = ctx.options["warn_on"];
    if (!dubious.empty() && text.find(dubious) != std::string::npos) ctx.Warn("looks " + dubious + "\nsecond line");
    for (char& c : text) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    return WriteFileAtomic(ctx.output_dir / "data.txt", text + ctx.options["suffix"].get<std::string>());
  }
};

// object: raw objects/<scan>.txt -> shape.txt
class ObjectShape : public Stage {
 public:
  std::string Name() const override { return "t_object"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kObject; }
  std::vector<std::string> Outputs() const override { return {"shape.txt"}; }
  Result<std::vector<std::string>> RawInputs(const StageContext& ctx) const override {
    return std::vector<std::string>{"objects/" + ctx.object->scan + ".txt"};
  }
  Status Run(const StageContext& ctx) const override {
    CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(ctx.inputs.at(0).path));
    return WriteFileAtomic(ctx.output_dir / "shape.txt", "shape of " + ctx.object->id + ": " + text);
  }
};

// take: its objects' shapes + its own data; uses the seed and a parallel reduction.
class TakeObjects : public Stage {
 public:
  std::string Name() const override { return "t_take_obj"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kTake; }
  bool AppliesTo(const StageContext& ctx) const override { return !ctx.take->objects.empty(); }
  std::vector<InputDecl> Inputs() const override {
    return {{"t_ingest", "data.txt", Relation::kSame}, {"t_object", "shape.txt", Relation::kObjectsOfTake}};
  }
  std::vector<std::string> Outputs() const override { return {"combined.txt"}; }
  nlohmann::json DefaultOptions() const override { return {{"samples", 200000}}; }
  Status Run(const StageContext& ctx) const override {
    std::string out;
    for (const auto& f : ctx.inputs) {
      CLOSECAP_ASSIGN_OR_RETURN(std::string t, ReadFile(f.path));
      out += f.name + "@" + f.from.Id() + ": " + t + "\n";
    }
    // Random numbers from the node seed, summed in parallel in fixed blocks so
    // the result does not depend on the thread count.
    int n = ctx.options["samples"];
    std::vector<double> v(n);
    std::mt19937_64 rng(ctx.seed);
    std::uniform_real_distribution<double> u(0, 1);
    for (auto& x : v) x = u(rng);
    const int kBlock = 4096;
    int blocks = (n + kBlock - 1) / kBlock;
    std::vector<double> partial(blocks);
    tbb::parallel_for(0, blocks, [&](int b) {
      double s = 0;
      for (int i = b * kBlock; i < std::min(n, (b + 1) * kBlock); ++i) s += v[i] * v[i];
      partial[b] = s;
    });
    double total = 0;
    for (double p : partial) total += p;
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.17g", total);
    out += std::string("checksum ") + buf + "\n";
    return WriteFileAtomic(ctx.output_dir / "combined.txt", out);
  }
};

// session: all its takes' data -> summary.txt
class SessionSum : public Stage {
 public:
  std::string Name() const override { return "t_session_sum"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kSession; }
  std::vector<InputDecl> Inputs() const override { return {{"t_ingest", "data.txt", Relation::kAllInSession}}; }
  std::vector<std::string> Outputs() const override { return {"summary.txt"}; }
  Status Run(const StageContext& ctx) const override {
    std::string out;
    for (const auto& f : ctx.inputs) out += f.from.Id() + " " + f.sha256.substr(0, 12) + "\n";
    return WriteFileAtomic(ctx.output_dir / "summary.txt", out);
  }
};

// database: all sessions' summaries -> index.txt
class DbIndex : public Stage {
 public:
  std::string Name() const override { return "t_db_index"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kDatabase; }
  std::vector<InputDecl> Inputs() const override { return {{"t_session_sum", "summary.txt", Relation::kAll}}; }
  std::vector<std::string> Outputs() const override { return {"index.txt"}; }
  Status Run(const StageContext& ctx) const override {
    std::string out;
    for (const auto& f : ctx.inputs) {
      CLOSECAP_ASSIGN_OR_RETURN(std::string t, ReadFile(f.path));
      out += "# " + f.from.Id() + "\n" + t;
    }
    return WriteFileAtomic(ctx.output_dir / "index.txt", out);
  }
};

// A stage that is not deterministic (for the reproduce-detects-difference test).
class Clock : public Stage {
 public:
  std::string Name() const override { return "t_clock"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kSession; }
  std::vector<std::string> Outputs() const override { return {"now.txt"}; }
  Status Run(const StageContext& ctx) const override {
    auto now = std::chrono::steady_clock::now().time_since_epoch().count();
    return WriteFileAtomic(ctx.output_dir / "now.txt", std::to_string(now));
  }
};

// Two stages reading each other (cycle detection).
class CycleA : public Stage {
 public:
  std::string Name() const override { return "t_cycle_a"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kSession; }
  std::vector<InputDecl> Inputs() const override { return {{"t_cycle_b", "b.txt", Relation::kSame}}; }
  std::vector<std::string> Outputs() const override { return {"a.txt"}; }
  Status Run(const StageContext&) const override { return Status::Ok(); }
};
class CycleB : public Stage {
 public:
  std::string Name() const override { return "t_cycle_b"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kSession; }
  std::vector<InputDecl> Inputs() const override { return {{"t_cycle_a", "a.txt", Relation::kSame}}; }
  std::vector<std::string> Outputs() const override { return {"b.txt"}; }
  Status Run(const StageContext&) const override { return Status::Ok(); }
};

// A trivial take stage without inputs, for the 10,000-node benchmark.
class Trivial : public Stage {
 public:
  std::string Name() const override { return "t_trivial"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kTake; }
  std::vector<std::string> Outputs() const override { return {"out.txt"}; }
  Status Run(const StageContext& ctx) const override {
    return WriteFileAtomic(ctx.output_dir / "out.txt", ctx.scope.Id());
  }
};

// Session stage over all trivial takes (benchmark edges).
class TrivialSession : public Stage {
 public:
  std::string Name() const override { return "t_trivial_session"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kSession; }
  std::vector<InputDecl> Inputs() const override { return {{"t_trivial", "out.txt", Relation::kAllInSession}}; }
  std::vector<std::string> Outputs() const override { return {"count.txt"}; }
  Status Run(const StageContext& ctx) const override {
    return WriteFileAtomic(ctx.output_dir / "count.txt", std::to_string(ctx.inputs.size()));
  }
};

// take: a running count along the session's takes, carried forward through
// its own previous-take output (Relation::kPreviousTake).
class Chain : public Stage {
 public:
  std::string Name() const override { return "t_chain"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kTake; }
  std::vector<InputDecl> Inputs() const override {
    return {{"t_ingest", "data.txt", Relation::kSame}, {"t_chain", "chain.txt", Relation::kPreviousTake, true}};
  }
  std::vector<std::string> Outputs() const override { return {"chain.txt"}; }
  Status Run(const StageContext& ctx) const override {
    std::string prev;
    for (const InputFile* in : ctx.Inputs("t_chain/chain.txt")) {
      CLOSECAP_ASSIGN_OR_RETURN(prev, ReadFile(in->path));
      prev += ",";
    }
    return WriteFileAtomic(ctx.output_dir / "chain.txt", prev + ctx.scope.take);
  }
};

CLOSECAP_REGISTER_STAGE(Chain);
CLOSECAP_REGISTER_STAGE(TrivialSession);
CLOSECAP_REGISTER_STAGE(Ingest);
CLOSECAP_REGISTER_STAGE(ObjectShape);
CLOSECAP_REGISTER_STAGE(TakeObjects);
CLOSECAP_REGISTER_STAGE(SessionSum);
CLOSECAP_REGISTER_STAGE(DbIndex);
CLOSECAP_REGISTER_STAGE(Clock);
CLOSECAP_REGISTER_STAGE(CycleA);
CLOSECAP_REGISTER_STAGE(CycleB);
CLOSECAP_REGISTER_STAGE(Trivial);

}  // namespace
}  // namespace closecap::test
