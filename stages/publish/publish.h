// `closecap publish`: the public release of a processed database.
//
// Reads the database tree <output>/database/<session>/... (stage folders that
// link into <output>/cache/<key>/, each with its manifest.json) for every take
// and object of the config, and writes a self-contained release folder:
//
//   takes/<session>/<take>/   take.glb take.fbx motion.bvh joints.csv objects.csv
//                             qa/<stage>/<qa file>   take.json take.html take.glb.js
//                             thumbnail.png preview.mp4 (with previews)
//   objects/<session>/<object>/mesh.ply
//   sessions/<session>/qa/<stage>/<qa file>
//   index.html database.json README LICENSE CITATION.cff SHA256SUMS
//   site/ (the viewer's CSS and JS, from tools/site/)  vendor/three/ (three.js bundled, its LICENSE)
//
// The release is a pure function of the database and the release metadata: the
// same inputs give the same bytes (no times, no host, sorted keys). Every file
// is compared by SHA-256 with what the folder already holds and written (atomic
// rename) only when it differs, so re-publishing after one take changed
// rewrites that take's files and the catalogue files (database.json,
// index.html, SHA256SUMS) only. Files a previous release listed in its
// SHA256SUMS that the new one no longer has are removed; nothing else in the
// folder is touched.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/config.h"
#include "pipeline/status.h"
#include "stages/publish/previews.h"

namespace closecap::publish {

struct PublishOptions {
  // The release folder (created if missing).
  std::filesystem::path to;
  // The processed database (its database/ and cache/ folders); empty = the config's default output.
  std::filesystem::path output;
  // Release metadata (YAML: title, description, version, license, license_text, authors, doi, url,
  // date_released, keywords); empty = <config stem>.release.yaml beside the config when it exists.
  std::filesystem::path release_file;
  // The site's templates, CSS and JS (tools/site/ of the source tree by default).
  std::filesystem::path site_dir;
  // An installed npm `three` (tools/clients/node_modules/three by default).
  std::filesystem::path three_dir;
  // Publish the takes that have an export and list the others as missing, instead of failing.
  bool allow_partial = false;
  // Per take thumbnail.png and preview.mp4, rendered by `previews_tools.script` after the take pages are
  // written (only for takes whose page, glb or viewer changed, or whose previews are missing or older than
  // the script), then hashed into SHA256SUMS; take.json, database.json and the pages name them.
  bool previews = false;
  PreviewTools preview_tools;
};

struct PublishSummary {
  int takes = 0, objects = 0, missing_takes = 0;
  int written = 0, unchanged = 0, removed = 0;
  std::vector<std::string> written_files;  // relative paths, sorted
  std::vector<std::string> warnings;       // e.g. missing optional files
  std::string ToString() const;            // the command's summary line
};

Result<PublishSummary> Publish(const DatabaseConfig& config, const PublishOptions& options);

// SHA256SUMS ("<sha256>  <relative path>" lines, as sha256sum writes them): path -> hash. DataLoss naming the
// file and line on anything else.
Result<std::map<std::string, std::string>> ReadSha256Sums(const std::filesystem::path& file);

}  // namespace closecap::publish
