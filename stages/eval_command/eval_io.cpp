#include "stages/eval_command/eval_io.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>

#include "pipeline/fs.h"

namespace closecap::evalreport {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::stringstream ss(line);
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

void StripCr(std::string* line) {
  if (!line->empty() && line->back() == '\r') line->pop_back();
}

}  // namespace

bool Exists(const fs::path& p) {
  std::error_code ec;
  return fs::exists(p, ec);
}

Result<json> ReadJson(const fs::path& path) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return DataLoss(path.string() + ": not valid JSON");
  return j;
}

Result<Rigid3> GtPose(const json& j, const std::string& where) {
  try {
    auto p = j.at("position_m");
    auto q = j.at("quaternion_wxyz");
    return Rigid3(Quat(q.at(0).get<double>(), q.at(1).get<double>(), q.at(2).get<double>(), q.at(3).get<double>()),
                  Vec3(p.at(0).get<double>(), p.at(1).get<double>(), p.at(2).get<double>()));
  } catch (const std::exception& e) {
    return DataLoss(where + ": bad pose: " + e.what());
  }
}

int Table::Col(const std::string& name) const {
  for (size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<int>(i);
  return -1;
}

Result<Table> ReadTable(const fs::path& path, const std::set<std::string>& text_columns,
                        const std::vector<std::string>& required) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  std::stringstream ss(text);
  std::string line;
  Table t;
  if (!std::getline(ss, line)) return DataLoss(path.string() + ": empty file (expected a header)");
  StripCr(&line);
  t.header = Split(line);
  for (const auto& r : required)
    if (t.Col(r) < 0) return DataLoss(path.string() + ": header lacks column \"" + r + "\"");
  int line_no = 1;
  while (std::getline(ss, line)) {
    ++line_no;
    StripCr(&line);
    if (line.empty()) continue;
    const std::vector<std::string> cells = Split(line);
    if (cells.size() != t.header.size())
      return DataLoss(path.string() + ":" + std::to_string(line_no) + ": " + std::to_string(cells.size()) +
                      " cells, header has " + std::to_string(t.header.size()));
    std::vector<double> row;
    std::vector<std::string> words;
    for (size_t i = 0; i < cells.size(); ++i) {
      if (text_columns.count(t.header[i])) {
        words.push_back(cells[i]);
        row.push_back(0.0);
        continue;
      }
      char* end = nullptr;
      const double v = std::strtod(cells[i].c_str(), &end);
      if (end == cells[i].c_str() || *end != '\0')
        return DataLoss(path.string() + ":" + std::to_string(line_no) + ": column " + t.header[i] +
                        ": not a number: \"" + cells[i] + "\"");
      row.push_back(v);
    }
    t.rows.push_back(std::move(row));
    t.words.push_back(std::move(words));
  }
  return t;
}

Result<std::vector<std::map<std::string, double>>> ReadNumericCsv(const fs::path& path,
                                                                  const std::vector<std::string>& required) {
  CLOSECAP_ASSIGN_OR_RETURN(Table t, ReadTable(path, {}, required));
  std::vector<std::map<std::string, double>> rows;
  for (size_t r = 0; r < t.rows.size(); ++r) {
    std::map<std::string, double> row;
    for (size_t i = 0; i < t.header.size(); ++i) {
      if (!std::isfinite(t.rows[r][i]))
        return DataLoss(path.string() + ": data row " + std::to_string(r + 1) + ": column " + t.header[i] +
                        ": not a finite number");
      row[t.header[i]] = t.rows[r][i];
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

Result<Rigid3> GtScanWorldFromObject(const fs::path& gt_dir, const std::string& object_id) {
  std::error_code ec;
  std::vector<fs::path> dirs;
  for (const auto& d : fs::directory_iterator(gt_dir / "recordings", ec)) dirs.push_back(d.path());
  std::sort(dirs.begin(), dirs.end());  // directory order is not portable: take the first by name
  for (const auto& d : dirs) {
    if (!Exists(d / "info.json")) continue;
    CLOSECAP_ASSIGN_OR_RETURN(json info, ReadJson(d / "info.json"));
    if (info.value("kind", "") == "object_scan" && info.value("object", "") == object_id &&
        info.contains("world_from_object"))
      return GtPose(info["world_from_object"], (d / "info.json").string());
  }
  return NotFound(gt_dir.string() + ": no object_scan recording of object \"" + object_id +
                  "\" with world_from_object");
}

fs::path GtObjectMeshPath(const fs::path& gt_dir, const json& scene, const std::string& object_id) {
  std::string mesh_rel = "objects/" + object_id + ".ply";
  if (scene.contains("objects"))
    for (const auto& o : scene["objects"])
      if (o.value("id", "") == object_id) mesh_rel = o.value("mesh", mesh_rel);
  return gt_dir / mesh_rel;
}

}  // namespace closecap::evalreport
