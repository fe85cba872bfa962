// Template alignment with PCL: preprocessing, SAC-IA / SampleConsensusPrerejective
// global search, point-to-plane ICP refinement and scoring. See the header for
// the method order and the determinism contract.
#include <pcl/features/fpfh_omp.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/ia_ransac.h>
#include <pcl/registration/correspondence_rejection_median_distance.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/sample_consensus_prerejective.h>
#include <pcl/search/kdtree.h>

#include <Eigen/Eigenvalues>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <limits>
#include <memory>
#include <numeric>
#include <unordered_map>

#include "stages/template_alignment/global_registration.h"
#include "stages/template_alignment/template_alignment.h"

namespace closecap {

namespace {

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

using PointT = pcl::PointNormal;
using FeatureT = pcl::FPFHSignature33;
using Cloud = pcl::PointCloud<PointT>;

// A cloud ready for matching: voxel centroids with unit normals, plus FPFH when computed.
struct Prepared {
  Cloud::Ptr points{new Cloud};
  pcl::PointCloud<FeatureT>::Ptr features;  // same size as `points` once computed
};

std::string Fmt(const char* fmt, double a, double b) {
  char buf[160];
  std::snprintf(buf, sizeof(buf), fmt, a, b);
  return buf;
}

// Deterministic voxel grid: points sorted by voxel index, one centroid per voxel
// (normals averaged and renormalised when the input has them).
std::vector<CloudPoint> VoxelDownsample(const std::vector<const CloudPoint*>& pts, double voxel,
                                        bool with_normals) {
  struct Keyed {
    std::array<int64_t, 3> key;
    uint32_t index;
  };
  std::vector<Keyed> keyed(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    const Eigen::Vector3f& p = pts[i]->position;
    keyed[i].key = {static_cast<int64_t>(std::floor(p.x() / voxel)),
                    static_cast<int64_t>(std::floor(p.y() / voxel)),
                    static_cast<int64_t>(std::floor(p.z() / voxel))};
    keyed[i].index = static_cast<uint32_t>(i);
  }
  std::sort(keyed.begin(), keyed.end(), [](const Keyed& a, const Keyed& b) {
    return a.key != b.key ? a.key < b.key : a.index < b.index;
  });
  std::vector<CloudPoint> out;
  for (size_t i = 0; i < keyed.size();) {
    size_t j = i;
    Eigen::Vector3d pos = Eigen::Vector3d::Zero(), nrm = Eigen::Vector3d::Zero();
    Eigen::Vector3d col = Eigen::Vector3d::Zero();
    while (j < keyed.size() && keyed[j].key == keyed[i].key) {
      const CloudPoint& p = *pts[keyed[j].index];
      pos += p.position.cast<double>();
      nrm += p.normal.cast<double>();
      col += p.colour.cast<double>();
      ++j;
    }
    const double n = static_cast<double>(j - i);
    CloudPoint c;
    c.position = (pos / n).cast<float>();
    c.colour = (col / n).cast<float>();
    if (with_normals && nrm.norm() > 1e-6) c.normal = nrm.normalized().cast<float>();
    out.push_back(c);
    i = j;
  }
  return out;
}

// Downsamples `subset` of `cloud` and gives every centroid a unit normal: the
// input's own (averaged) normals, or PCA over the full-resolution neighbours
// within normal_radius, oriented towards the cloud's viewpoint. Points without
// a usable normal are dropped.
struct Resolution {
  double voxel;
  double normal_radius;
};

Result<Prepared> Prepare(const PointCloudData& cloud, const std::vector<const CloudPoint*>& subset,
                         const Resolution& res, const TemplateAlignmentOptions& o, const char* what) {
  const bool use_given = cloud.has_normals && !o.reestimate_normals;
  std::vector<CloudPoint> down = VoxelDownsample(subset, res.voxel, use_given);
  Prepared prep;
  if (use_given) {
    for (const CloudPoint& c : down) {
      if (c.normal.squaredNorm() < 0.5f) continue;
      PointT p;
      p.getVector3fMap() = c.position;
      p.getNormalVector3fMap() = c.normal;
      p.curvature = 0.f;
      prep.points->push_back(p);
    }
  } else {
    pcl::PointCloud<pcl::PointXYZ>::Ptr surface(new pcl::PointCloud<pcl::PointXYZ>);
    pcl::PointCloud<pcl::PointXYZ>::Ptr centres(new pcl::PointCloud<pcl::PointXYZ>);
    surface->reserve(subset.size());
    for (const CloudPoint* p : subset) {
      surface->push_back(pcl::PointXYZ(p->position.x(), p->position.y(), p->position.z()));
    }
    for (const CloudPoint& c : down) {
      centres->push_back(pcl::PointXYZ(c.position.x(), c.position.y(), c.position.z()));
    }
    // OpenMP: every point's normal is computed on its own from the same neighbours, so the result
    // does not depend on the thread count.
    pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne(0);
    ne.setInputCloud(centres);
    ne.setSearchSurface(surface);
    ne.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
    ne.setRadiusSearch(res.normal_radius);
    ne.setViewPoint(static_cast<float>(cloud.viewpoint.x()), static_cast<float>(cloud.viewpoint.y()),
                    static_cast<float>(cloud.viewpoint.z()));
    pcl::PointCloud<pcl::Normal> normals;
    ne.compute(normals);
    for (size_t i = 0; i < centres->size(); ++i) {
      const pcl::Normal& n = normals[i];
      if (!std::isfinite(n.normal_x) || !std::isfinite(n.normal_y) || !std::isfinite(n.normal_z)) {
        continue;
      }
      PointT p;
      p.getVector3fMap() = down[i].position;
      p.getNormalVector3fMap() = Eigen::Vector3f(n.normal_x, n.normal_y, n.normal_z).normalized();
      p.curvature = n.curvature;
      prep.points->push_back(p);
    }
  }
  if (prep.points->size() < 10) {
    return FailedPrecondition(std::string(what) + ": only " + std::to_string(prep.points->size()) +
                              " points with normals after downsampling at " +
                              std::to_string(res.voxel) + " m (need >= 10)");
  }
  return prep;
}

// Computes FPFH on the prepared points and drops points whose feature is not finite.
Status ComputeFeatures(Prepared* prep, const TemplateAlignmentOptions& o, const char* what) {
  if (prep->features) return Status::Ok();
  // OpenMP, as the normals: each signature depends only on the point's neighbourhood.
  pcl::FPFHEstimationOMP<PointT, PointT, FeatureT> fe(0);
  fe.setInputCloud(prep->points);
  fe.setInputNormals(prep->points);
  fe.setSearchMethod(pcl::search::KdTree<PointT>::Ptr(new pcl::search::KdTree<PointT>));
  fe.setRadiusSearch(o.global_feature_radius);
  pcl::PointCloud<FeatureT> features;
  fe.compute(features);
  Cloud::Ptr kept(new Cloud);
  pcl::PointCloud<FeatureT>::Ptr kept_features(new pcl::PointCloud<FeatureT>);
  for (size_t i = 0; i < features.size(); ++i) {
    const float* h = features[i].histogram;
    if (!std::all_of(h, h + FeatureT::descriptorSize(), [](float v) { return std::isfinite(v); })) {
      continue;
    }
    kept->push_back((*prep->points)[i]);
    kept_features->push_back(features[i]);
  }
  if (kept->size() < 10) {
    return FailedPrecondition(std::string(what) + ": only " + std::to_string(kept->size()) +
                              " points with finite FPFH features");
  }
  prep->points = kept;
  prep->features = kept_features;
  return Status::Ok();
}

// The fine prepared points grouped by a coarser voxel grid: centroids with averaged (renormalised)
// normals, the same orientation as the fine ones.
Result<Prepared> Coarsen(const Prepared& fine, double voxel, const char* what) {
  std::vector<CloudPoint> cps(fine.points->size());
  std::vector<const CloudPoint*> ptrs(cps.size());
  for (size_t i = 0; i < cps.size(); ++i) {
    cps[i].position = (*fine.points)[i].getVector3fMap();
    cps[i].normal = (*fine.points)[i].getNormalVector3fMap();
    ptrs[i] = &cps[i];
  }
  Prepared out;
  for (const CloudPoint& c : VoxelDownsample(ptrs, voxel, true)) {
    if (c.normal.squaredNorm() < 0.5f) continue;
    PointT p;
    p.getVector3fMap() = c.position;
    p.getNormalVector3fMap() = c.normal;
    p.curvature = 0.f;
    out.points->push_back(p);
  }
  if (out.points->size() < 10)
    return FailedPrecondition(std::string(what) + ": only " + std::to_string(out.points->size()) +
                              " points with normals at " + std::to_string(voxel) + " m (need >= 10)");
  return out;
}

// A posed template normal n at q faces the sensor at eye when the incidence angle is below the
// options' max_incidence_deg (90: any front-facing point): a depth sensor loses grazing surfaces
// (Kinect v1: beyond ~80 deg), and template points there would pair with what it did see.
template <typename V>
bool Facing(const V& n, const V& q, const V& eye, double cos_min) {
  const V v = eye - q;
  const double d = static_cast<double>(n.dot(v));
  return d > 0 && d > cos_min * static_cast<double>(n.norm() * v.norm());
}
double CosMin(const TemplateAlignmentOptions& o) { return std::cos(o.max_incidence_deg * M_PI / 180.0); }

// Nearest scene range per viewing direction seen from the scene's viewpoint
// (gnomonic projection onto the plane across the mean viewing direction, bins
// of `bin` rad): a template point far behind the scene in its direction is hidden.
class OcclusionMap {
 public:
  OcclusionMap(const PointCloudData& scene, double bin, double tolerance,
               const std::vector<Eigen::Vector3f>& removed = {}, double removed_radius = 0)
      : eye_(scene.viewpoint.cast<float>()), bin_(static_cast<float>(bin)), tol_(static_cast<float>(tolerance)) {
    if (!removed.empty() && removed_radius > 0) {
      removed_.reset(new pcl::PointCloud<pcl::PointXYZ>);
      for (const auto& r : removed) removed_->push_back(pcl::PointXYZ(r.x(), r.y(), r.z()));
      removed_tree_.setInputCloud(removed_);
      removed_r2_ = static_cast<float>(removed_radius * removed_radius);
    }
    if (bin <= 0 || scene.points.empty()) return;
    Eigen::Vector3f f = Eigen::Vector3f::Zero();
    for (const CloudPoint& p : scene.points) f += (p.position - eye_).normalized();
    if (f.norm() < 1e-6f) return;
    f_ = f.normalized();
    e1_ = f_.unitOrthogonal();
    e2_ = f_.cross(e1_);
    for (const CloudPoint& p : scene.points) {
      int64_t key;
      float range;
      if (!Key(p.position, &key, &range)) continue;
      auto [it, inserted] = nearest_.emplace(key, range);
      if (!inserted) it->second = std::min(it->second, range);
    }
    enabled_ = true;
  }
  bool Hidden(const Eigen::Vector3f& q) const {
    if (removed_) {
      // Where the scene lost points (a hand removed), the template cannot be matched.
      std::vector<int> idx(1);
      std::vector<float> d2(1);
      if (removed_tree_.nearestKSearch(pcl::PointXYZ(q.x(), q.y(), q.z()), 1, idx, d2) == 1 && d2[0] <= removed_r2_)
        return true;
    }
    if (!enabled_) return false;
    int64_t key;
    float range;
    if (!Key(q, &key, &range)) return false;
    auto it = nearest_.find(key);
    return it != nearest_.end() && it->second < range - tol_;
  }

