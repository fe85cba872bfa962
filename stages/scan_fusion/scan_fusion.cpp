// PCL part of scan fusion (ICP, voxel grid, outlier removal, normals).
#include <algorithm>
#include <array>
#include <numeric>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>

#include <Eigen/Eigenvalues>

#include <pcl/features/normal_3d.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/search/kdtree.h>

#include "pipeline/log.h"
#include "pipeline/polygon2d.h"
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

// The centroid (averaged normal, colour) of in[idx...].
PointT Centroid(const Cloud& in, const std::vector<size_t>& idx) {
  Eigen::Vector3d p = Eigen::Vector3d::Zero(), nn = Eigen::Vector3d::Zero(), c = Eigen::Vector3d::Zero();
  for (size_t i : idx) {
    const PointT& q = in[i];
    p += q.getVector3fMap().cast<double>();
    nn += q.getNormalVector3fMap().cast<double>();
    c += Eigen::Vector3d(q.r, q.g, q.b);
  }
  const double m = static_cast<double>(idx.size());
  PointT q;
  q.getVector3fMap() = (p / m).cast<float>();
  if (nn.norm() > 1e-9) nn.normalize();
  q.getNormalVector3fMap() = nn.cast<float>();
  q.curvature = 0;
  q.r = static_cast<uint8_t>(std::lround(c[0] / m));
  q.g = static_cast<uint8_t>(std::lround(c[1] / m));
  q.b = static_cast<uint8_t>(std::lround(c[2] / m));
  q.a = 255;
  return q;
}

