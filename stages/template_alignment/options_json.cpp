// TemplateAlignmentOptions <-> JSON (the Stage's DefaultOptions()/overrides).
#include <nlohmann/json.hpp>

#include "stages/template_alignment/template_alignment.h"

namespace closecap {

namespace {

// One table of fields keeps both directions and the key check in step.
template <typename Fn>
void ForEachField(TemplateAlignmentOptions& o, Fn&& fn) {
  fn("seed", o.seed);
  fn("voxel_size", o.voxel_size);
  fn("normal_radius", o.normal_radius);
  fn("reestimate_normals", o.reestimate_normals);
  fn("global_voxel_size", o.global_voxel_size);
  fn("global_normal_radius", o.global_normal_radius);
  fn("global_feature_radius", o.global_feature_radius);
  fn("fitness_facing_only", o.fitness_facing_only);
  fn("min_facing_fraction", o.min_facing_fraction);
  fn("inlier_distance", o.inlier_distance);
  fn("min_fitness", o.min_fitness);
  fn("max_inlier_rmse", o.max_inlier_rmse);
  fn("sac_ia_max_iterations", o.sac_ia_max_iterations);
  fn("sac_ia_iterations_per_round", o.sac_ia_iterations_per_round);
  fn("sac_ia_samples", o.sac_ia_samples);
  fn("sac_ia_min_sample_distance", o.sac_ia_min_sample_distance);
  fn("sac_ia_correspondence_randomness", o.sac_ia_correspondence_randomness);
  fn("sac_ia_inlier_distance", o.sac_ia_inlier_distance);
  fn("ransac_max_iterations", o.ransac_max_iterations);
  fn("ransac_confidence", o.ransac_confidence);
  fn("ransac_inlier_distance", o.ransac_inlier_distance);
  fn("ransac_edge_similarity", o.ransac_edge_similarity);
  fn("ransac_normal_angle_deg", o.ransac_normal_angle_deg);
  fn("ransac_mutual_filter", o.ransac_mutual_filter);
  fn("ransac_ratio", o.ransac_ratio);
  fn("ransac_hypotheses", o.ransac_hypotheses);
  fn("min_overlap_ratio", o.min_overlap_ratio);
  fn("min_support", o.min_support);
  fn("max_plane_rmse_noise_ratio", o.max_plane_rmse_noise_ratio);
  fn("boundary_radius_voxels", o.boundary_radius_voxels);
  fn("prerejective_max_iterations", o.prerejective_max_iterations);
  fn("prerejective_iterations_per_round", o.prerejective_iterations_per_round);
  fn("prerejective_samples", o.prerejective_samples);
  fn("prerejective_correspondence_randomness", o.prerejective_correspondence_randomness);
  fn("prerejective_similarity", o.prerejective_similarity);
  fn("prerejective_inlier_distance", o.prerejective_inlier_distance);
  fn("prerejective_inlier_fraction", o.prerejective_inlier_fraction);
  fn("icp_max_correspondence_distances", o.icp_max_correspondence_distances);
  fn("icp_max_iterations_per_level", o.icp_max_iterations_per_level);
  fn("icp_facing_only", o.icp_facing_only);
  fn("occlusion_bin_rad", o.occlusion_bin_rad);
  fn("occlusion_tolerance", o.occlusion_tolerance);
  fn("twist_search_deg", o.twist_search_deg);
  fn("twist_search_step_deg", o.twist_search_step_deg);
  fn("twist_score_distance", o.twist_score_distance);
  fn("icp_median_rejection_factor", o.icp_median_rejection_factor);
  fn("prior_crop_margin", o.prior_crop_margin);
  fn("planar_search_deg", o.planar_search_deg);
  fn("planar_search_step_deg", o.planar_search_step_deg);
  fn("planar_search_m", o.planar_search_m);
  fn("planar_point_weight", o.planar_point_weight);
  fn("removed_point_radius", o.removed_point_radius);
  fn("max_incidence_deg", o.max_incidence_deg);
}

}  // namespace

std::string TemplateAlignmentOptionsToJson(const TemplateAlignmentOptions& options) {
  TemplateAlignmentOptions o = options;
  nlohmann::json j = nlohmann::json::object();
  j["method"] = AlignmentMethodName(o.method);
  ForEachField(o, [&](const char* key, auto& value) { j[key] = value; });
  return j.dump();
}

Result<TemplateAlignmentOptions> TemplateAlignmentOptionsFromJson(const std::string& json_text) {
  nlohmann::json j = nlohmann::json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return InvalidArgument("template_alignment options: not a JSON object");
  TemplateAlignmentOptions o;
  size_t known = 0;
  if (j.contains("method")) {
    ++known;
    if (!j["method"].is_string()) return InvalidArgument("template_alignment.method: expected a string");
    CLOSECAP_ASSIGN_OR_RETURN(o.method, ParseAlignmentMethod(j["method"].get<std::string>()));
  }
  Status st;
  ForEachField(o, [&](const char* key, auto& value) {
    if (!st.ok() || !j.contains(key)) return;
    ++known;
    try {
      value = j[key].get<std::decay_t<decltype(value)>>();
    } catch (const std::exception& e) {
      st = InvalidArgument(std::string("template_alignment.") + key + ": wrong type (" + e.what() + ")");
    }
  });
  CLOSECAP_RETURN_IF_ERROR(st);
  if (known != j.size()) {
    TemplateAlignmentOptions probe;
    for (const auto& [key, value] : j.items()) {
      bool found = key == "method";
      ForEachField(probe, [&](const char* k, auto&) { found = found || key == k; });
      if (!found) return InvalidArgument("template_alignment: unknown option '" + key + "'");
    }
  }
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  return o;
}

}  // namespace closecap