 private:
  bool Key(const Eigen::Vector3f& p, int64_t* key, float* range) const {
    const Eigen::Vector3f d = p - eye_;
    *range = d.norm();
    const float z = d.dot(f_);
    if (!(z > 0.1f * *range)) return false;
    const int64_t u = static_cast<int64_t>(std::floor(d.dot(e1_) / z / bin_));
    const int64_t v = static_cast<int64_t>(std::floor(d.dot(e2_) / z / bin_));
    *key = ((u & 0xFFFFFFF) << 28) | (v & 0xFFFFFFF);
    return true;
  }
  Eigen::Vector3f eye_, f_ = Eigen::Vector3f::UnitZ(), e1_ = Eigen::Vector3f::UnitX(), e2_ = Eigen::Vector3f::UnitY();
  float bin_, tol_;
  bool enabled_ = false;
  std::unordered_map<int64_t, float> nearest_;
  pcl::PointCloud<pcl::PointXYZ>::Ptr removed_;
  pcl::KdTreeFLANN<pcl::PointXYZ> removed_tree_;
  float removed_r2_ = 0.f;
};

struct Score {
  double fitness = 0.0;
  double rmse = 0.0;
  double facing = 0.0;  // fraction of template points that face the scene's sensor
  // Overlap evidence (header, "Confidence"), computed only when the overlap route is on (no
  // visibility test): inliers / (inliers + off-surface points), the inliers' RMS distance along the
  // template's normals, and the scene's noise (SceneIndex). The support is the fitness.
  bool evidence = false;
  double overlap_ratio = 0.0;
  double plane_rmse = 0.0;
  double noise = 0.0;
};

// Scene points on the boundary of what the sensor saw (the edge of a partial scan, a depth
// discontinuity, the rim of a hole): a template point whose nearest scene surface is such a point
// lies beyond the data, neither confirmed nor contradicted. Computed on voxel centroids of the
// scene (one per voxel_size cell): PCA normal over the centroids within `radius`, boundary when
// those neighbours, projected onto the tangent plane, leave an angular gap > 90 deg (PCL's
// BoundaryEstimation criterion), or when there are fewer than 3 of them.
class BoundaryIndex {
 public:
  BoundaryIndex(const pcl::PointCloud<pcl::PointXYZ>& points, double voxel, double radius) {
    std::vector<CloudPoint> cps(points.size());
    std::vector<const CloudPoint*> ptrs(points.size());
    for (size_t i = 0; i < points.size(); ++i) {
      cps[i].position = points[i].getVector3fMap();
      ptrs[i] = &cps[i];
    }
    const std::vector<CloudPoint> down = VoxelDownsample(ptrs, voxel, false);
    centres_.reset(new pcl::PointCloud<pcl::PointXYZ>);
    for (const CloudPoint& c : down) centres_->push_back(pcl::PointXYZ(c.position.x(), c.position.y(), c.position.z()));
    boundary_.assign(centres_->size(), 1);
    if (centres_->empty()) return;
    tree_.setInputCloud(centres_);
    std::vector<int> idx;
    std::vector<float> d2;
    std::vector<double> angles;
    for (size_t i = 0; i < centres_->size(); ++i) {
      const Eigen::Vector3f p = (*centres_)[i].getVector3fMap();
      if (tree_.radiusSearch((*centres_)[i], radius, idx, d2) < 4) continue;  // itself + >= 3
      Eigen::Vector3f mean = Eigen::Vector3f::Zero();
      for (int j : idx) mean += (*centres_)[j].getVector3fMap();
      mean /= static_cast<float>(idx.size());
      Eigen::Matrix3f cov = Eigen::Matrix3f::Zero();
      for (int j : idx) {
        const Eigen::Vector3f d = (*centres_)[j].getVector3fMap() - mean;
        cov += d * d.transpose();
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3f> es(cov);
      const Eigen::Vector3f u = es.eigenvectors().col(2), v = es.eigenvectors().col(1);
      angles.clear();
      for (int j : idx) {
        const Eigen::Vector3f d = (*centres_)[j].getVector3fMap() - p;
        if (d.squaredNorm() < 1e-12f) continue;
        angles.push_back(std::atan2(static_cast<double>(d.dot(v)), static_cast<double>(d.dot(u))));
      }
      if (angles.size() < 3) continue;
      std::sort(angles.begin(), angles.end());
      double gap = angles.front() + 2 * M_PI - angles.back();
      for (size_t k = 1; k < angles.size(); ++k) gap = std::max(gap, angles[k] - angles[k - 1]);
      boundary_[i] = gap > M_PI / 2 ? 1 : 0;
    }
  }
  // Whether the scene centroid nearest to q is a boundary point (true when there is none).
  bool NearestIsBoundary(const Eigen::Vector3f& q) const {
    if (centres_->empty()) return true;
    std::vector<int> idx(1);
    std::vector<float> d2(1);
    if (tree_.nearestKSearch(pcl::PointXYZ(q.x(), q.y(), q.z()), 1, idx, d2) != 1) return true;
    return boundary_[idx[0]] != 0;
  }

 private:
  pcl::PointCloud<pcl::PointXYZ>::Ptr centres_;
  pcl::KdTreeFLANN<pcl::PointXYZ> tree_;
  std::vector<uint8_t> boundary_;
};

// The scene's full-resolution points in one k-d tree and its boundary (built once per alignment:
// every pose scored against the same scene reuses them).
class SceneIndex {
 public:
  SceneIndex(const PointCloudData& scene, const TemplateAlignmentOptions& o) : points_(new pcl::PointCloud<pcl::PointXYZ>) {
    points_->reserve(scene.points.size());
    for (const CloudPoint& p : scene.points) points_->push_back(pcl::PointXYZ(p.position.x(), p.position.y(), p.position.z()));
    tree_.setInputCloud(points_);
    // The boundary and the noise serve only the overlap evidence, which is off when a visibility test
    // says what the scene must show (Accept).
    if (o.fitness_facing_only) return;
    boundary_ = std::make_unique<BoundaryIndex>(*points_, o.voxel_size, o.boundary_radius_voxels * o.voxel_size);
    // The scene's noise: the median RMS distance of the points within normal_radius of a point to
    // their best-fit plane (sqrt of the least covariance eigenvalue), over up to 500 evenly spread
    // points (the median of 500 is within ~5 %). Range noise dominates it (curvature adds ~r^2 / 8R: 0.3 mm at r = 10 mm, R = 4 cm).
    std::vector<double> sig;
    const size_t step = std::max<size_t>(1, points_->size() / 500);
    std::vector<int> idx;
    std::vector<float> d2;
    for (size_t i = 0; i < points_->size(); i += step) {
      if (tree_.radiusSearch((*points_)[i], o.normal_radius, idx, d2) < 6) continue;
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (int j : idx) mean += (*points_)[j].getVector3fMap().cast<double>();
      mean /= static_cast<double>(idx.size());
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (int j : idx) {
        const Eigen::Vector3d d = (*points_)[j].getVector3fMap().cast<double>() - mean;
        cov += d * d.transpose();
      }
      cov /= static_cast<double>(idx.size());
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov, Eigen::EigenvaluesOnly);
      sig.push_back(std::sqrt(std::max(0.0, es.eigenvalues()(0))));
    }
    if (!sig.empty()) {
      std::nth_element(sig.begin(), sig.begin() + sig.size() / 2, sig.end());
      noise_ = sig[sig.size() / 2];
    }
  }
  // Metres; 0 when the scene is too sparse to tell.
  double noise() const { return noise_; }
  // Squared distance to the nearest scene point.
  float NearestD2(const Eigen::Vector3f& q, Eigen::Vector3f* nearest = nullptr) const {
    std::vector<int> idx(1);
    std::vector<float> d2(1);
    if (tree_.nearestKSearch(pcl::PointXYZ(q.x(), q.y(), q.z()), 1, idx, d2) != 1) return std::numeric_limits<float>::max();
    if (nearest) *nearest = (*points_)[idx[0]].getVector3fMap();
    return d2[0];
  }
  // Null when the overlap evidence is off.
  const BoundaryIndex* boundary() const { return boundary_.get(); }

