// A minimal ES-module-to-classic-script bundler for the release's viewer.
//
// Chromium blocks ES modules (and fetch) on file:// pages, and three.js ships
// only ES modules (build/three.cjs is a stub since r17x). The release must work
// from a folder opened in a browser, so `closecap publish` turns the few
// modules the viewer needs (three's build, GLTFLoader, OrbitControls and their
// helpers) into one classic script that sets window.THREE.
//
// Only the statement forms three's own files use are accepted, each starting a
// line:  import { a, b as c } from 'spec';   export { a, b as c } [from 'spec'];
// Any other import/export form (default, star, declarations, import.meta,
// dynamic import()) is an error naming the file and line, so a three upgrade
// that changes its style fails loudly at publish time, never in a browser.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/status.h"

namespace closecap::publish {

struct JsModule {
  std::string id;      // resolved identifier, e.g. "three/build/three.module.js"
  std::string source;  // module text
  // specifier as written in the source -> id of the module it resolves to
  std::map<std::string, std::string> imports;
};

// Bundles `modules` (dependencies before dependants) into one classic script.
// `globals` maps a global name to {module id, export name}: the script ends by
// assigning them to window.<first part of the name> (e.g. "THREE" -> the whole
// namespace of a module when the export name is "*", "THREE.GLTFLoader" -> one
// export). Deterministic: the same modules give the same bytes.
Result<std::string> BundleClassic(const std::vector<JsModule>& modules,
                                  const std::vector<std::pair<std::string, std::pair<std::string, std::string>>>& globals);

// Reads three's build and the viewer's addons from an installed npm `three`
// (node_modules/three) and bundles them: window.THREE with GLTFLoader and
// OrbitControls attached. Returns the script.
Result<std::string> BundleThreeViewer(const std::filesystem::path& three_dir);

}  // namespace closecap::publish
