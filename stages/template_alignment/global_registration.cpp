// Feature correspondences + RANSAC with geometric checkers (see the header).
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "stages/template_alignment/global_registration.h"

namespace closecap {

namespace {

using FeatureT = pcl::FPFHSignature33;

pcl::PointCloud<FeatureT>::Ptr ToPcl(const FeatureCloud& c) {
  pcl::PointCloud<FeatureT>::Ptr out(new pcl::PointCloud<FeatureT>);
  out->resize(c.features.size());
  for (size_t i = 0; i < c.features.size(); ++i) std::copy(c.features[i].begin(), c.features[i].end(), (*out)[i].histogram);
  return out;
}

Status CheckCloud(const FeatureCloud& c, const char* what) {
  if (c.points.size() != c.normals.size() || c.points.size() != c.features.size())
    return InvalidArgument(std::string(what) + ": points, normals and features differ in size");
  if (c.points.size() < 3) return InvalidArgument(std::string(what) + ": fewer than 3 points with features");
  return Status::Ok();
}

double AngleDeg(const Mat3& a, const Mat3& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

// Correspondences mapped within `d2` (squared metres) by `pose`.
int CountInliers(const Mat4& pose, const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                 double d2, std::vector<int>* which = nullptr) {
  const Mat3 r = pose.block<3, 3>(0, 0);
  const Vec3 t = pose.block<3, 1>(0, 3);
  int n = 0;
  if (which) which->clear();
  for (size_t i = 0; i < src.size(); ++i) {
    if ((r * src[i] + t - dst[i]).squaredNorm() <= d2) {
      ++n;
      if (which) which->push_back(static_cast<int>(i));
    }
  }
  return n;
}

}  // namespace

Status FeatureRansacOptions::Check() const {
  if (min_mutual < 3) return InvalidArgument("min_mutual must be >= 3");
  if (!(ratio > 0 && ratio <= 1)) return InvalidArgument("ratio must be in (0, 1]");
  if (!(inlier_distance > 0)) return InvalidArgument("inlier_distance must be > 0");
  if (!(edge_similarity >= 0 && edge_similarity < 1)) return InvalidArgument("edge_similarity must be in [0, 1)");
  if (!(normal_angle_deg > 0 && normal_angle_deg <= 180)) return InvalidArgument("normal_angle_deg must be in (0, 180]");
  if (!(min_sample_distance >= 0)) return InvalidArgument("min_sample_distance must be >= 0");
  if (max_iterations < 1) return InvalidArgument("max_iterations must be >= 1");
  if (min_iterations < 0 || min_iterations > max_iterations)
    return InvalidArgument("min_iterations must be in [0, max_iterations]");
  if (!(confidence > 0 && confidence < 1)) return InvalidArgument("confidence must be in (0, 1)");
  if (hypotheses < 1) return InvalidArgument("hypotheses must be >= 1");
  if (!(distinct_deg >= 0) || !(distinct_m >= 0)) return InvalidArgument("distinct_deg and distinct_m must be >= 0");
  return Status::Ok();
}

Mat4 FitRigid(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst) {
  Vec3 cs = Vec3::Zero(), cd = Vec3::Zero();
  for (size_t i = 0; i < src.size(); ++i) cs += src[i], cd += dst[i];
  cs /= static_cast<double>(src.size());
  cd /= static_cast<double>(dst.size());
  Mat3 h = Mat3::Zero();
  for (size_t i = 0; i < src.size(); ++i) h += (src[i] - cs) * (dst[i] - cd).transpose();
  Eigen::JacobiSVD<Mat3> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 d = Mat3::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) d(2, 2) = -1;
  const Mat3 r = svd.matrixV() * d * svd.matrixU().transpose();
  Mat4 m = Mat4::Identity();
  m.block<3, 3>(0, 0) = r;
  m.block<3, 1>(0, 3) = cd - r * cs;
  return m;
}

std::vector<FeatureCorrespondence> MatchFeatures(const FeatureCloud& source, const FeatureCloud& target,
                                                 const FeatureRansacOptions& o, bool* used_mutual) {
  std::vector<FeatureCorrespondence> one_way, mutual;
  if (used_mutual) *used_mutual = false;
  if (source.features.empty() || target.features.empty()) return one_way;
  const auto src = ToPcl(source), tgt = ToPcl(target);
  // KdTreeFLANN builds a single exact k-d tree: the same nearest neighbours every run.
  pcl::KdTreeFLANN<FeatureT> tgt_tree, src_tree;
  tgt_tree.setInputCloud(tgt);
  src_tree.setInputCloud(src);
  const int k = o.ratio < 1.0 && target.features.size() >= 2 ? 2 : 1;
  std::vector<int> idx(2);
  std::vector<float> d2(2);
  for (size_t i = 0; i < src->size(); ++i) {
    if (tgt_tree.nearestKSearch((*src)[i], k, idx, d2) < 1) continue;
    // Lowe's ratio on distances (the search returns squared ones).
    if (k == 2 && d2.size() >= 2 && d2[1] > 0 && std::sqrt(d2[0] / d2[1]) > o.ratio) continue;
    one_way.push_back({static_cast<int>(i), idx[0]});
  }
  if (!o.mutual_filter) return one_way;
  std::vector<int> back(1);
  std::vector<float> back_d2(1);
  for (const FeatureCorrespondence& c : one_way) {
    if (src_tree.nearestKSearch((*tgt)[c.target], 1, back, back_d2) == 1 && back[0] == c.source) mutual.push_back(c);
  }
  if (static_cast<int>(mutual.size()) < o.min_mutual) return one_way;
  if (used_mutual) *used_mutual = true;
  return mutual;
}

Result<FeatureRansacResult> FeatureRansac(const FeatureCloud& source, const FeatureCloud& target,
                                          const FeatureRansacOptions& o) {
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  CLOSECAP_RETURN_IF_ERROR(CheckCloud(source, "source"));
  CLOSECAP_RETURN_IF_ERROR(CheckCloud(target, "target"));
  FeatureRansacResult result;
  const std::vector<FeatureCorrespondence> corr = MatchFeatures(source, target, o, &result.mutual);
  result.correspondences = static_cast<int>(corr.size());
  const size_t n = corr.size();
  if (n < 3) return result;

  std::vector<Eigen::Vector3d> src(n), dst(n), src_n(n), dst_n(n);
  for (size_t i = 0; i < n; ++i) {
    src[i] = source.points[corr[i].source].cast<double>();
    dst[i] = target.points[corr[i].target].cast<double>();
    src_n[i] = source.normals[corr[i].source].cast<double>();
    dst_n[i] = target.normals[corr[i].target].cast<double>();
  }
  const double d2 = o.inlier_distance * o.inlier_distance;
  const double min_d2 = o.min_sample_distance * o.min_sample_distance;
  const double cos_normal = std::cos(o.normal_angle_deg * M_PI / 180.0);

  // The best scored hypotheses so far (by inlier count), a bounded pool from which the distinct ones
  // are picked at the end.
  struct Scored {
    Mat4 pose;
    int inliers;
  };
  constexpr size_t kPool = 64;
  std::vector<Scored> pool;
  int best = 0;
  std::mt19937 rng(o.seed);
  auto draw = [&]() { return static_cast<size_t>(rng() % static_cast<uint32_t>(n)); };
  long needed = o.max_iterations;
  int it = 0;
  std::vector<Eigen::Vector3d> s3(3), d3(3);
  for (; it < o.max_iterations && it < std::max<long>(needed, o.min_iterations); ++it) {
    const size_t a = draw(), b = draw(), c = draw();
    if (a == b || a == c || b == c) continue;
    const size_t ids[3] = {a, b, c};
    bool ok = true;
    // Edge lengths: a rigid motion keeps them; also refuse near-coincident samples.
    for (int i = 0; i < 3 && ok; ++i) {
      const size_t p = ids[i], q = ids[(i + 1) % 3];
      const double ls = (src[p] - src[q]).squaredNorm(), lt = (dst[p] - dst[q]).squaredNorm();
      if (ls < min_d2 || lt < min_d2) ok = false;
      else if (std::sqrt(std::min(ls, lt) / std::max(ls, lt)) < o.edge_similarity) ok = false;
    }
    if (!ok) continue;
    for (int i = 0; i < 3; ++i) s3[i] = src[ids[i]], d3[i] = dst[ids[i]];
    const Mat4 pose = FitRigid(s3, d3);
    const Mat3 r = pose.block<3, 3>(0, 0);
    const Vec3 t = pose.block<3, 1>(0, 3);
    for (int i = 0; i < 3 && ok; ++i) {
      if ((r * s3[i] + t - d3[i]).squaredNorm() > d2) ok = false;
      else if ((r * src_n[ids[i]]).dot(dst_n[ids[i]]) < cos_normal) ok = false;
    }
    if (!ok) continue;
    ++result.checked;
    const int inl = CountInliers(pose, src, dst, d2);
    if (inl < 3) continue;
    if (pool.size() < kPool || inl > pool.back().inliers) {
      Scored s{pose, inl};
      auto pos = std::upper_bound(pool.begin(), pool.end(), s,
                                  [](const Scored& x, const Scored& y) { return x.inliers > y.inliers; });
      pool.insert(pos, s);
      if (pool.size() > kPool) pool.pop_back();
    }
    if (inl > best) {
      best = inl;
      const double w = static_cast<double>(best) / static_cast<double>(n);
      const double miss = 1.0 - w * w * w;
      needed = miss <= 1e-12 ? 0
                             : static_cast<long>(std::ceil(std::log(1.0 - o.confidence) / std::log(miss)));
    }
  }
  result.iterations = it;

  // Least-squares refit of each pooled hypothesis on its inliers, twice (the inlier set grows once
  // the 3-point pose's error is gone), then the distinct best ones.
  Vec3 centroid = Vec3::Zero();
  for (const Eigen::Vector3f& p : source.points) centroid += p.cast<double>();
  centroid /= static_cast<double>(source.points.size());
  std::vector<int> which;
  for (Scored& s : pool) {
    for (int round = 0; round < 2; ++round) {
      CountInliers(s.pose, src, dst, d2, &which);
      if (which.size() < 3) break;
      std::vector<Eigen::Vector3d> a, b;
      for (int i : which) a.push_back(src[i]), b.push_back(dst[i]);
      const Mat4 refit = FitRigid(a, b);
      const int inl = CountInliers(refit, src, dst, d2);
      if (inl < s.inliers) break;
      s.pose = refit;
      s.inliers = inl;
    }
  }
  std::stable_sort(pool.begin(), pool.end(), [](const Scored& x, const Scored& y) { return x.inliers > y.inliers; });
  for (const Scored& s : pool) {
    const Vec3 at = (s.pose * centroid.homogeneous()).head<3>();
    bool distinct = true;
    for (const RansacHypothesis& h : result.hypotheses) {
      const Vec3 ht = (h.target_from_source * centroid.homogeneous()).head<3>();
      if (AngleDeg(s.pose.block<3, 3>(0, 0), h.target_from_source.block<3, 3>(0, 0)) <= o.distinct_deg &&
          (at - ht).norm() <= o.distinct_m) {
        distinct = false;
        break;
      }
    }
    if (!distinct) continue;
    result.hypotheses.push_back({s.pose, s.inliers});
    if (static_cast<int>(result.hypotheses.size()) >= o.hypotheses) break;
  }
  return result;
}

}  // namespace closecap