 private:
  pcl::PointCloud<pcl::PointXYZ>::Ptr points_;
  pcl::KdTreeFLANN<pcl::PointXYZ> tree_;
  std::unique_ptr<BoundaryIndex> boundary_;
  double noise_ = 0.0;
};

// Inlier fraction and RMSE of the downsampled template against the scene's
// full-resolution points, and the overlap evidence. With facing_only, only template points whose posed
// normal faces the scene's sensor count: one view never sees the object's back.
Score ScorePose(const Cloud& tmpl, const SceneIndex& index, const PointCloudData& scene, const OcclusionMap& occlusion,
                const Mat4& scene_from_template, const TemplateAlignmentOptions& o) {
  const Eigen::Matrix4f m = scene_from_template.cast<float>();
  const Eigen::Vector3f eye = scene.viewpoint.cast<float>();
  std::vector<Eigen::Vector3f> posed, posed_normals;
  posed.reserve(tmpl.size());
  posed_normals.reserve(tmpl.size());
  for (const PointT& p : tmpl) {
    const Eigen::Vector3f q = m.block<3, 3>(0, 0) * p.getVector3fMap() + m.block<3, 1>(0, 3);
    const Eigen::Vector3f n = m.block<3, 3>(0, 0) * p.getNormalVector3fMap();
    if (o.fitness_facing_only) {
      if (!Facing(n, q, eye, CosMin(o))) continue;
      if (occlusion.Hidden(q)) continue;
    }
    posed.push_back(q);
    posed_normals.push_back(n);
  }
  Score s;
  s.facing = static_cast<double>(posed.size()) / static_cast<double>(std::max<size_t>(1, tmpl.size()));
  if (posed.size() < 10) return s;
  const double max_d2 = o.inlier_distance * o.inlier_distance;
  const BoundaryIndex* boundary = index.boundary();
  size_t inliers = 0, off_surface = 0;
  double sum = 0.0, plane_sum = 0.0;
  for (size_t i = 0; i < posed.size(); ++i) {
    const Eigen::Vector3f& q = posed[i];
    Eigen::Vector3f nearest;
    const float d2 = index.NearestD2(q, &nearest);
    if (d2 <= max_d2) {
      ++inliers;
      sum += d2;
      // Across the template's surface only: the lateral part of d is the scene's sampling.
      const double dn = posed_normals[i].dot(q - nearest);
      plane_sum += dn * dn;
    } else if (boundary && !boundary->NearestIsBoundary(q)) {
      ++off_surface;  // the scene saw surface here, and the template is not on it
    }
  }
  // A pose that turns most of the template away from the sensor is judged on
  // few points: count at least min_facing_fraction of the template.
  const double counted = std::max(static_cast<double>(posed.size()), o.min_facing_fraction * tmpl.size());
  s.fitness = static_cast<double>(inliers) / counted;
  s.rmse = inliers > 0 ? std::sqrt(sum / static_cast<double>(inliers)) : 0.0;
  if (boundary) {
    s.evidence = true;
    s.overlap_ratio = inliers > 0 ? static_cast<double>(inliers) / static_cast<double>(inliers + off_surface) : 0.0;
    s.plane_rmse = inliers > 0 ? std::sqrt(plane_sum / static_cast<double>(inliers)) : 0.0;
    s.noise = index.noise();
  }
  return s;
}

// Point-to-plane ICP, coarse to fine over the configured correspondence distances.
// With icp_facing_only, each level uses only the template points whose normal,
// posed by the current estimate, faces the scene's viewpoint: a full 360-degree
// template against one view otherwise pairs its sides and back with the visible
// surface and is pulled towards the camera (measured on the sample takes: a
// 7-10 mm bias on a bottle and a box, from priors 1-5 mm off).
Mat4 RefineIcp(const Cloud::Ptr& tmpl, const Cloud::Ptr& scene, const Eigen::Vector3f& eye,
               const OcclusionMap& occlusion, const Mat4& initial, const TemplateAlignmentOptions& o) {
  pcl::IterativeClosestPointWithNormals<PointT, PointT> icp;
  icp.setInputTarget(scene);
  icp.setMaximumIterations(o.icp_max_iterations_per_level);
  // Stop a level once a step moves less than ~1e-5 m and ~0.01 deg.
  icp.setTransformationEpsilon(1e-10);
  icp.setTransformationRotationEpsilon(1.0 - 1e-8);
  icp.setEuclideanFitnessEpsilon(1e-12);
  Eigen::Matrix4f pose = initial.cast<float>();
  Cloud aligned;
  Cloud::Ptr facing(new Cloud);
  for (double d : o.icp_max_correspondence_distances) {
    if (o.icp_facing_only) {
      facing->clear();
      const Eigen::Matrix3f r = pose.block<3, 3>(0, 0);
      const Eigen::Vector3f t = pose.block<3, 1>(0, 3);
      for (const PointT& p : *tmpl) {
        const Eigen::Vector3f q = r * p.getVector3fMap() + t;
        if (Facing(Eigen::Vector3f(r * p.getNormalVector3fMap()), q, eye, CosMin(o)) && !occlusion.Hidden(q))
          facing->push_back(p);
      }
      // Too few facing points (a pose turned away): ICP on the whole template.
      icp.setInputSource(facing->size() >= 10 ? facing : tmpl);
    } else {
      icp.setInputSource(tmpl);
    }
    icp.setMaxCorrespondenceDistance(d);
    if (o.icp_median_rejection_factor > 0) {
      // Template or scene parts the other lacks (fusion artefacts, a hand) pair at
      // large distances and pull the pose: drop pairs beyond k x the median.
      auto rej = pcl::make_shared<pcl::registration::CorrespondenceRejectorMedianDistance>();
      rej->setMedianFactor(o.icp_median_rejection_factor);
      icp.clearCorrespondenceRejectors();
      icp.addCorrespondenceRejector(rej);
    }
    icp.align(aligned, pose);
    const Eigen::Matrix4f next = icp.getFinalTransformation();
    if (next.allFinite()) pose = next;
  }
  return pose.cast<double>();
}

// Resting motion (AlignmentPriors::planar_normal): point-to-plane ICP over a turn
// about the support normal and a shift across it, 3 parameters solved by
// linear least squares per iteration (Gauss-Newton). The same facing/hidden
// template points, coarse-to-fine distances and median rejection as RefineIcp.
// A template lying on the floor shows a strip of itself (a pen: 2-5 mm above the
// floor cut): 6-DOF ICP slides and tilts it into the floor band, while its yaw
// and position across the floor are well fixed by the strip.
Mat4 RefineIcpPlanar(const Cloud::Ptr& tmpl, const Cloud::Ptr& scene, const Eigen::Vector3f& eye,
                     const OcclusionMap& occlusion, const Mat4& initial, const Vec3& normal,
                     const TemplateAlignmentOptions& o) {
  pcl::KdTreeFLANN<PointT> tree;
  tree.setInputCloud(scene);
  const Vec3 n = normal.normalized();
  const Vec3 e1 = n.unitOrthogonal();
  const Vec3 e2 = n.cross(e1);
  Mat4 pose = initial;
  std::vector<int> idx(1);
  std::vector<float> d2(1);
  struct Pair {
    Vec3 q, s, ns;
    double d2;
  };
  std::vector<Pair> pairs;
  for (double dmax : o.icp_max_correspondence_distances) {
    for (int it = 0; it < o.icp_max_iterations_per_level; ++it) {
      const Mat3 r = pose.block<3, 3>(0, 0);
      const Vec3 t = pose.block<3, 1>(0, 3);
      pairs.clear();
      for (const PointT& p : *tmpl) {
        const Vec3 q = r * p.getVector3fMap().cast<double>() + t;
        if (o.icp_facing_only) {
          const Vec3 nq = r * p.getNormalVector3fMap().cast<double>();
          if (!Facing(nq, q, Vec3(eye.cast<double>()), CosMin(o)) || occlusion.Hidden(q.cast<float>())) continue;
        }
        PointT qp;
        qp.getVector3fMap() = q.cast<float>();
        if (tree.nearestKSearch(qp, 1, idx, d2) != 1 || d2[0] > dmax * dmax) continue;
        const PointT& sp = (*scene)[idx[0]];
        pairs.push_back({q, sp.getVector3fMap().cast<double>(), sp.getNormalVector3fMap().cast<double>(), d2[0]});
      }
      if (o.icp_median_rejection_factor > 0 && !pairs.empty()) {
        std::vector<double> ds(pairs.size());
        for (size_t i = 0; i < pairs.size(); ++i) ds[i] = pairs[i].d2;
        std::nth_element(ds.begin(), ds.begin() + ds.size() / 2, ds.end());
        // Distances (not squared, unlike PCL's rejector in RefineIcp, whose ICP correspondences carry squared
        // distances): a pair is dropped beyond factor x the median distance, i.e. factor^2 x the median
        // squared distance. Measured: PCL's tighter rule (factor x median squared) moves the s02 t03 pen, a
        // hand above it, from 0.87 / 0.84 to 3.98 mm / 2.32 deg.
        const double lim = o.icp_median_rejection_factor * std::sqrt(ds[ds.size() / 2]);
        pairs.erase(std::remove_if(pairs.begin(), pairs.end(), [&](const Pair& a) { return std::sqrt(a.d2) > lim; }),
                    pairs.end());
      }
      if (pairs.size() < 10) return pose;
      Vec3 c = Vec3::Zero();
      for (const Pair& a : pairs) c += a.q;
      c /= static_cast<double>(pairs.size());
      // r_i = nh . (q - s); d r / d[theta, a, b] = nh . [n x (q - c), e1, e2]. Plus, weighted by
      // planar_point_weight, the in-plane point-to-point residuals (e1, e2) . (q - s): a low object's
      // visible strip (a lying pen's top) has normals along the support normal, which leave its turn and
      // place unconstrained by point-to-plane terms alone.
      Mat3 ata = Mat3::Zero();
      Vec3 atb = Vec3::Zero();
      const double w2 = o.planar_point_weight * o.planar_point_weight;
      for (const Pair& a : pairs) {
        // Only the normal's part across the support normal: the allowed motions never change a pair's
        // separation along the support normal, so that part of the residual is model error (a fused
        // cloud's top flattened by 1.6-2.7 mm on the sample pen) and would only tilt the solve sideways.
        const Vec3 nh = a.ns - n * n.dot(a.ns);
        const Vec3 j(nh.dot(n.cross(a.q - c)), nh.dot(e1), nh.dot(e2));
        const double res = nh.dot(a.q - a.s);
        ata += j * j.transpose();
        atb -= j * res;
        if (w2 > 0) {
          const Vec3 dq = n.cross(a.q - c);
          const Vec3 j1(dq.dot(e1), 1.0, 0.0), j2(dq.dot(e2), 0.0, 1.0);
          ata += w2 * (j1 * j1.transpose() + j2 * j2.transpose());
          atb -= w2 * (j1 * e1.dot(a.q - a.s) + j2 * e2.dot(a.q - a.s));
        }
      }
      const Vec3 x = ata.ldlt().solve(atb);
      if (!x.allFinite()) return pose;
      Mat4 step = Mat4::Identity();
      const Mat3 rot = Eigen::AngleAxisd(x(0), n).toRotationMatrix();
      step.block<3, 3>(0, 0) = rot;
      step.block<3, 1>(0, 3) = c - rot * c + x(1) * e1 + x(2) * e2;
      pose = step * pose;
      // Same stopping rule as RefineIcp: a step below ~1e-5 m and ~0.01 deg.
      if (std::abs(x(0)) < 1.5e-4 && std::hypot(x(1), x(2)) < 1e-5) break;
    }
  }
  return pose;
}

// Confident: enough of what the scene could see is matched (fitness), or, when nothing says what it
// could see (fitness_facing_only off: no viewpoint, or by choice), the overlap evidence holds (header,
// "Confidence"); and the inliers fit within max_inlier_rmse. With the visibility test on, it already
// names the template points the scene must show, and a full model posed wrongly can still leave most
// of its misses beyond the view's boundary (measured: a re-attached box 110 mm off, overlap 1.00).
bool Accept(const Score& s, const TemplateAlignmentOptions& o) {
  const bool overlap = s.evidence && s.overlap_ratio >= o.min_overlap_ratio &&
                       s.fitness >= o.min_support && s.noise > 0 &&
                       s.plane_rmse <= o.max_plane_rmse_noise_ratio * s.noise;
  return (s.fitness >= o.min_fitness || overlap) && s.rmse <= o.max_inlier_rmse;
}

std::string FacingNote(double facing) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), " facing %.2f", facing);
  return buf;
}