// Voxel grid for thin walls (ScanFusionOptions::voxel_split_sides, thin_subdivisions): the points
// of a voxel are split by the side their camera-facing normal faces (the sign along the
// principal axis of the normals' scatter), each side giving its own centroid; a voxel holding
// both sides is a wall thinner than about a voxel, and there each side is averaged over
// sub-voxels of leaf / thin_subdivisions instead. Output: sorted voxel keys; within a voxel, sub-
// voxel keys, then the side along +axis first.
Cloud::Ptr VoxelizeSides(const Cloud& in, double leaf, int thin_subdivisions) {
  const size_t n = in.size();
  auto key_of = [&](size_t i, double l) {
    std::array<int64_t, 3> k;
    for (int a = 0; a < 3; ++a) k[a] = static_cast<int64_t>(std::floor(in[i].data[a] / l));
    return k;
  };
  std::vector<std::array<int64_t, 3>> keys(n);
  for (size_t i = 0; i < n; ++i) keys[i] = key_of(i, leaf);
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return keys[a] < keys[b]; });
  const double fine = leaf / thin_subdivisions;
  Cloud::Ptr out(new Cloud);
  std::vector<size_t> side[2];
  for (size_t i = 0; i < n;) {
    size_t j = i;
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    for (; j < n && keys[order[j]] == keys[order[i]]; ++j) {
      const Eigen::Vector3d nn = in[order[j]].getNormalVector3fMap().cast<double>();
      scatter += nn * nn.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(scatter);
    Eigen::Vector3d axis = es.eigenvectors().col(2);
    // A deterministic sign for the axis (its largest component positive).
    int big = 0;
    for (int k = 1; k < 3; ++k)
      if (std::abs(axis[k]) > std::abs(axis[big])) big = k;
    if (axis[big] < 0) axis = -axis;
    auto side_of = [&](size_t idx) { return in[idx].getNormalVector3fMap().cast<double>().dot(axis) < 0 ? 1 : 0; };
    side[0].clear();
    side[1].clear();
    for (size_t k = i; k < j; ++k) side[side_of(order[k])].push_back(order[k]);
    if (thin_subdivisions > 1 && !side[0].empty() && !side[1].empty()) {
      // Both sides: sub-voxels (their keys nest in this voxel's), each split by side.
      std::vector<std::pair<std::array<int64_t, 4>, size_t>> sub;
      for (size_t k = i; k < j; ++k) {
        auto f = key_of(order[k], fine);
        sub.push_back({{f[0], f[1], f[2], side_of(order[k])}, order[k]});
      }
      std::stable_sort(sub.begin(), sub.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
      std::vector<size_t> group;
      for (size_t a = 0; a < sub.size();) {
        size_t b = a;
        group.clear();
        for (; b < sub.size() && sub[b].first == sub[a].first; ++b) group.push_back(sub[b].second);
        out->push_back(Centroid(in, group));
        a = b;
      }
    } else {
      for (const auto& s : side)
        if (!s.empty()) out->push_back(Centroid(in, s));
    }
    i = j;
  }
  out->width = static_cast<uint32_t>(out->size());
  out->height = 1;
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
  // Least-squares refits on the inliers, repeated so the result no longer depends on which
  // RANSAC sample won (the seed): the object's segmentation measures heights from this plane.
  for (int refit = 0; refit < 3; ++refit) {
    Vec3 mean = Vec3::Zero();
    std::vector<Vec3> in;
    for (const auto& p : cand)
      if (std::abs(best.head<3>().dot(p) + best[3]) < thr) in.push_back(p);
    if (in.size() < o.floor_min_inliers) return false;
    for (const auto& p : in) mean += p;
    mean /= static_cast<double>(in.size());
    Mat3 cov = Mat3::Zero();
    for (const auto& p : in) cov += (p - mean) * (p - mean).transpose();
    Eigen::SelfAdjointEigenSolver<Mat3> es(cov);
    Vec3 n = es.eigenvectors().col(0);
    if (n.z() < 0) n = -n;
    if (n.z() < cos_tilt) return false;
    best << n, -n.dot(mean);
  }
  *plane = best;
  return true;
}

// Object segmentation (ScanFusionOptions::segment_object). Returns false (cloud untouched) when
// no cluster qualifies.
bool SegmentObject(const ScanFusionOptions& o, const Eigen::Vector4d& plane, Cloud::Ptr* cloud,
                   ScanFusionReport* report) {
  const Vec3 n = plane.head<3>();
  auto height = [&](const PointT& p) { return n.dot(Vec3(p.x, p.y, p.z)) + plane[3]; };
  Cloud::Ptr high(new Cloud);
  for (const auto& p : **cloud)
    if (height(p) > o.object_min_height) high->push_back(p);
  if (high->size() < o.object_min_points) return false;
  pcl::search::KdTree<PointT>::Ptr tree(new pcl::search::KdTree<PointT>);
  tree->setInputCloud(high);
  std::vector<pcl::PointIndices> clusters;
  pcl::EuclideanClusterExtraction<PointT> ec;
  ec.setClusterTolerance(o.object_cluster_tolerance);
  ec.setMinClusterSize(static_cast<int>(o.object_min_points));
  ec.setMaxClusterSize(std::numeric_limits<int>::max());
  ec.setSearchMethod(tree);
  ec.setInputCloud(high);
  ec.extract(clusters);
  report->object_clusters = clusters.size();
  if (clusters.empty()) return false;
  // The cluster nearest the scan's centre (distance of its nearest point, in the floor plane).
  size_t best = 0;
  double best_d = 1e30;
  for (size_t c = 0; c < clusters.size(); ++c) {
    double d = 1e30;
    for (int i : clusters[c].indices) {
      const PointT& p = (*high)[i];
      d = std::min(d, (Eigen::Vector2d(p.x, p.y) - o.object_centre_xy).norm());
    }
    if (d < best_d - 1e-12) {
      best_d = d;
      best = c;
    }
  }
  std::vector<Eigen::Vector2d> xy;
  for (int i : clusters[best].indices) xy.emplace_back((*high)[i].x, (*high)[i].y);
  std::vector<Eigen::Vector2d> hull = ConvexHull2d(xy);
  if (hull.size() < 3) return false;
  // Floor: low points facing up, grown from those outside the footprint.
  const float cos_up = static_cast<float>(std::cos(30.0 * M_PI / 180.0));
  const Eigen::Vector3f up = n.cast<float>();
  Cloud::Ptr flat(new Cloud);
  std::vector<size_t> flat_of;  // index in *cloud
  std::vector<char> is_floor((*cloud)->size(), 0);
  for (size_t i = 0; i < (*cloud)->size(); ++i) {
    const PointT& p = (**cloud)[i];
    if (height(p) <= o.object_min_height && p.getNormalVector3fMap().dot(up) > cos_up) {
      flat->push_back(p);
      flat_of.push_back(i);
    }
  }
  if (!flat->empty()) {
    pcl::KdTreeFLANN<PointT> ft;
    ft.setInputCloud(flat);
    std::vector<char> seen(flat->size(), 0);
    std::vector<int> queue, idx;
    std::vector<float> d2;
    for (size_t k = 0; k < flat->size(); ++k)
      if (OutsideConvex2d(hull, Eigen::Vector2d((*flat)[k].x, (*flat)[k].y)) > o.object_footprint_margin) {
        seen[k] = 1;
        queue.push_back(static_cast<int>(k));
      }
    while (!queue.empty()) {
      int k = queue.back();
      queue.pop_back();
      is_floor[flat_of[k]] = 1;
      ft.radiusSearch((*flat)[k], o.object_floor_link, idx, d2);
      for (int j : idx)
        if (!seen[j]) {
          seen[j] = 1;
          queue.push_back(j);
        }
    }
  }
  // Keep the chosen cluster, and the low points inside its footprint that are not floor.
  std::vector<char> keep_high(high->size(), 0);
  for (int i : clusters[best].indices) keep_high[i] = 1;
  Cloud::Ptr kept(new Cloud);
  size_t hi = 0;
  for (size_t i = 0; i < (*cloud)->size(); ++i) {
    const PointT& p = (**cloud)[i];
    if (height(p) > o.object_min_height) {
      if (keep_high[hi++]) kept->push_back(p);
    } else if (!is_floor[i] && OutsideConvex2d(hull, Eigen::Vector2d(p.x, p.y)) <= o.object_footprint_margin) {
      kept->push_back(p);
    }
  }
  report->footprint = hull;
  *cloud = kept;
  return true;
}

}  // namespace

