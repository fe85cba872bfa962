#include "pipeline/stage.h"

#include <spdlog/spdlog.h>

#include <stdexcept>

namespace closecap {

const char* ScopeName(Scope s) {
  switch (s) {
    case Scope::kDatabase: return "database";
    case Scope::kSession: return "session";
    case Scope::kObject: return "object";
    case Scope::kTake: return "take";
  }
  return "?";
}

std::string ScopeRef::Id() const {
  switch (scope) {
    case Scope::kDatabase: return "database";
    case Scope::kSession: return session;
    case Scope::kObject: return session + "/obj:" + object;
    case Scope::kTake: return session + "/" + take;
  }
  return "?";
}

std::vector<const InputFile*> StageContext::Inputs(const std::string& name) const {
  std::vector<const InputFile*> out;
  for (const auto& f : inputs)
    if (f.name == name) out.push_back(&f);
  return out;
}

void StageContext::Warn(const std::string& message) const {
  spdlog::warn("{}: {}", scope.Id(), message);
  if (!warnings) return;
  std::lock_guard<std::mutex> lock(warnings->mu);
  warnings->messages.push_back(message);
}

Result<const InputFile*> StageContext::Input(const std::string& name) const {
  auto all = Inputs(name);
  if (all.empty()) return NotFound(scope.Id() + ": no input named " + name);
  if (all.size() > 1) return FailedPrecondition(scope.Id() + ": several inputs named " + name);
  return all.front();
}

StageRegistry& StageRegistry::Global() {
  static StageRegistry r;
  return r;
}

void StageRegistry::Register(std::unique_ptr<Stage> stage) {
  std::string name = stage->Name();
  if (stages_.count(name)) throw std::logic_error("stage registered twice: " + name);
  stages_[name] = std::move(stage);
}

const Stage* StageRegistry::Find(const std::string& name) const {
  auto it = stages_.find(name);
  return it == stages_.end() ? nullptr : it->second.get();
}

std::vector<const Stage*> StageRegistry::All() const {
  std::vector<const Stage*> out;
  for (const auto& [n, s] : stages_) out.push_back(s.get());
  return out;
}

}  // namespace closecap