std::string Describe(const char* name, const Score& s, bool accepted) {
  return std::string(name) + Fmt(": fitness %.3f rmse %.2f mm", s.fitness, s.rmse * 1000.0) +
         FacingNote(s.facing) +
         (s.evidence ? Fmt(" overlap %.2f plane rmse %.2f mm", s.overlap_ratio, s.plane_rmse * 1000.0) +
                           Fmt(" noise %.2f mm", s.noise * 1000.0, 0.0)
                     : std::string()) +
         (accepted ? " accepted" : " rejected");
}

struct Candidate {
  Mat4 pose = Mat4::Identity();
  Score score;
  AlignmentSource source = AlignmentSource::kNone;
  bool confident = false;
};

// Keeps the best candidate: confident ones first, then by fitness.
void Keep(const Candidate& c, std::optional<Candidate>* best) {
  if (!*best || (c.confident && !(*best)->confident) ||
      (c.confident == (*best)->confident && c.score.fitness > (*best)->score.fitness)) {
    *best = c;
  }
}

std::vector<const CloudPoint*> All(const PointCloudData& c) {
  std::vector<const CloudPoint*> v(c.points.size());
  for (size_t i = 0; i < c.points.size(); ++i) v[i] = &c.points[i];
  return v;
}

// The template at both resolutions, with its centre and radius (for crops).
struct TemplateData {
  Prepared fine;    // ICP and scoring
  Prepared coarse;  // global search (FPFH)
  Eigen::Vector3f centre = Eigen::Vector3f::Zero();
  float radius = 0.f;
  Eigen::Matrix3f axes = Eigen::Matrix3f::Identity();  // principal axes (columns, ascending variance)
};

