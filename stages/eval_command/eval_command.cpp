// `closecap eval OUTPUT_DIR --gt SESSION_DIR/gt [--session ID] [--json FILE]`:
// prints the accuracy table of a processed database against the simulator's
// ground truth and optionally writes it as JSON (eval_report.h).
#include <iostream>
#include <memory>

#include <nlohmann/json.hpp>

#include "pipeline/cli.h"
#include "pipeline/fs.h"
#include "stages/eval_command/eval_report.h"

namespace closecap {
namespace {

struct EvalArgs {
  std::string output_dir, gt_dir, session, json_path;
};

[[noreturn]] void Fail(const std::string& msg, int code = 1) {
  std::cerr << "closecap eval: " << msg << "\n";
  ExitWith(code);
}

void RunEval(const EvalArgs& a) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path out(a.output_dir), gt(a.gt_dir);
  if (!fs::is_directory(out / "database", ec))
    Fail(a.output_dir + ": not a processed database (no database/ folder; run `closecap run` first)");
  if (!fs::is_regular_file(gt / "scene.json", ec))
    Fail(a.gt_dir + ": not a ground-truth folder (no scene.json; expected SESSION_DIR/gt)");
  std::string session = a.session;
  if (session.empty()) {
    auto scene = ReadFile(gt / "scene.json");
    if (scene.ok()) {
      try {
        session = nlohmann::json::parse(*scene).value("session", "");
      } catch (const std::exception& e) {
        Fail((gt / "scene.json").string() + ": not valid JSON: " + e.what());
      }
    }
    if (session.empty()) Fail("no --session given and " + (gt / "scene.json").string() + " names none");
  }
  if (!fs::is_directory(out / "database" / session, ec))
    Fail(a.output_dir + ": database has no session \"" + session + "\" (" + (out / "database" / session).string() +
         " missing)");
  auto r = evalreport::EvaluateSession(out, gt, session);
  if (!r.ok()) Fail(r.status().ToString());
  std::vector<evalreport::SessionEval> all{*r};
  std::cout << evalreport::FormatTable(all);
  if (!a.json_path.empty()) {
    Status st = WriteFileAtomic(a.json_path, evalreport::ToJson(all));
    if (!st.ok()) Fail(a.json_path + ": " + st.ToString());
  }
}

void AddEvalCommand(CLI::App& app) {
  auto args = std::make_shared<EvalArgs>();
  CLI::App* c = app.add_subcommand("eval", "Compare a processed database with a simulated session's ground truth");
  c->add_option("output_dir", args->output_dir, "Processed database (the config's output folder)")->required();
  c->add_option("--gt", args->gt_dir, "Ground-truth folder of the simulated session (SESSION_DIR/gt)")->required();
  c->add_option("--session", args->session, "Session id (default: the one named in gt/scene.json)");
  c->add_option("--json", args->json_path, "Also write the figures as JSON to this file");
  c->callback([args] { RunEval(*args); });
}

}  // namespace
}  // namespace closecap

CLOSECAP_REGISTER_COMMAND(closecap::AddEvalCommand);
