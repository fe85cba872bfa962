// `closecap publish CONFIG --to DIR [--output OUT] [--release FILE] [--allow-partial] [--previews|--no-previews]`
//
// Writes the public release of a processed database (see publish.h): the
// downloads of every take, its QA and provenance, the catalogue and a static
// site that plays every take in a browser. Only files whose bytes changed are
// rewritten; the summary line counts written and unchanged files.
#include <filesystem>
#include <iostream>

#include "pipeline/cli.h"
#include "pipeline/config.h"
#include "stages/publish/publish.h"

namespace closecap {
namespace {

struct PublishArgs {
  std::string config, to, output, release, site = CLOSECAP_SITE_DIR, three = CLOSECAP_THREE_DIR;
  std::string renderer = CLOSECAP_CLIENTS_DIR "/render_previews.js", chromium = "/usr/bin/chromium";
  bool allow_partial = false, list = false, previews = false, no_previews = false;
};

void RunPublish(const PublishArgs& a) {
  auto config = LoadDatabaseConfig(a.config);
  if (!config.ok()) {
    std::cerr << "closecap publish: " << config.status().message() << "\n";
    ExitWith(2);
  }
  publish::PublishOptions o;
  o.to = a.to;
  o.output = a.output;
  o.release_file = a.release;
  o.site_dir = a.site;
  o.three_dir = a.three;
  o.allow_partial = a.allow_partial;
  o.preview_tools.script = a.renderer;
  o.preview_tools.chromium = a.chromium;
  // Previews: on when their tools are there (node, ffmpeg, chromium, playwright-core), unless --no-previews;
  // --previews insists.
  if (a.previews && a.no_previews) {
    std::cerr << "closecap publish: --previews and --no-previews exclude each other\n";
    ExitWith(2);
  }
  if (!a.no_previews) {
    const auto missing = publish::MissingPreviewTools(o.preview_tools);
    std::string list;
    for (const auto& m : missing) list += (list.empty() ? "" : ", ") + m;
    if (missing.empty()) {
      o.previews = true;
    } else if (a.previews) {
      std::cerr << "closecap publish: --previews needs " << list << " (scripts/install_deps.sh)\n";
      ExitWith(2);
    } else {
      std::cerr << "warning: no previews (thumbnails, preview videos): missing " << list
                << " (scripts/install_deps.sh; --no-previews silences this)\n";
    }
  }
  auto sum = publish::Publish(*config, o);
  if (!sum.ok()) {
    std::cerr << "closecap publish: " << sum.status().ToString() << "\n";
    ExitWith(sum.status().code() == StatusCode::kInvalidArgument ? 2 : 1);
  }
  for (const auto& w : sum->warnings) std::cerr << "warning: " << w << "\n";
  if (a.list)
    for (const auto& f : sum->written_files) std::cout << "written " << f << "\n";
  std::cout << sum->ToString() << "\n";
  std::cout << "release: " << std::filesystem::absolute(a.to).lexically_normal().string() << "/index.html\n";
}

void AddPublishCommand(CLI::App& app) {
  auto args = std::make_shared<PublishArgs>();
  CLI::App* cmd = app.add_subcommand("publish", "write the public release of a processed database: downloads, "
                                                "catalogue, checksums and a static site with a take viewer");
  cmd->add_option("config", args->config, "database config (YAML)")->required();
  cmd->add_option("--to", args->to, "release folder (created; only changed files are rewritten)")->required();
  cmd->add_option("--output", args->output, "processed output folder (default: the config's output)");
  cmd->add_option("--release", args->release,
                  "release metadata YAML (title, description, version, license, license_text, authors, doi, url, "
                  "date_released, keywords); default: <config stem>.release.yaml beside the config, if present");
  cmd->add_option("--site", args->site, "site templates folder")->capture_default_str();
  cmd->add_option("--three", args->three, "installed npm three (node_modules/three)")->capture_default_str();
  cmd->add_flag("--allow-partial", args->allow_partial, "publish the exported takes when some takes have no export");
  cmd->add_flag("--list", args->list, "print every file written");
  cmd->add_flag("--previews", args->previews,
                "render each take's thumbnail.png and preview.mp4 (headless Chromium + ffmpeg; the default when "
                "node, ffmpeg, chromium and playwright-core are installed)");
  cmd->add_flag("--no-previews", args->no_previews, "publish without thumbnails and preview videos");
  cmd->add_option("--renderer", args->renderer, "the preview renderer (node script)")->capture_default_str();
  cmd->add_option("--chromium", args->chromium, "Chromium for the preview renderer")->capture_default_str();
  cmd->callback([args]() { RunPublish(*args); });
}

}  // namespace
}  // namespace closecap

void AddPublishCommand(CLI::App& app) { closecap::AddPublishCommand(app); }
CLOSECAP_REGISTER_COMMAND(AddPublishCommand);