// TemplateAlignmentOptions::twist_search_deg: coordinate search of the turn about
// each principal axis through the template centre, scored by a tight soft inlier count.
Mat4 TwistSearch(const TemplateData& t, const PointCloudData& scene, const OcclusionMap& occlusion, const Mat4& start,
                 const TemplateAlignmentOptions& o) {
  if (o.twist_search_deg <= 0) return start;
  const Eigen::Vector3f eye = scene.viewpoint.cast<float>();
  const Eigen::Matrix4f m0 = start.cast<float>();
  const Eigen::Vector3f posed_centre = m0.block<3, 3>(0, 0) * t.centre + m0.block<3, 1>(0, 3);
  const float r = t.radius + 0.02f;
  pcl::PointCloud<pcl::PointXYZ>::Ptr crop(new pcl::PointCloud<pcl::PointXYZ>);
  for (const CloudPoint& p : scene.points)
    if ((p.position - posed_centre).squaredNorm() <= r * r)
      crop->push_back(pcl::PointXYZ(p.position.x(), p.position.y(), p.position.z()));
  if (crop->size() < 10) return start;
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(crop);
  const float s2 = static_cast<float>(o.twist_score_distance * o.twist_score_distance);
  std::vector<int> idx(1);
  std::vector<float> d2(1);
  auto score = [&](const Eigen::Matrix4f& m) {
    const Eigen::Matrix3f rot = m.block<3, 3>(0, 0);
    const Eigen::Vector3f tr = m.block<3, 1>(0, 3);
    double sum = 0;
    int n = 0;
    for (const PointT& p : *t.fine.points) {
      const Eigen::Vector3f q = rot * p.getVector3fMap() + tr;
      if (!Facing(Eigen::Vector3f(rot * p.getNormalVector3fMap()), q, eye, CosMin(o)) || occlusion.Hidden(q)) continue;
      ++n;
      if (tree.nearestKSearch(pcl::PointXYZ(q.x(), q.y(), q.z()), 1, idx, d2) == 1 && d2[0] < s2)
        sum += 1.0 - d2[0] / s2;
    }
    return n > 0 ? sum / n : 0.0;
  };
  Eigen::Matrix4f best = m0;
  double best_score = score(best);
  const int steps = static_cast<int>(std::floor(o.twist_search_deg / o.twist_search_step_deg));
  for (int k = 0; k < 3; ++k) {
    const Eigen::Matrix4f base = best;
    for (int i = -steps; i <= steps; ++i) {
      if (i == 0) continue;
      const float a = static_cast<float>(i * o.twist_search_step_deg * M_PI / 180.0);
      // Turn about the template-frame axis through the template centre.
      Eigen::Matrix4f turn = Eigen::Matrix4f::Identity();
      turn.block<3, 3>(0, 0) = Eigen::AngleAxisf(a, t.axes.col(k)).toRotationMatrix();
      turn.block<3, 1>(0, 3) = t.centre - turn.block<3, 3>(0, 0) * t.centre;
      const Eigen::Matrix4f cand = base * turn;
      const double sc = score(cand);
      if (sc > best_score + 1e-9) best_score = sc, best = cand;
    }
  }
  return best.cast<double>();
}

