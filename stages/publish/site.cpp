#include "stages/publish/site.h"

#include <cstdio>
#include <set>
#include <sstream>

#include "pipeline/fs.h"

namespace closecap::publish {
namespace {

using nlohmann::json;

// A value of take.json as text: strings as they are, numbers as JSON prints them (shortest round trip).
std::string Text(const json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_boolean()) return v.get<bool>() ? "yes" : "no";
  if (v.is_null()) return "";
  if (v.is_number_float()) {  // 6 significant digits on the page; take.json keeps every digit
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v.get<double>());
    return buf;
  }
  return v.dump();
}

std::string Join(const json& list, const std::string& sep) {
  std::string out;
  for (const auto& e : list) out += (out.empty() ? "" : sep) + Text(e);
  return out;
}

std::string Link(const std::string& href, const std::string& text) {
  return "<a href=\"" + HtmlEscape(href) + "\">" + HtmlEscape(text) + "</a>";
}

std::string Str(const json& release, const char* key) {
  return release.contains(key) && release[key].is_string() ? release[key].get<std::string>() : "";
}

// YAML double-quoted scalar.
std::string YamlQuote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    out += c;
  }
  return out + "\"";
}

std::string StatusBadge(const std::string& status) {
  return "<span class=\"status status-" + HtmlEscape(status) + "\">" + HtmlEscape(status) + "</span>";
}

}  // namespace

