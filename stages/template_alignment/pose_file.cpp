// Options checking, method names and pose files (no PCL here).
#include <cmath>
#include <cstdio>
#include <sstream>

#include "stages/template_alignment/template_alignment.h"

namespace closecap {

const char* AlignmentMethodName(AlignmentMethod m) {
  switch (m) {
    case AlignmentMethod::kAuto: return "auto";
    case AlignmentMethod::kRansac: return "ransac";
    case AlignmentMethod::kSacIa: return "sac_ia";
    case AlignmentMethod::kPrerejective: return "prerejective";
    case AlignmentMethod::kIcp: return "icp";
  }
  return "?";
}

Result<AlignmentMethod> ParseAlignmentMethod(const std::string& name) {
  for (AlignmentMethod m : {AlignmentMethod::kAuto, AlignmentMethod::kRansac, AlignmentMethod::kSacIa,
                            AlignmentMethod::kPrerejective, AlignmentMethod::kIcp}) {
    if (name == AlignmentMethodName(m)) return m;
  }
  return InvalidArgument("unknown alignment method '" + name +
                         "' (expected auto, ransac, sac_ia, prerejective or icp)");
}

const char* AlignmentSourceName(AlignmentSource s) {
  switch (s) {
    case AlignmentSource::kNone: return "none";
    case AlignmentSource::kManual: return "manual";
    case AlignmentSource::kPriorIcp: return "prior_icp";
    case AlignmentSource::kSacIa: return "sac_ia";
    case AlignmentSource::kPrerejective: return "prerejective";
    case AlignmentSource::kRansac: return "ransac";
  }
  return "?";
}

TemplateAlignmentOptions ScaledToVoxel(const TemplateAlignmentOptions& options, double voxel) {
  TemplateAlignmentOptions o = options;
  const double k = voxel / options.voxel_size;
  o.voxel_size = voxel;
  o.normal_radius *= k;
  o.global_voxel_size *= k;
  o.global_normal_radius *= k;
  o.global_feature_radius *= k;
  o.sac_ia_min_sample_distance *= k;
  o.max_inlier_rmse *= k;
  o.inlier_distance *= k;
  o.prerejective_inlier_distance *= k;
  o.sac_ia_inlier_distance *= k;
  o.ransac_inlier_distance *= k;
  for (double& d : o.icp_max_correspondence_distances) d *= k;
  return o;
}

Status TemplateAlignmentOptions::Check() const {
  auto positive = [](double v, const char* name) -> Status {
    if (!(v > 0.0) || !std::isfinite(v)) {
      return InvalidArgument(std::string("template_alignment.") + name + " must be > 0 (got " +
                             std::to_string(v) + ")");
    }
    return Status::Ok();
  };
  CLOSECAP_RETURN_IF_ERROR(positive(voxel_size, "voxel_size"));
  CLOSECAP_RETURN_IF_ERROR(positive(normal_radius, "normal_radius"));
  CLOSECAP_RETURN_IF_ERROR(positive(global_voxel_size, "global_voxel_size"));
  CLOSECAP_RETURN_IF_ERROR(positive(global_normal_radius, "global_normal_radius"));
  CLOSECAP_RETURN_IF_ERROR(positive(global_feature_radius, "global_feature_radius"));
  CLOSECAP_RETURN_IF_ERROR(positive(inlier_distance, "inlier_distance"));
  CLOSECAP_RETURN_IF_ERROR(positive(max_inlier_rmse, "max_inlier_rmse"));
  CLOSECAP_RETURN_IF_ERROR(positive(sac_ia_min_sample_distance, "sac_ia_min_sample_distance"));
  CLOSECAP_RETURN_IF_ERROR(positive(sac_ia_inlier_distance, "sac_ia_inlier_distance"));
  CLOSECAP_RETURN_IF_ERROR(positive(prerejective_inlier_distance, "prerejective_inlier_distance"));
  CLOSECAP_RETURN_IF_ERROR(positive(prior_crop_margin, "prior_crop_margin"));
  if (!(occlusion_bin_rad >= 0.0) || !(occlusion_tolerance > 0.0)) {
    return InvalidArgument("template_alignment: occlusion_bin_rad must be >= 0 and occlusion_tolerance > 0");
  }
  if (!(max_incidence_deg > 0.0 && max_incidence_deg <= 90.0)) {
    return InvalidArgument("template_alignment.max_incidence_deg must be in (0, 90]");
  }
  if (!(planar_point_weight >= 0.0) || !(removed_point_radius >= 0.0)) {
    return InvalidArgument("template_alignment: planar_point_weight and removed_point_radius must be >= 0");
  }
  if (!(planar_search_deg >= 0.0) || !(planar_search_step_deg > 0.0) || !(planar_search_m >= 0.0)) {
    return InvalidArgument("template_alignment: planar_search_deg and planar_search_m must be >= 0, "
                           "planar_search_step_deg > 0");
  }
  if (!(twist_search_deg >= 0.0) || !(twist_search_step_deg > 0.0) || !(twist_score_distance > 0.0)) {
    return InvalidArgument("template_alignment: twist_search_deg must be >= 0, twist_search_step_deg and "
                           "twist_score_distance > 0");
  }
  if (normal_radius < voxel_size) {
    return InvalidArgument("template_alignment.normal_radius (" + std::to_string(normal_radius) +
                           ") must be >= voxel_size (" + std::to_string(voxel_size) + ")");
  }
  if (global_normal_radius < global_voxel_size) {
    return InvalidArgument("template_alignment.global_normal_radius must be >= global_voxel_size");
  }
  if (global_feature_radius <= global_normal_radius) {
    return InvalidArgument("template_alignment.global_feature_radius must be > global_normal_radius "
                           "(FPFH needs a wider neighbourhood than the normals)");
  }
  if (!(min_fitness >= 0.0 && min_fitness <= 1.0)) {
    return InvalidArgument("template_alignment.min_fitness must be in [0, 1]");
  }
  if (!(min_facing_fraction >= 0.0 && min_facing_fraction <= 1.0)) {
    return InvalidArgument("template_alignment.min_facing_fraction must be in [0, 1]");
  }
  CLOSECAP_RETURN_IF_ERROR(positive(ransac_inlier_distance, "ransac_inlier_distance"));
  CLOSECAP_RETURN_IF_ERROR(positive(boundary_radius_voxels, "boundary_radius_voxels"));
  CLOSECAP_RETURN_IF_ERROR(positive(max_plane_rmse_noise_ratio, "max_plane_rmse_noise_ratio"));
  if (ransac_max_iterations < 1 || ransac_hypotheses < 1) {
    return InvalidArgument("template_alignment.ransac_max_iterations and ransac_hypotheses must be >= 1");
  }
  if (!(ransac_confidence > 0.0 && ransac_confidence < 1.0)) {
    return InvalidArgument("template_alignment.ransac_confidence must be in (0, 1)");
  }
  if (!(ransac_edge_similarity >= 0.0 && ransac_edge_similarity < 1.0)) {
    return InvalidArgument("template_alignment.ransac_edge_similarity must be in [0, 1)");
  }
  if (!(ransac_normal_angle_deg > 0.0 && ransac_normal_angle_deg <= 180.0)) {
    return InvalidArgument("template_alignment.ransac_normal_angle_deg must be in (0, 180]");
  }
  if (!(ransac_ratio > 0.0 && ransac_ratio <= 1.0)) {
    return InvalidArgument("template_alignment.ransac_ratio must be in (0, 1]");
  }
  if (!(min_overlap_ratio >= 0.0 && min_overlap_ratio <= 1.0) || !(min_support >= 0.0 && min_support <= 1.0)) {
    return InvalidArgument("template_alignment.min_overlap_ratio and min_support must be in [0, 1]");
  }
  if (!(prerejective_inlier_fraction >= 0.0 && prerejective_inlier_fraction <= 1.0)) {
    return InvalidArgument("template_alignment.prerejective_inlier_fraction must be in [0, 1]");
  }
  if (!(prerejective_similarity >= 0.0 && prerejective_similarity < 1.0)) {
    return InvalidArgument("template_alignment.prerejective_similarity must be in [0, 1)");
  }
  if (sac_ia_max_iterations < 1 || prerejective_max_iterations < 1 ||
      sac_ia_iterations_per_round < 1 || prerejective_iterations_per_round < 1) {
    return InvalidArgument("template_alignment.*_max_iterations and *_iterations_per_round must be >= 1");
  }
  if (sac_ia_samples < 3 || prerejective_samples < 3) {
    return InvalidArgument("template_alignment.*_samples must be >= 3 (a rigid pose needs 3 points)");
  }
  if (sac_ia_correspondence_randomness < 1 || prerejective_correspondence_randomness < 1) {
    return InvalidArgument("template_alignment.*_correspondence_randomness must be >= 1");
  }
  if (icp_max_correspondence_distances.empty()) {
    return InvalidArgument("template_alignment.icp_max_correspondence_distances must not be empty");
  }
  for (size_t i = 0; i < icp_max_correspondence_distances.size(); ++i) {
    double d = icp_max_correspondence_distances[i];
    if (!(d > 0.0)) {
      return InvalidArgument("template_alignment.icp_max_correspondence_distances[" +
                             std::to_string(i) + "] must be > 0");
    }
    if (i > 0 && d > icp_max_correspondence_distances[i - 1]) {
      return InvalidArgument("template_alignment.icp_max_correspondence_distances must be "
                             "coarse to fine (non-increasing)");
    }
  }
  if (!(icp_median_rejection_factor >= 0.0)) {
    return InvalidArgument("template_alignment.icp_median_rejection_factor must be >= 0 (0 = off)");
  }
  if (icp_max_iterations_per_level < 1) {
    return InvalidArgument("template_alignment.icp_max_iterations_per_level must be >= 1");
  }
  return Status::Ok();
}

std::string FormatPoseFile(const AlignmentResult& result) {
  std::string out;
  char buf[64];
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      std::snprintf(buf, sizeof(buf), "%.17g", result.scene_from_template(r, c));
      out += buf;
      out += c < 3 ? " " : "\n";
    }
  }
  std::snprintf(buf, sizeof(buf), "fitness %.17g\n", result.fitness);
  out += buf;
  std::snprintf(buf, sizeof(buf), "inlier_rmse %.17g\n", result.inlier_rmse);
  out += buf;
  out += std::string("method ") + AlignmentSourceName(result.source) + "\n";
  out += std::string("confident ") + (result.confident ? "1" : "0") + "\n";
  return out;
}