// ICP from `initial` against the scene points in a ball around where `initial`
// puts the template (so a full frame is never preprocessed at the fine
// resolution), then scores the result against the full-resolution scene.
// `fine_scene`, when given, is the whole scene prepared at the fine resolution (the global path
// refines several hypotheses against the same scene): the ball is cut from it instead of preparing
// the scene points in the ball again.
Candidate RefineNear(const TemplateData& t, const PointCloudData& scene, const SceneIndex& index,
                     const OcclusionMap& occlusion, Mat4 initial, AlignmentSource source, const AlignmentPriors& pr,
                     const TemplateAlignmentOptions& o, std::string* note, const Prepared* fine_scene = nullptr) {
  if (pr.planar_normal)
    initial = ProjectToPlanarMotion(initial, pr.planar_reference, *pr.planar_normal, t.centre.cast<double>());
  const Eigen::Vector3f posed_centre =
      initial.block<3, 3>(0, 0).cast<float>() * t.centre + initial.block<3, 1>(0, 3).cast<float>();
  const float r = t.radius + static_cast<float>(o.prior_crop_margin + o.icp_max_correspondence_distances[0]);
  std::vector<const CloudPoint*> near;
  if (!fine_scene) {
    for (const CloudPoint& p : scene.points) {
      if ((p.position - posed_centre).squaredNorm() <= r * r) near.push_back(&p);
    }
  }
  Candidate c;
  c.pose = initial;
  c.source = source;
  Result<Prepared> crop = FailedPrecondition("no scene points near the pose");
  if (fine_scene) {
    Prepared cut;
    for (const PointT& p : *fine_scene->points)
      if ((p.getVector3fMap() - posed_centre).squaredNorm() <= r * r) cut.points->push_back(p);
    if (cut.points->size() >= 10) crop = cut;
  } else if (near.size() >= 10) {
    crop = Prepare(scene, near, {o.voxel_size, o.normal_radius}, o, "scene near the pose");
  }
  if (!crop.ok()) {
    *note = crop.status().message();
    return c;
  }
  c.pose = pr.planar_normal ? RefineIcpPlanar(t.fine.points, crop->points, scene.viewpoint.cast<float>(), occlusion,
                                               initial, *pr.planar_normal, o)
                            : RefineIcp(t.fine.points, crop->points, scene.viewpoint.cast<float>(), occlusion, initial, o);
  c.pose = TwistSearch(t, scene, occlusion, c.pose, o);
  c.score = ScorePose(*t.fine.points, index, scene, occlusion, c.pose, o);
  c.confident = Accept(c.score, o);
  return c;
}

// One bounded round of a global search; false when no hypothesis passed.
bool GlobalRound(AlignmentSource method, int iterations, const Prepared& tmpl, const Prepared& scene,
                 const TemplateAlignmentOptions& o, Eigen::Matrix4f* coarse) {
  Cloud unused;
  if (method == AlignmentSource::kPrerejective) {
    pcl::SampleConsensusPrerejective<PointT, PointT, FeatureT> pr;
    pr.setInputSource(tmpl.points);
    pr.setSourceFeatures(tmpl.features);
    pr.setInputTarget(scene.points);
    pr.setTargetFeatures(scene.features);
    pr.setMaximumIterations(iterations);
    pr.setNumberOfSamples(o.prerejective_samples);
    pr.setCorrespondenceRandomness(o.prerejective_correspondence_randomness);
    pr.setSimilarityThreshold(static_cast<float>(o.prerejective_similarity));
    pr.setMaxCorrespondenceDistance(o.prerejective_inlier_distance);
    pr.setInlierFraction(static_cast<float>(o.prerejective_inlier_fraction));
    pr.align(unused);
    *coarse = pr.getFinalTransformation();
    return pr.hasConverged() && coarse->allFinite();
  }
  pcl::SampleConsensusInitialAlignment<PointT, PointT, FeatureT> sac;
  sac.setInputSource(tmpl.points);
  sac.setSourceFeatures(tmpl.features);
  sac.setInputTarget(scene.points);
  sac.setTargetFeatures(scene.features);
  sac.setMaximumIterations(iterations);
  sac.setNumberOfSamples(o.sac_ia_samples);
  sac.setMinSampleDistance(static_cast<float>(o.sac_ia_min_sample_distance));
  sac.setCorrespondenceRandomness(o.sac_ia_correspondence_randomness);
  // SAC-IA's truncated error compares squared distances with this threshold.
  sac.setMaxCorrespondenceDistance(o.sac_ia_inlier_distance * o.sac_ia_inlier_distance);
  sac.align(unused);
  *coarse = sac.getFinalTransformation();
  return sac.hasConverged() && coarse->allFinite();
}

// FeatureCloud (global_registration.h) of prepared points with features.
FeatureCloud ToFeatureCloud(const Prepared& p) {
  FeatureCloud c;
  c.points.reserve(p.points->size());
  for (size_t i = 0; i < p.points->size(); ++i) {
    c.points.push_back((*p.points)[i].getVector3fMap());
    c.normals.push_back((*p.points)[i].getNormalVector3fMap());
    std::array<float, 33> h;
    std::copy((*p.features)[i].histogram, (*p.features)[i].histogram + 33, h.begin());
    c.features.push_back(h);
  }
  return c;
}

