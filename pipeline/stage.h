// The one narrow interface through which the engine knows a stage.
//
// A stage is applied to a scope (the database, a session, an object of a
// session, or a take); each application is a node of the DAG. A stage declares
// which artifacts it reads (outputs of other stages, addressed by stage name
// and file name, and raw session files) and which files it writes. Its Run()
// is a pure function of its options and inputs: it writes its declared outputs
// into ctx.output_dir and nothing else, deterministically (every random choice
// seeded from ctx.seed), so the engine can cache it by content.
#pragma once

#include <nlohmann/json.hpp>

#include <atomic>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "pipeline/config.h"
#include "pipeline/status.h"

namespace closecap {

enum class Scope { kDatabase, kSession, kObject, kTake };
const char* ScopeName(Scope s);

// Which node(s) of the producing stage an input comes from, relative to the
// consumer's scope.
enum class Relation {
  kSame,         // same scope instance (take -> same take, session -> same session)
  kSession,      // the consumer's session (take/object -> its session)
  kObjectsOfTake,// each object used in the consumer take (take -> objects of that session)
  kAllInSession, // every instance of the producer's scope within the consumer's session
  kAll,          // every instance in the database
  kPreviousTake, // take -> the nearest earlier take of the same session (config order) that has a node of the
                 // producer; none for the first take. Lets a take stage carry state forward, e.g. the
                 // previous take's marker-to-object offset, and may name the consumer's own stage.
};

struct InputDecl {
  std::string stage;     // producing stage
  std::string artifact;  // file name the producer declares in outputs()
  Relation relation = Relation::kSame;
  bool optional = false; // if the producer is not in the pipeline, proceed without
};

// Where a node sits: ids are empty when not applicable.
struct ScopeRef {
  Scope scope = Scope::kDatabase;
  std::string session;
  std::string object;  // for kObject
  std::string take;    // for kTake
  std::string Id() const;  // "s01", "s01/take02", "s01/obj:bottle", "database"
};

// One resolved input file of a node.
struct InputFile {
  std::string name;           // "<stage>/<artifact>" or "raw:<relative path>"
  ScopeRef from;              // producing scope (for stage inputs)
  std::filesystem::path path; // absolute path to read
  std::string sha256;
};

struct StageContext {
  ScopeRef scope;
  const DatabaseConfig* database = nullptr;   // whole config (read-only)
  const SessionConfig* session = nullptr;     // null for database scope
  const ObjectConfig* object = nullptr;       // for object scope
  const TakeConfig* take = nullptr;           // for take scope
  nlohmann::json options;                     // effective options (defaults applied, typed)
  std::vector<InputFile> inputs;              // resolved, in declaration order
  std::filesystem::path output_dir;           // write declared outputs here
  uint64_t seed = 0;                          // derived from the node key
  const std::atomic<bool>* cancel = nullptr;  // set on Ctrl-C: return Interrupted soon
  // Where Warn() goes; set by the engine (null in unit tests: Warn() only logs).
  struct WarningSink {
    std::mutex mu;
    std::vector<std::string> messages;
  };
  WarningSink* warnings = nullptr;

  // All inputs with this name ("<stage>/<artifact>" or "raw:<path>").
  std::vector<const InputFile*> Inputs(const std::string& name) const;
  // The single input with this name, or NotFound.
  Result<const InputFile*> Input(const std::string& name) const;
  bool Cancelled() const { return cancel && cancel->load(); }
  // A result worth a person's look that is not a failure (e.g. a low-confidence
  // alignment). Stored with the node and listed in every run's summary, cached
  // or not, so a night's run ends with the list of takes to check. Thread-safe.
  void Warn(const std::string& message) const;
};

class Stage {
 public:
  virtual ~Stage() = default;
  virtual std::string Name() const = 0;
  // Bump when the implementation changes its outputs: part of every cache key.
  virtual int Version() const = 0;
  virtual Scope GetScope() const = 0;
  // Whether the stage applies to this scope instance (e.g. only takes with objects).
  virtual bool AppliesTo(const StageContext& ctx) const { (void)ctx; return true; }
  virtual std::vector<InputDecl> Inputs() const { return {}; }
  // Raw session files this node reads, relative to the session folder.
  virtual Result<std::vector<std::string>> RawInputs(const StageContext& ctx) const {
    (void)ctx;
    return std::vector<std::string>{};
  }
  // File names written into output_dir (all must exist after Run).
  virtual std::vector<std::string> Outputs() const = 0;
  // Built-in defaults; configs/stages/<name>.yaml overrides them and must only
  // use keys present here.
  virtual nlohmann::json DefaultOptions() const { return nlohmann::json::object(); }
  // Checks effective options (the stage's Options::Check()).
  virtual Status CheckOptions(const nlohmann::json& options) const { (void)options; return Status::Ok(); }
  virtual Status Run(const StageContext& ctx) const = 0;
};

class StageRegistry {
 public:
  static StageRegistry& Global();
  void Register(std::unique_ptr<Stage> stage);
  const Stage* Find(const std::string& name) const;
  std::vector<const Stage*> All() const;  // sorted by name

 private:
  std::map<std::string, std::unique_ptr<Stage>> stages_;
};

struct StageRegistrar {
  explicit StageRegistrar(std::unique_ptr<Stage> s) { StageRegistry::Global().Register(std::move(s)); }
};

}  // namespace closecap

#define CLOSECAP_REGISTER_STAGE(Type) \
  static ::closecap::StageRegistrar CLOSECAP_CONCAT(_closecap_stage_, __LINE__)(std::make_unique<Type>())