PointCloud VoxelGridSides(const PointCloud& cloud, double voxel, int thin_subdivisions) {
  if (cloud.size() == 0 || !cloud.has_normals() || !(voxel > 0)) return cloud;
  PointCloud out = FromPcl(*VoxelizeSides(*ToPcl(cloud), voxel, std::max(1, thin_subdivisions)));
  if (!cloud.has_colors()) out.colors.clear();
  return out;
}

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
    if (o.crop_enabled()) {
      // Keep what can end up in the workspace box after a small ICP correction.
      const Vec3 lo = o.crop_min - Vec3::Constant(o.crop_frame_margin);
      const Vec3 hi = o.crop_max + Vec3::Constant(o.crop_frame_margin);
      const Mat3 rot = poses[i].rotation.toRotationMatrix();
      Cloud::Ptr kept(new Cloud);
      kept->reserve(cam->size());
      for (const auto& p : *cam) {
        Vec3 q = rot * Vec3(p.x, p.y, p.z) + poses[i].translation;
        if ((q.array() >= lo.array()).all() && (q.array() <= hi.array()).all()) kept->push_back(p);
      }
      cam = kept;
    }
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
  if (o.voxel > 0) merged = o.voxel_split_sides ? VoxelizeSides(*merged, o.voxel, o.thin_subdivisions) : Voxelize(merged, o.voxel);
  report.after_voxel = merged->size();

  // 7. The object alone (before the normals, so the floor does not bend them at its base).
  if (o.segment_object && report.floor_found)
    report.object_found = SegmentObject(o, report.floor_plane, &merged, &report);
  report.after_segmentation = merged->size();
  if (merged->size() < 10) return FailedPrecondition("scan_fusion: fewer than 10 points left after segmentation");

  // 8. Normals from the neighbourhood, oriented like the voxel's averaged camera-facing normal
  // (each point was seen from the side its normal faces: right also for the inside of a cup,
  // which the camera across the opening sees while the nearest camera sees the outside);
  // when the two are nearly perpendicular the direction to the nearest camera decides.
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
      float along = n.dot(p.getNormalVector3fMap());
      if (std::abs(along) < 0.3f) {
        Vec3 q(p.x, p.y, p.z);
        const Rigid3* best = &refined[0];
        for (const auto& c : refined)
          if ((c.translation - q).squaredNorm() < (best->translation - q).squaredNorm()) best = &c;
        along = n.dot((best->translation - q).normalized().cast<float>());
      }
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