Result<AlignmentResult> AlignImpl(const PointCloudData& template_cloud, const PointCloudData& scene,
                                  const AlignmentPriors& priors, const TemplateAlignmentOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  // Without a known viewpoint nothing says which side of the template the scene could see: every
  // template point counts (ICP and scoring), and the overlap evidence decides confidence.
  TemplateAlignmentOptions o = options;
  if (!scene.viewpoint_known) {
    o.fitness_facing_only = false;
    o.icp_facing_only = false;
    o.occlusion_bin_rad = 0.0;
  }
  if (template_cloud.points.empty()) return InvalidArgument("template cloud is empty");
  if (scene.points.empty()) return InvalidArgument("scene cloud is empty");

  AlignmentResult result;
  const auto t0 = std::chrono::steady_clock::now();
  TemplateData t;
  CLOSECAP_ASSIGN_OR_RETURN(t.fine, Prepare(template_cloud, All(template_cloud),
                                            {o.voxel_size, o.normal_radius}, o, "template"));
  result.template_points = static_cast<int>(t.fine.points->size());
  for (const PointT& p : *t.fine.points) t.centre += p.getVector3fMap();
  t.centre /= static_cast<float>(t.fine.points->size());
  for (const PointT& p : *t.fine.points) t.radius = std::max(t.radius, (p.getVector3fMap() - t.centre).norm());
  {
    Eigen::Matrix3f cov = Eigen::Matrix3f::Zero();
    for (const PointT& p : *t.fine.points) {
      const Eigen::Vector3f d = p.getVector3fMap() - t.centre;
      cov += d * d.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3f> es(cov);
    t.axes = es.eigenvectors();
  }
  spdlog::debug("template_alignment: template {} -> {} points in {:.3f} s", template_cloud.points.size(),
                t.fine.points->size(), SecondsSince(t0));

  const OcclusionMap occlusion(scene, o.occlusion_bin_rad, o.occlusion_tolerance, priors.scene_removed_points,
                               o.removed_point_radius);
  const SceneIndex index(scene, o);
  spdlog::debug("template_alignment: scene index ({} points), {:.3f} s", scene.points.size(), SecondsSince(t0));

  auto finish = [&](const Candidate& c) {
    result.scene_from_template = c.pose;
    result.fitness = c.score.fitness;
    result.inlier_rmse = c.score.rmse;
    result.overlap_ratio = c.score.overlap_ratio;
    result.source = c.source;
    result.confident = c.confident;
    return result;
  };

  if (priors.manual_scene_from_template) {
    Candidate c;
    c.pose = *priors.manual_scene_from_template;
    c.score = ScorePose(*t.fine.points, index, scene, occlusion, c.pose, o);
    c.source = AlignmentSource::kManual;
    c.confident = true;
    result.attempts.push_back(Describe("manual", c.score, true) + " (manual pose wins)");
    return finish(c);
  }

  std::optional<Candidate> best;
  const bool try_prior = o.method == AlignmentMethod::kIcp ||
                         (o.method == AlignmentMethod::kAuto && priors.prior_scene_from_template);
  if (try_prior) {
    std::string note;
    Candidate c = RefineNear(t, scene, index, occlusion, priors.prior_scene_from_template.value_or(Mat4::Identity()),
                             AlignmentSource::kPriorIcp, priors, o, &note);
    result.attempts.push_back(note.empty() ? Describe("prior_icp", c.score, c.confident) : "prior_icp: " + note);
    spdlog::debug("template_alignment: prior ICP done, {:.3f} s", SecondsSince(t0));
    Keep(c, &best);
    if (c.confident || o.method == AlignmentMethod::kIcp) return finish(*best);
    if (priors.planar_normal && o.method == AlignmentMethod::kAuto && o.planar_search_deg > 0) {
      const Vec3 n = priors.planar_normal->normalized();
      const Vec3 e1 = n.unitOrthogonal(), e2 = n.cross(e1);
      const Mat4 start = ProjectToPlanarMotion(*priors.prior_scene_from_template, priors.planar_reference, n,
                                               t.centre.cast<double>());
      const Vec3 pc = (start * t.centre.cast<double>().homogeneous()).head<3>();
      const int steps = static_cast<int>(std::floor(o.planar_search_deg / o.planar_search_step_deg + 1e-9));
      const double d = o.planar_search_m;
      const Vec3 shifts[5] = {Vec3::Zero(), d * e1, -d * e1, d * e2, -d * e2};
      int starts = 0;
      std::optional<Candidate> local;
      for (int k = -steps; k <= steps; ++k)
        for (const Vec3& sh : shifts) {
          if (k == 0 && sh.isZero()) continue;  // the prior itself: done above
          Mat4 m = Mat4::Identity();
          const Mat3 r = Eigen::AngleAxisd(k * o.planar_search_step_deg * M_PI / 180.0, n).toRotationMatrix();
          m.block<3, 3>(0, 0) = r;
          m.block<3, 1>(0, 3) = pc - r * pc + sh;
          std::string ignored;
          Candidate lc = RefineNear(t, scene, index, occlusion, m * start, AlignmentSource::kPriorIcp, priors, o, &ignored);
          ++starts;
          Keep(lc, &local);
        }
      if (local) {
        result.attempts.push_back(Describe("prior_icp local search", local->score, local->confident) + " (best of " +
                                  std::to_string(starts) + " starts)");
        Keep(*local, &best);
        // Only a confident local result ends the search: one that matches enough points but not within
        // the noise is a neighbour of the right pose at best, and the global search (which the stage
        // judges on evidence, not on distance from the prior) may still find it. Measured from seeded
        // random priors 8-12 deg / 6-9 mm off the milk carton: stopping at min_fitness, 1 of 5 right;
        // going on to the global search, 3 of 5.
        if (local->confident) return finish(*best);
      }
      spdlog::debug("template_alignment: planar local search done, {:.3f} s", SecondsSince(t0));
    }
  }

  // Global search over the whole scene, at the coarse resolution. RANSAC: the coarse clouds come from
  // the fine ones (voxel centroids of their points, normals averaged): the scene is needed at the
  // fine resolution anyway to refine the hypotheses, and PCA normals over the full-resolution points
  // at the coarse radius cost more than everything else of a scan pair (0.3 of 0.9 s). The PCL
  // methods keep their own preparation (PCA at global_normal_radius).
  const bool ransac = o.method == AlignmentMethod::kAuto || o.method == AlignmentMethod::kRansac;
  const Resolution coarse_res{o.global_voxel_size, o.global_normal_radius};
  std::optional<Prepared> fine_scene;
  Prepared full;
  if (ransac) {
    CLOSECAP_ASSIGN_OR_RETURN(fine_scene, Prepare(scene, All(scene), {o.voxel_size, o.normal_radius}, o, "scene"));
    spdlog::debug("template_alignment: scene prepared at the fine voxel, {:.3f} s", SecondsSince(t0));
    CLOSECAP_ASSIGN_OR_RETURN(t.coarse, Coarsen(t.fine, o.global_voxel_size, "template"));
    CLOSECAP_ASSIGN_OR_RETURN(full, Coarsen(*fine_scene, o.global_voxel_size, "scene"));
  } else {
    CLOSECAP_ASSIGN_OR_RETURN(t.coarse, Prepare(template_cloud, All(template_cloud), coarse_res, o, "template"));
    CLOSECAP_ASSIGN_OR_RETURN(full, Prepare(scene, All(scene), coarse_res, o, "scene"));
  }
  result.scene_points = static_cast<int>(full.points->size());
  CLOSECAP_RETURN_IF_ERROR(ComputeFeatures(&t.coarse, o, "template"));
  CLOSECAP_RETURN_IF_ERROR(ComputeFeatures(&full, o, "scene"));
  spdlog::debug("template_alignment: global features: template {} scene {} points, {:.3f} s",
                t.coarse.points->size(), full.points->size(), SecondsSince(t0));

  if (ransac) {
    FeatureRansacOptions ro;
    ro.mutual_filter = o.ransac_mutual_filter;
    ro.ratio = o.ransac_ratio;
    ro.inlier_distance = o.ransac_inlier_distance;
    ro.edge_similarity = o.ransac_edge_similarity;
    ro.normal_angle_deg = o.ransac_normal_angle_deg;
    ro.min_sample_distance = 2.0 * o.global_voxel_size;
    ro.max_iterations = o.ransac_max_iterations;
    ro.min_iterations = std::min(1000, o.ransac_max_iterations);
    ro.confidence = o.ransac_confidence;
    ro.hypotheses = o.ransac_hypotheses;
    ro.seed = o.seed;
    CLOSECAP_ASSIGN_OR_RETURN(FeatureRansacResult rr,
                              FeatureRansac(ToFeatureCloud(t.coarse), ToFeatureCloud(full), ro));
    spdlog::debug("template_alignment: ransac {} correspondences, {} draws, {} checked, {:.3f} s",
                  rr.correspondences, rr.iterations, rr.checked, SecondsSince(t0));
    char head[160];
    std::snprintf(head, sizeof(head), "ransac: %d %s correspondences, %d draws, %d passed the checks, %zu hypotheses",
                  rr.correspondences, rr.mutual ? "mutual" : "one-way", rr.iterations, rr.checked,
                  rr.hypotheses.size());
    result.attempts.push_back(head);
    // The hypotheses come best first (by correspondence inliers); the first one the evidence accepts
    // ends the search: a confident pose is one the data supports, the rest would only cost ICPs.
    // A refitted hypothesis maps its inliers within ransac_inlier_distance: ICP levels wider than that
    // would only pair points the hypothesis already placed (a third of a scan pair's time at the
    // default levels), so its ICP starts at the first level within it.
    TemplateAlignmentOptions ho = o;
    ho.icp_max_correspondence_distances.clear();
    for (double d : o.icp_max_correspondence_distances)
      if (d <= o.ransac_inlier_distance + 1e-12) ho.icp_max_correspondence_distances.push_back(d);
    if (ho.icp_max_correspondence_distances.empty())
      ho.icp_max_correspondence_distances.push_back(o.icp_max_correspondence_distances.back());
    for (size_t i = 0; i < rr.hypotheses.size(); ++i) {
      std::string note;
      Candidate c = RefineNear(t, scene, index, occlusion, rr.hypotheses[i].target_from_source,
                               AlignmentSource::kRansac, priors, ho, &note, &*fine_scene);
      const std::string name = "ransac hypothesis " + std::to_string(i + 1) + " (" +
                               std::to_string(rr.hypotheses[i].inliers) + " inliers)";
      result.attempts.push_back(note.empty() ? Describe(name.c_str(), c.score, c.confident) : name + ": " + note);
      spdlog::debug("template_alignment: ransac hypothesis {} refined, {:.3f} s", i + 1, SecondsSince(t0));
      Keep(c, &best);
      if (c.confident) break;
    }
    if (!best) {
      result.attempts.push_back("no method produced a pose");
      return finish(Candidate());
    }
    return finish(*best);
  }

  std::vector<AlignmentSource> order;
  if (o.method == AlignmentMethod::kPrerejective) order = {AlignmentSource::kPrerejective};
  if (o.method == AlignmentMethod::kSacIa) order = {AlignmentSource::kSacIa};

  for (AlignmentSource method : order) {
    const bool pr = method == AlignmentSource::kPrerejective;
    const int total = pr ? o.prerejective_max_iterations : o.sac_ia_max_iterations;
    const int per_round = pr ? o.prerejective_iterations_per_round : o.sac_ia_iterations_per_round;
    const char* name = AlignmentSourceName(method);
    bool confident = false;
    int done = 0;
    for (int round = 0; done < total && !confident; ++round) {
      const int n = std::min(per_round, total - done);
      done += n;
      // PCL draws its samples with rand(): seed it right before each round, so
      // every round is reproducible on its own.
      std::srand(o.seed + static_cast<uint32_t>(round));
      Eigen::Matrix4f coarse;
      if (!GlobalRound(method, n, t.coarse, full, o, &coarse)) continue;
      std::string note;
      Candidate c = RefineNear(t, scene, index, occlusion, coarse.cast<double>(), method, priors, o, &note);
      result.attempts.push_back(note.empty() ? Describe(name, c.score, c.confident) + " after " +
                                                   std::to_string(done) + " iterations"
                                             : std::string(name) + ": " + note);
      spdlog::debug("template_alignment: {} round {} refined, {:.3f} s", name, round, SecondsSince(t0));
      Keep(c, &best);
      confident = c.confident;
    }
    if (confident) break;
    if (!best || best->source != method) {
      result.attempts.push_back(std::string(name) + ": no confident pose in " + std::to_string(done) +
                                " iterations");
    }
  }
  if (!best) {
    result.attempts.push_back("no method produced a pose");
    return finish(Candidate());
  }
  return finish(*best);
}

}  // namespace

