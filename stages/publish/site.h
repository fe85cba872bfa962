// The release's static site: index.html (every take, filters) and one
// take.html per take (three.js viewer, QA, downloads), filled from the
// templates in tools/site/ (`{{name}}` placeholders, values HTML-escaped), and
// the release's README, LICENSE and CITATION.cff.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/status.h"

namespace closecap::publish {

struct SiteTemplates {
  std::string index_html, take_html;
  std::map<std::string, std::string> assets;  // copied into <release>/site/: CSS and JS
};

// Reads index.html, take.html and the assets (style.css, index.js, take.js) from `dir`.
Result<SiteTemplates> LoadSiteTemplates(const std::filesystem::path& dir);

struct TakeRow {
  nlohmann::json take;  // the take's take.json
  std::string page;     // its take.html, relative to the release root
};

Result<std::string> RenderTakePage(const SiteTemplates& site, const nlohmann::json& release, const nlohmann::json& take);
Result<std::string> RenderIndexPage(const SiteTemplates& site, const nlohmann::json& release,
                                    const nlohmann::json& catalogue, const std::vector<TakeRow>& rows);
std::string RenderReadme(const nlohmann::json& release, const nlohmann::json& catalogue);
std::string RenderLicense(const nlohmann::json& release);
std::string RenderCitation(const nlohmann::json& release);

// Replaces every {{name}} of `tmpl` with values[name] (inserted as is: callers escape). An unknown or
// unterminated placeholder is an error naming it.
Result<std::string> FillTemplate(const std::string& tmpl, const std::map<std::string, std::string>& values,
                                 const std::string& where);
std::string HtmlEscape(const std::string& s);

}  // namespace closecap::publish