std::string HtmlEscape(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

Result<std::string> FillTemplate(const std::string& tmpl, const std::map<std::string, std::string>& values,
                                 const std::string& where) {
  std::string out;
  size_t pos = 0;
  while (true) {
    size_t open = tmpl.find("{{", pos);
    if (open == std::string::npos) {
      out.append(tmpl, pos, std::string::npos);
      break;
    }
    size_t close = tmpl.find("}}", open);
    if (close == std::string::npos) return InvalidArgument(where + ": unterminated {{ placeholder");
    const std::string name = tmpl.substr(open + 2, close - open - 2);
    auto it = values.find(name);
    if (it == values.end()) return InvalidArgument(where + ": unknown placeholder {{" + name + "}}");
    out.append(tmpl, pos, open - pos);
    out += it->second;
    pos = close + 2;
  }
  return out;
}

Result<SiteTemplates> LoadSiteTemplates(const std::filesystem::path& dir) {
  SiteTemplates t;
  auto read = [&](const std::string& name, std::string* out) -> Status {
    auto text = ReadFile(dir / name);
    if (!text.ok())
      return NotFound("site template " + (dir / name).string() + " not found (tools/site/ of the source tree; or --site)");
    *out = std::move(*text);
    return Status::Ok();
  };
  CLOSECAP_RETURN_IF_ERROR(read("index.html", &t.index_html));
  CLOSECAP_RETURN_IF_ERROR(read("take.html", &t.take_html));
  for (const char* a : {"style.css", "index.js", "take.js"}) CLOSECAP_RETURN_IF_ERROR(read(a, &t.assets[a]));
  return t;
}

Result<std::string> RenderTakePage(const SiteTemplates& site, const json& release, const json& take) {
  const std::string root = "../../../";
  const std::string id = take["session"].get<std::string>() + " / " + take["take"].get<std::string>();
  std::string downloads = "<ul class=\"downloads\">\n";
  const json& files = take["files"];
  for (const char* f : {"take.glb", "take.fbx", "motion.bvh", "joints.csv", "objects.csv"})
    if (files.contains(f))
      downloads += "  <li>" + Link(f, f) + " <span class=\"size\">" + Text(files[f]) + " bytes</span></li>\n";
  downloads += "  <li>" + Link("take.json", "take.json") + " <span class=\"size\">catalogue entry, QA, provenance</span></li>\n";
  for (auto it = take["object_meshes"].begin(); it != take["object_meshes"].end(); ++it)
    downloads += "  <li>" + Link(root + it.value().get<std::string>(), it.key() + " mesh.ply") + "</li>\n";
  for (auto it = files.begin(); it != files.end(); ++it)
    if (it.key().rfind("qa/", 0) == 0) downloads += "  <li>" + Link(it.key(), it.key()) + "</li>\n";
  downloads += "</ul>";

  std::string images;
  for (const auto& img : take["qa_images"]) {
    const std::string p = img.get<std::string>();
    images += "<figure><a href=\"" + HtmlEscape(p) + "\"><img src=\"" + HtmlEscape(p) + "\" alt=\"" + HtmlEscape(p) +
              "\"></a><figcaption>" + HtmlEscape(p) + "</figcaption></figure>\n";
  }
  for (const auto& img : take["session_qa"]) {
    const std::string p = img.get<std::string>();
    if (p.size() < 4 || (p.substr(p.size() - 4) != ".svg" && p.substr(p.size() - 4) != ".png")) continue;
    images += "<figure><a href=\"" + HtmlEscape(root + p) + "\"><img src=\"" + HtmlEscape(root + p) + "\" alt=\"" +
              HtmlEscape(p) + "\"></a><figcaption>session: " + HtmlEscape(p) + "</figcaption></figure>\n";
  }

  std::string figures;
  for (auto st = take["qa"].begin(); st != take["qa"].end(); ++st) {
    figures += "<table class=\"figures\"><caption>" + HtmlEscape(st.key()) + "</caption>\n";
    for (auto f = st.value().begin(); f != st.value().end(); ++f) {
      if (f.value().is_object()) {
        for (auto g = f.value().begin(); g != f.value().end(); ++g) {
          std::string v;
          if (g.value().is_object()) {
            for (auto h = g.value().begin(); h != g.value().end(); ++h)
              v += (v.empty() ? "" : ", ") + h.key() + " " + Text(h.value());
          } else {
            v = Text(g.value());
          }
          figures += "<tr><th>" + HtmlEscape(f.key() + "." + g.key()) + "</th><td>" + HtmlEscape(v) + "</td></tr>\n";
        }
      } else {
        figures += "<tr><th>" + HtmlEscape(f.key()) + "</th><td>" + HtmlEscape(Text(f.value())) + "</td></tr>\n";
      }
    }
    figures += "</table>\n";
  }

  std::string warnings;
  if (take["warnings"].empty()) {
    warnings = "<p class=\"no-warnings\">No warnings.</p>";
  } else {
    warnings = "<ul class=\"warnings\">\n";
    for (const auto& w : take["warnings"])
      warnings += "  <li><code>" + HtmlEscape(Text(w["node"])) + "</code> " + HtmlEscape(Text(w["message"])) + "</li>\n";
    warnings += "</ul>";
  }

  std::string nodes = "<table class=\"nodes\"><tr><th>node</th><th>manifest key</th><th>tool</th></tr>\n";
  for (const auto& n : take["nodes"])
    nodes += "<tr><td>" + HtmlEscape(Text(n["node"])) + "</td><td><code>" + HtmlEscape(Text(n["key"])) +
             "</code></td><td>" + HtmlEscape(Text(n["tool_version"])) + "</td></tr>\n";
  nodes += "</table>";

  // The rendered preview (publish --previews): a muted looping video, the thumbnail as its poster.
  std::string preview;
  if (take.contains("previews") && take["previews"].is_object()) {
    const json& p = take["previews"];
    preview = "<figure class=\"preview\"><video id=\"preview\" src=\"" + HtmlEscape(Text(p["video"])) +
              "\" poster=\"" + HtmlEscape(Text(p["thumbnail"])) + "\" width=\"" + Text(p["width"]) +
              "\" height=\"" + Text(p["height"]) +
              "\" muted loop autoplay playsinline controls preload=\"auto\"></video><figcaption>Preview (" +
              Text(p["fps"]) + " fps, rendered offscreen; " + Link(Text(p["video"]), Text(p["video"])) + ", " +
              Link(Text(p["thumbnail"]), Text(p["thumbnail"])) + ")</figcaption></figure>";
  }

  std::map<std::string, std::string> v = {
      {"title", HtmlEscape(id + " - " + Str(release, "title"))},
      {"release_title", HtmlEscape(Str(release, "title"))},
      {"root", root},
      {"session", HtmlEscape(Text(take["session"]))},
      {"take", HtmlEscape(Text(take["take"]))},
      {"objects", HtmlEscape(take["objects"].empty() ? "none" : Join(take["objects"], ", "))},
      {"frames", Text(take["frames"])},
      {"rate_hz", Text(take["rate_hz"])},
      {"duration_s", Text(take["duration_s"])},
      {"qa_status", StatusBadge(Text(take["qa_status"]))},
      {"downloads", downloads},
      {"qa_images", images},
      {"qa_figures", figures},
      {"warnings", warnings},
      {"nodes", nodes},
      {"preview", preview},
  };
  return FillTemplate(site.take_html, v, "take.html");
}

Result<std::string> RenderIndexPage(const SiteTemplates& site, const json& release, const json& catalogue,
                                    const std::vector<TakeRow>& rows) {
  std::set<std::string> objects;
  std::string session_options, object_options;
  for (const auto& s : catalogue["sessions"])
    session_options += "<option value=\"" + HtmlEscape(Text(s["id"])) + "\">" + HtmlEscape(Text(s["id"])) + "</option>";
  for (const auto& r : rows)
    for (const auto& o : r.take["objects"]) objects.insert(Text(o));
  for (const auto& o : objects)
    object_options += "<option value=\"" + HtmlEscape(o) + "\">" + HtmlEscape(o) + "</option>";

  std::string body;
  for (const auto& r : rows) {
    const json& t = r.take;
    const std::string dir = r.page.substr(0, r.page.rfind('/') + 1);
    std::string downloads;
    for (const char* f : {"take.glb", "take.fbx", "motion.bvh", "joints.csv", "objects.csv"})
      if (t["files"].contains(f)) downloads += Link(dir + f, f) + " ";
    downloads += Link(dir + "take.json", "take.json");
    // The take's thumbnail (publish --previews) inside the link to its page, shown at half size.
    std::string name = HtmlEscape(Text(t["session"]) + " / " + Text(t["take"]));
    std::string link = Link(r.page, Text(t["session"]) + " / " + Text(t["take"]));
    if (t.contains("previews") && t["previews"].is_object()) {
      const json& p = t["previews"];
      link = "<a class=\"thumb\" href=\"" + HtmlEscape(r.page) + "\"><img src=\"" +
             HtmlEscape(dir + Text(p["thumbnail"])) + "\" width=\"" + std::to_string(p["width"].get<int>() / 2) +
             "\" height=\"" + std::to_string(p["height"].get<int>() / 2) + "\" alt=\"" + name +
             "\"><span>" + name + "</span></a>";
    }
    body += "<tr class=\"take\" data-session=\"" + HtmlEscape(Text(t["session"])) + "\" data-objects=\"" +
            HtmlEscape(Join(t["objects"], " ")) + "\" data-status=\"" + HtmlEscape(Text(t["qa_status"])) + "\">" +
            "<td>" + link + "</td>" +
            "<td>" + HtmlEscape(t["objects"].empty() ? "none" : Join(t["objects"], ", ")) + "</td>" +
            "<td class=\"num\">" + Text(t["frames"]) + "</td>" + "<td class=\"num\">" + Text(t["rate_hz"]) + "</td>" +
            "<td class=\"num\">" + Text(t["duration_s"]) + "</td>" + "<td>" + StatusBadge(Text(t["qa_status"])) +
            (t["warnings"].empty() ? "" : " " + std::to_string(t["warnings"].size())) + "</td>" +
            "<td class=\"downloads\">" + downloads + "</td></tr>\n";
  }
  std::string objects_list;
  for (const auto& s : catalogue["sessions"])
    for (const auto& o : s["objects"])
      if (o["mesh"].is_string())
        objects_list += "<li>" + Link(o["mesh"].get<std::string>(), Text(s["id"]) + " / " + Text(o["id"])) + "</li>\n";
  std::string missing;
  for (const auto& m : catalogue["missing_takes"])
    missing += "<li>" + HtmlEscape(Text(m["session"]) + " / " + Text(m["take"])) + " (not exported)</li>\n";
  if (!missing.empty()) missing = "<h2>Not published</h2><ul class=\"missing\">" + missing + "</ul>";

  std::map<std::string, std::string> v = {
      {"title", HtmlEscape(Str(release, "title"))},
      {"description", HtmlEscape(Str(release, "description"))},
      {"version", HtmlEscape(Str(release, "version"))},
      {"license", HtmlEscape(Str(release, "license"))},
      {"take_count", std::to_string(rows.size())},
      {"session_options", session_options},
      {"object_options", object_options},
      {"rows", body},
      {"objects", objects_list},
      {"missing", missing},
  };
  return FillTemplate(site.index_html, v, "index.html");
}

std::string RenderReadme(const json& release, const json& catalogue) {
  std::ostringstream r;
  const std::string title = Str(release, "title");
  r << title << "\n" << std::string(title.size(), '=') << "\n\n" << Str(release, "description") << "\n\n";
  if (!Str(release, "version").empty()) r << "Version: " << Str(release, "version") << "\n";
  if (!Str(release, "doi").empty()) r << "DOI: " << Str(release, "doi") << "\n";
  if (!Str(release, "url").empty()) r << "URL: " << Str(release, "url") << "\n";
  r << "License: " << Str(release, "license") << " (LICENSE); how to cite: CITATION.cff\n\n";
  int takes = 0;
  for (const auto& s : catalogue["sessions"]) takes += static_cast<int>(s["takes"].size());
  r << "Contents: " << catalogue["sessions"].size() << " sessions, " << takes << " takes.\n\n";
  r << "Browse: open index.html in a browser (it works from the folder itself, file://, or from any static web\n"
       "server). Each take page plays take.glb with three.js (vendor/three/, no network needed) and shows the\n"
       "take's quality figures, QA plots and warnings.\n\n"
       "Verify: sha256sum -c SHA256SUMS   (every file of the release, relative paths)\n\n"
       "Layout\n------\n"
       "database.json                      the catalogue: sessions, takes, objects, downloads\n"
       "takes/<session>/<take>/take.glb    glTF 2.0: skeleton, skinned proxy actor mesh, animated objects (y-up, metres)\n"
       "takes/<session>/<take>/take.fbx    binary FBX 7.4, the same content (y-up, centimetres)\n"
       "takes/<session>/<take>/motion.bvh  the skeleton's motion (y-up, metres)\n"
       "takes/<session>/<take>/joints.csv  joint angles and root pose per tracker frame (z-up world, metres)\n"
       "takes/<session>/<take>/objects.csv object poses per tracker frame (z-up world, metres)\n"
       "takes/<session>/<take>/qa/<stage>/ the processing stages' QA files (qa.json, qa.svg, report.json, ...)\n"
       "takes/<session>/<take>/take.json   frames, rate, QA figures, warnings, and the manifest key of every\n"
       "                                   processing node the take came from (closecap reproduce re-runs one)\n"
       "objects/<session>/<object>/mesh.ply the object's mesh (Poisson surface of its RGB-D scan)\n"
       "sessions/<session>/qa/<stage>/     session QA (field calibration, world alignment)\n\n"
       "Produced by closecap (Polhemus LIBERTY + Kinect capture of close hand-object interactions; method of\n"
       "Sandilands, Choi & Komura, \"Capturing Close Interactions with Objects Using a Magnetic Motion Capture\n"
       "System and a RGBD Sensor\", MIG 2012).\n";
  return r.str();
}

std::string RenderLicense(const json& release) {
  const std::string text = Str(release, "license_text");
  if (!text.empty()) return text.back() == '\n' ? text : text + "\n";
  const std::string id = Str(release, "license");
  std::string authors;
  for (const auto& a : release["authors"]) {
    std::string n = a.contains("name") ? Text(a["name"])
                                       : (a.contains("given_names") ? Text(a["given_names"]) + " " : "") +
                                             (a.contains("family_names") ? Text(a["family_names"]) : "");
    authors += (authors.empty() ? "" : ", ") + n;
  }
  std::string out = Str(release, "title") + "\nCopyright (c) " + authors + "\n\n";
  if (id == "CC-BY-4.0") {
    out += "This database is licensed under the Creative Commons Attribution 4.0 International License\n"
           "(CC BY 4.0). You may share and adapt it for any purpose, provided you give appropriate credit\n"
           "(see CITATION.cff), provide a link to the license, and indicate if changes were made.\n"
           "Full legal code: https://creativecommons.org/licenses/by/4.0/legalcode\n";
  } else {
    out += "This database is licensed under " + id + ": https://spdx.org/licenses/" + id + ".html\n";
  }
  out += "\nThe viewer's three.js (vendor/three/) is MIT licensed: vendor/three/LICENSE.\n";
  return out;
}

std::string RenderCitation(const json& release) {
  std::ostringstream c;
  c << "cff-version: 1.2.0\n"
    << "message: \"If you use this database, please cite it as below, and the method it was processed with (references).\"\n"
    << "type: dataset\n"
    << "title: " << YamlQuote(Str(release, "title")) << "\n"
    << "abstract: " << YamlQuote(Str(release, "description")) << "\n"
    << "authors:\n";
  for (const auto& a : release["authors"]) {
    bool first = true;
    auto field = [&](const char* key, const char* cff) {
      if (!a.contains(key)) return;
      c << (first ? "  - " : "    ") << cff << ": " << YamlQuote(Text(a[key])) << "\n";
      first = false;
    };
    field("name", "name");
    field("given_names", "given-names");
    field("family_names", "family-names");
    field("affiliation", "affiliation");
    field("orcid", "orcid");
  }
  for (const auto& [key, cff] : std::vector<std::pair<const char*, const char*>>{
           {"version", "version"}, {"doi", "doi"}, {"url", "url"}, {"date_released", "date-released"}})
    if (!Str(release, key).empty()) c << cff << ": " << YamlQuote(Str(release, key)) << "\n";
  c << "license: " << YamlQuote(Str(release, "license")) << "\n";
  if (!release["keywords"].empty()) {
    c << "keywords:\n";
    for (const auto& k : release["keywords"]) c << "  - " << YamlQuote(Text(k)) << "\n";
  }
  c << "references:\n"
    << "  - type: conference-paper\n"
    << "    title: \"Capturing Close Interactions with Objects Using a Magnetic Motion Capture System and a RGBD Sensor\"\n"
    << "    authors:\n"
    << "      - family-names: Sandilands\n"
    << "      - family-names: Choi\n"
    << "      - family-names: Komura\n"
    << "    year: 2012\n"
    << "    conference:\n"
    << "      name: \"Motion in Games (MIG 2012)\"\n";
  return c.str();
}

}  // namespace closecap::publish
