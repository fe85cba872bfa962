// Previews of a release's takes (thumbnail.png, preview.mp4): rendered by tools/clients/render_previews.js
// (node + playwright-core driving Chromium headless on the take pages, ffmpeg encoding), which publish runs
// after the take pages are written and before the catalogue and SHA256SUMS are.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/status.h"

namespace closecap::publish {

struct PreviewTools {
  std::filesystem::path script;                 // render_previews.js (its folder holds node_modules/playwright-core)
  std::string node = "node", ffmpeg = "ffmpeg";  // looked up in PATH unless they hold a '/'
  std::string chromium = "/usr/bin/chromium";
  int width = 320, height = 240, fps = 12;
};

// What is missing to render previews (empty: everything is there): node, ffmpeg, chromium, the script,
// playwright-core.
std::vector<std::string> MissingPreviewTools(const PreviewTools& tools);

// Renders the previews of `takes` ("<session>/<take>") of the release folder `release`; the renderer's
// progress lines go to stderr. An error names the exit status.
Status RenderPreviews(const PreviewTools& tools, const std::filesystem::path& release,
                      const std::vector<std::string>& takes);

}  // namespace closecap::publish