Status WritePoseFile(const fs::path& path, const AlignmentResult& result) {
  return WriteFileAtomic(path, FormatPoseFile(result));
}

Result<Mat4> ReadPoseFile(const fs::path& path) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  std::istringstream in(text);
  Mat4 m;
  std::string line;
  for (int r = 0; r < 4; ++r) {
    if (!std::getline(in, line)) {
      return DataLoss(path.string() + ": line " + std::to_string(r + 1) +
                      ": expected 4 numbers of the 4x4 pose matrix, found end of file");
    }
    std::istringstream ls(line);
    for (int c = 0; c < 4; ++c) {
      if (!(ls >> m(r, c)) || !std::isfinite(m(r, c))) {
        return DataLoss(path.string() + ": line " + std::to_string(r + 1) +
                        ": expected 4 numbers of the 4x4 pose matrix (row-major)");
      }
    }
    std::string extra;
    if (ls >> extra) {
      return DataLoss(path.string() + ": line " + std::to_string(r + 1) +
                      ": more than 4 values ('" + extra + "')");
    }
  }
  if ((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9) {
    return DataLoss(path.string() + ": last row of the pose must be 0 0 0 1");
  }
  const Mat3 r = m.block<3, 3>(0, 0);
  const double ortho = (r.transpose() * r - Mat3::Identity()).cwiseAbs().maxCoeff();
  if (ortho > 1e-3 || r.determinant() < 0.0) {
    return DataLoss(path.string() + ": the 3x3 block is not a rotation (|R^T R - I| = " +
                    std::to_string(ortho) + ", det " + std::to_string(r.determinant()) + ")");
  }
  return m;
}

}  // namespace closecap
