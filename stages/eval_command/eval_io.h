// Readers shared by the eval figures (eval_report.cpp, eval_actor.cpp): the
// gt folder's JSON and CSV files and the stages' CSV outputs, with errors that
// name the file and line.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap::evalreport {

bool Exists(const std::filesystem::path& p);

Result<nlohmann::json> ReadJson(const std::filesystem::path& path);

// {"position_m": [...], "quaternion_wxyz": [...]} (gt convention); `where` names the file in errors.
Result<Rigid3> GtPose(const nlohmann::json& j, const std::string& where);

// A CSV with a header line and numeric cells; cells of `text_columns` are kept
// as words (their number is 0). Rows with another cell count than the header
// are an error; so is a header that lacks a `required` column.
struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  std::vector<std::vector<std::string>> words;  // the text columns' cells, per row, in column order
  int Col(const std::string& name) const;       // -1 if absent
};
Result<Table> ReadTable(const std::filesystem::path& path, const std::set<std::string>& text_columns = {},
                        const std::vector<std::string>& required = {});

// The same CSV as rows of column name -> number; every cell must be a finite number.
Result<std::vector<std::map<std::string, double>>> ReadNumericCsv(const std::filesystem::path& path,
                                                                  const std::vector<std::string>& required);

// Where the object stood during its scan (gt/recordings/<scan>/info.json): the
// frame the fused cloud, the mesh and template_alignment's poses are in.
Result<Rigid3> GtScanWorldFromObject(const std::filesystem::path& gt_dir, const std::string& object_id);

// gt/objects/<id>.ply, or the mesh scene.json names for the object, in the object's own frame.
std::filesystem::path GtObjectMeshPath(const std::filesystem::path& gt_dir, const nlohmann::json& scene,
                                       const std::string& object_id);

}  // namespace closecap::evalreport
