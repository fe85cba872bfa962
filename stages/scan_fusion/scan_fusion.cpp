// PCL part of scan fusion (ICP, voxel grid, outlier removal, normals).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include <Eigen/Eigenvalues>

#include <pcl/features/normal_3d.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/search/kdtree.h>

#include "pipeline/log.h"
#include "stages/scan_fusion/scan_fusion.h"

namespace closecap {
namespace {

using PointT = pcl::PointXYZRGBNormal;
using Cloud = pcl::PointCloud<PointT>;

Cloud::Ptr ToPcl(const PointCloud& c) {
  Cloud::Ptr out(new Cloud);
  out->resize(c.size());
  for (size_t i = 0; i < c.size(); ++i) {
    PointT& p = (*out)[i];
    p.x = static_cast<float>(c.points[i].x());
    p.y = static_cast<float>(c.points[i].y());
    p.z = static_cast<float>(c.points[i].z());
    if (c.has_normals()) {
      p.normal_x = static_cast<float>(c.normals[i].x());
      p.normal_y = static_cast<float>(c.normals[i].y());
      p.normal_z = static_cast<float>(c.normals[i].z());
    }
    if (c.has_colors()) {
      p.r = c.colors[i][0];
      p.g = c.colors[i][1];
      p.b = c.colors[i][2];
    }
  }
  out->width = static_cast<uint32_t>(out->size());
  out->height = 1;
  return out;
}

PointCloud FromPcl(const Cloud& c) {
  PointCloud out;
  out.points.reserve(c.size());
  for (const auto& p : c) {
    out.points.emplace_back(p.x, p.y, p.z);
    Vec3 n(p.normal_x, p.normal_y, p.normal_z);
    out.normals.push_back(n.norm() > 1e-9 ? Vec3(n.normalized()) : Vec3(0, 0, 1));
    out.colors.push_back({p.r, p.g, p.b});
  }
  return out;
}

Cloud::Ptr Voxelize(const Cloud::Ptr& in, double leaf) {
  Cloud::Ptr out(new Cloud);
  pcl::VoxelGrid<PointT> vg;
  vg.setInputCloud(in);
  const float l = static_cast<float>(leaf);
  vg.setLeafSize(l, l, l);
  vg.filter(*out);
  for (auto& p : *out) {  // averaged normals are not unit any more
    Eigen::Vector3f n(p.normal_x, p.normal_y, p.normal_z);
    if (n.norm() > 1e-6) n.normalize();
    p.normal_x = n.x();
    p.normal_y = n.y();
    p.normal_z = n.z();
  }
  return out;
}

Cloud::Ptr Transformed(const Cloud& in, const Eigen::Matrix4f& t) {
  Cloud::Ptr out(new Cloud(in));
  const Eigen::Matrix3f r = t.block<3, 3>(0, 0);
  const Eigen::Vector3f tr = t.block<3, 1>(0, 3);
  for (auto& p : *out) {
    Eigen::Vector3f q = r * p.getVector3fMap() + tr;
    Eigen::Vector3f n = r * p.getNormalVector3fMap();
    p.x = q.x();
    p.y = q.y();
    p.z = q.z();
    p.normal_x = n.x();
    p.normal_y = n.y();
    p.normal_z = n.z();
  }
  return out;
}

// Median distance to `model` over pairs closer than `overlap`, and the overlapping fraction.
std::pair<double, double> Residual(const Cloud& src, const pcl::KdTreeFLANN<PointT>& model, double overlap) {
  std::vector<double> d;
  std::vector<int> idx(1);
  std::vector<float> d2(1);
  for (const auto& p : src) {
    if (model.nearestKSearch(p, 1, idx, d2) < 1) continue;
    double dist = std::sqrt(d2[0]);
    if (dist <= overlap) d.push_back(dist);
  }
  if (d.empty()) return {0.0, 0.0};
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return {d[d.size() / 2], static_cast<double>(d.size()) / src.size()};
}

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// RANSAC plane among points within the band around z = 0, then a least-squares refit.
bool FitFloor(const Cloud& cloud, const ScanFusionOptions& o, Eigen::Vector4d* plane) {
  std::vector<Vec3> cand;
  for (const auto& p : cloud)
    if (std::abs(p.z) < o.floor_search_band) cand.emplace_back(p.x, p.y, p.z);
  if (cand.size() < o.floor_min_inliers) return false;
  std::mt19937 rng(o.seed);
  std::uniform_int_distribution<size_t> pick(0, cand.size() - 1);
  const double cos_tilt = std::cos(o.floor_max_tilt_deg * M_PI / 180.0);
  const double thr = std::max(o.floor_distance, 0.005);
  size_t best_count = 0;
  Eigen::Vector4d best(0, 0, 1, 0);
  for (int it = 0; it < o.ransac_iterations; ++it) {
    const Vec3& a = cand[pick(rng)];
    const Vec3& b = cand[pick(rng)];
    const Vec3& c = cand[pick(rng)];
    Vec3 n = (b - a).cross(c - a);
    if (n.norm() < 1e-9) continue;
    n.normalize();
    if (n.z() < 0) n = -n;
    if (n.z() < cos_tilt) continue;
    double d = -n.dot(a);
    size_t count = 0;
    for (const auto& p : cand)
      if (std::abs(n.dot(p) + d) < thr) ++count;
    if (count > best_count) {
      best_count = count;
      best << n, d;
    }
  }
  if (best_count < o.floor_min_inliers) return false;
  // Least-squares refit on the inliers.
  Vec3 mean = Vec3::Zero();
  std::vector<Vec3> in;
  for (const auto& p : cand)
    if (std::abs(best.head<3>().dot(p) + best[3]) < thr) in.push_back(p);
  for (const auto& p : in) mean += p;
  mean /= static_cast<double>(in.size());
  Mat3 cov = Mat3::Zero();
  for (const auto& p : in) cov += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Mat3> es(cov);
  Vec3 n = es.eigenvectors().col(0);
  if (n.z() < 0) n = -n;
  if (n.z() < cos_tilt) return false;
  *plane << n, -n.dot(mean);
  return true;
}

}  // namespace

Result<PointCloud> FuseRgbdFrames(const std::vector<RgbdImage>& images, const std::vector<Rigid3>& poses,
                                  const CameraIntrinsics& intrinsics, const ScanFusionOptions& o,
                                  ScanFusionReport* report_out) {
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  CLOSECAP_RETURN_IF_ERROR(intrinsics.Check());
  if (images.empty()) return InvalidArgument("scan_fusion: no frames");
  if (images.size() != poses.size())
    return InvalidArgument("scan_fusion: " + std::to_string(images.size()) + " frames but " +
                           std::to_string(poses.size()) + " poses");
  const auto t_start = std::chrono::steady_clock::now();
  ScanFusionReport report;

  // 1. Back-project each frame in its camera frame; refine poses frame by frame.
  Cloud::Ptr model(new Cloud);
  std::vector<Cloud::Ptr> camera_clouds;
  std::vector<Rigid3> refined = poses;
  for (size_t i = 0; i < images.size(); ++i) {
    FrameFusionReport fr;
    fr.name = images[i].name;
    fr.world_from_camera_input = poses[i];
    Cloud::Ptr cam = ToPcl(BackProject(images[i], intrinsics, Rigid3(), o));
    fr.points = cam->size();
    if (cam->empty()) spdlog::warn("scan_fusion: frame {} has no valid depth", fr.name);
    camera_clouds.push_back(cam);
    Eigen::Matrix4f world_from_cam = poses[i].ToMatrix().cast<float>();
    Cloud::Ptr sampled = cam->empty() ? cam : Voxelize(Transformed(*cam, world_from_cam), o.icp_voxel);
    if (!model->empty() && !sampled->empty()) {
      pcl::KdTreeFLANN<PointT> tree;
      tree.setInputCloud(model);
      std::tie(fr.residual_before, fr.overlap_before) = Residual(*sampled, tree, o.residual_overlap_distance);
      fr.residual_after = fr.residual_before;
      fr.overlap_after = fr.overlap_before;
      if (o.refine_poses) {
        pcl::IterativeClosestPointWithNormals<PointT, PointT> icp;
        icp.setInputSource(sampled);
        icp.setInputTarget(model);
        icp.setMaxCorrespondenceDistance(o.icp_max_correspondence);
        icp.setMaximumIterations(o.icp_iterations);
        icp.setTransformationEpsilon(1e-9);
        icp.setEuclideanFitnessEpsilon(1e-12);
        Cloud aligned;
        icp.align(aligned);
        Eigen::Matrix4d delta = icp.getFinalTransformation().cast<double>();
        Rigid3 correction = Rigid3::FromMatrix(delta);
        fr.correction_translation = correction.translation.norm();
        fr.correction_rotation_deg = RotationErrorDeg(correction.rotation, Quat::Identity());
        if (!icp.hasConverged()) {
          fr.refine_note = "ICP did not converge";
        } else if (fr.correction_translation > o.icp_max_translation ||
                   fr.correction_rotation_deg > o.icp_max_rotation_deg) {
          fr.refine_note = "correction too large, measured pose kept";
        } else {
          Cloud::Ptr moved = Transformed(*sampled, delta.cast<float>());
          auto [res, ov] = Residual(*moved, tree, o.residual_overlap_distance);
          if (ov + 1e-9 < fr.overlap_before * 0.95 || res > fr.residual_before) {
            fr.refine_note = "correction did not improve the overlap, measured pose kept";
          } else {
            fr.refined = true;
            refined[i] = correction * poses[i];
            fr.residual_after = res;
            fr.overlap_after = ov;
            sampled = moved;
          }
        }
      }
    }
    fr.world_from_camera = refined[i];
    report.frames.push_back(fr);
    *model += *sampled;
    model = Voxelize(model, o.icp_voxel);
  }

  // 2. Merge all frames at full resolution with the refined poses.
  Cloud::Ptr merged(new Cloud);
  for (size_t i = 0; i < camera_clouds.size(); ++i)
    *merged += *Transformed(*camera_clouds[i], refined[i].ToMatrix().cast<float>());
  camera_clouds.clear();
  report.back_projected = merged->size();

  // 3. Floor.
  if (o.remove_floor) {
    Eigen::Vector4d plane;
    if (FitFloor(*merged, o, &plane)) {
      report.floor_found = true;
      report.floor_plane = plane;
      Cloud::Ptr kept(new Cloud);
      for (const auto& p : *merged)
        if (plane.head<3>().dot(Vec3(p.x, p.y, p.z)) + plane[3] >= o.floor_distance) kept->push_back(p);
      merged = kept;
    }
  }
  report.after_floor = merged->size();

  // 4. Crop.
  if (o.crop_enabled()) {
    Cloud::Ptr kept(new Cloud);
    for (const auto& p : *merged) {
      Vec3 q(p.x, p.y, p.z);
      if ((q.array() >= o.crop_min.array()).all() && (q.array() <= o.crop_max.array()).all()) kept->push_back(p);
    }
    merged = kept;
  }
  report.after_crop = merged->size();
  if (merged->size() < 10) return FailedPrecondition("scan_fusion: fewer than 10 points left after floor removal and crop");

  // 5. Outliers.
  if (o.remove_outliers) {
    Cloud::Ptr kept(new Cloud);
    pcl::StatisticalOutlierRemoval<PointT> sor;
    sor.setInputCloud(merged);
    sor.setMeanK(o.sor_neighbors);
    sor.setStddevMulThresh(o.sor_stddev);
    sor.filter(*kept);
    merged = kept;
  }
  report.after_outliers = merged->size();

  // 6. Voxel grid (centroids; colours and camera-facing normals averaged).
  if (o.voxel > 0) merged = Voxelize(merged, o.voxel);
  report.after_voxel = merged->size();

  // 7. Normals from the neighbourhood, oriented towards the nearest camera
  // (the frames of one scan all look at the surface from its visible side);
  // when the normal is nearly perpendicular to that direction the averaged
  // camera-facing normal of the voxel decides.
  if (merged->size() > static_cast<size_t>(o.normal_neighbors)) {
    pcl::NormalEstimation<PointT, pcl::Normal> ne;
    pcl::search::KdTree<PointT>::Ptr tree(new pcl::search::KdTree<PointT>);
    ne.setSearchMethod(tree);
    ne.setInputCloud(merged);
    ne.setKSearch(o.normal_neighbors);
    pcl::PointCloud<pcl::Normal> normals;
    ne.compute(normals);
    for (size_t i = 0; i < merged->size(); ++i) {
      PointT& p = (*merged)[i];
      Eigen::Vector3f n = normals[i].getNormalVector3fMap();
      if (!n.allFinite() || n.norm() < 1e-6) continue;  // keep the averaged one
      Vec3 q(p.x, p.y, p.z);
      const Rigid3* best = &refined[0];
      for (const auto& c : refined)
        if ((c.translation - q).squaredNorm() < (best->translation - q).squaredNorm()) best = &c;
      Eigen::Vector3f to_camera = (best->translation - q).normalized().cast<float>();
      float along = n.dot(to_camera);
      if (std::abs(along) < 0.1f) along = n.dot(p.getNormalVector3fMap());
      if (along < 0) n = -n;
      p.normal_x = n.x();
      p.normal_y = n.y();
      p.normal_z = n.z();
    }
  }
  report.seconds = Seconds(t_start);
  if (report_out) *report_out = report;
  return FromPcl(*merged);
}

}  // namespace closecap