Mat4 ProjectToPlanarMotion(const Mat4& pose, const Mat4& reference, const Vec3& normal, const Vec3& centre) {
  const Vec3 n = normal.normalized();
  const Mat4 m = pose * reference.inverse();
  const Quat q(Mat3(m.block<3, 3>(0, 0)));
  // Twist of q about n: the rotation part along n of the quaternion's vector.
  const Vec3 v = q.vec().dot(n) * n;
  Quat twist(q.w(), v.x(), v.y(), v.z());
  if (twist.norm() < 1e-12) twist = Quat::Identity();
  twist.normalize();
  const Vec3 c_ref = (reference * centre.homogeneous()).head<3>();
  const Vec3 c_pose = (pose * centre.homogeneous()).head<3>();
  const Vec3 c_new = c_pose - n * n.dot(c_pose - c_ref);
  Mat4 out = Mat4::Identity();
  out.block<3, 3>(0, 0) = twist.toRotationMatrix();
  out.block<3, 1>(0, 3) = c_new - twist.toRotationMatrix() * c_ref;
  return out * reference;
}

Status ReestimateNormals(PointCloudData* cloud, double radius) {
  if (!(radius > 0)) return InvalidArgument("ReestimateNormals: radius must be > 0");
  if (cloud->points.size() < 3) return FailedPrecondition("ReestimateNormals: fewer than 3 points");
  pcl::PointCloud<pcl::PointXYZ>::Ptr pts(new pcl::PointCloud<pcl::PointXYZ>);
  pts->reserve(cloud->points.size());
  for (const CloudPoint& p : cloud->points) pts->push_back(pcl::PointXYZ(p.position.x(), p.position.y(), p.position.z()));
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(pts);
  std::vector<int> idx;
  std::vector<float> d2;
  for (size_t i = 0; i < cloud->points.size(); ++i) {
    CloudPoint& p = cloud->points[i];
    if (tree.radiusSearch((*pts)[i], radius, idx, d2) < 3) continue;
    Vec3 c = Vec3::Zero();
    for (int k : idx) c += cloud->points[static_cast<size_t>(k)].position.cast<double>();
    c /= static_cast<double>(idx.size());
    Mat3 cov = Mat3::Zero();
    for (int k : idx) {
      const Vec3 d = cloud->points[static_cast<size_t>(k)].position.cast<double>() - c;
      cov += d * d.transpose();
    }
    Vec3 n = Eigen::SelfAdjointEigenSolver<Mat3>(cov).eigenvectors().col(0);
    const Vec3 ref = p.normal.squaredNorm() > 0.5f ? Vec3(p.normal.cast<double>())
                                                   : Vec3(cloud->viewpoint - p.position.cast<double>());
    if (n.dot(ref) < 0) n = -n;
    if (n.allFinite()) p.normal = n.normalized().cast<float>();
  }
  cloud->has_normals = true;
  return Status::Ok();
}

std::vector<int> VisibleTemplatePoints(const PointCloudData& template_cloud, const PointCloudData& scene,
                                       const Mat4& scene_from_template, const TemplateAlignmentOptions& options,
                                       const std::vector<Eigen::Vector3f>& scene_removed_points) {
  const OcclusionMap occlusion(scene, options.occlusion_bin_rad, options.occlusion_tolerance, scene_removed_points,
                               options.removed_point_radius);
  const Mat3 r = scene_from_template.block<3, 3>(0, 0);
  const Vec3 t = scene_from_template.block<3, 1>(0, 3);
  std::vector<int> out;
  for (size_t i = 0; i < template_cloud.points.size(); ++i) {
    const CloudPoint& p = template_cloud.points[i];
    const Vec3 q = r * p.position.cast<double>() + t;
    if (template_cloud.has_normals && !Facing(Vec3(r * p.normal.cast<double>()), q, scene.viewpoint, CosMin(options)))
      continue;
    if (occlusion.Hidden(q.cast<float>())) continue;
    out.push_back(static_cast<int>(i));
  }
  return out;
}

Result<AlignmentResult> AlignTemplate(const PointCloudData& template_cloud, const PointCloudData& scene,
                                      const AlignmentPriors& priors, const TemplateAlignmentOptions& options) {
  try {
    return AlignImpl(template_cloud, scene, priors, options);
  } catch (const std::exception& e) {
    return Internal(std::string("template alignment failed inside PCL: ") + e.what());
  }
}

}  // namespace closecap
