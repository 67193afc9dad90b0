// Normals against bun_zipper's faces, for clouds made from it: the tests' and
// benchmark/normals_benchmark's measure (docs/design.md, "H_p and the weight").
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include <pcl/features/normal_3d_omp.h>
#include <pcl/search/kdtree.h>
#include <pcl_ribbons/ribbon_frame.h>

#include "test_clouds.h"

namespace normal_errors {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

/** Normals' errors against bun_zipper's faces. */
struct NormalErrors
{
  double mean = 0.0;       ///< mean unoriented error, degrees
  double over_30 = 0.0;    ///< share of the rows over 30 degrees
  std::size_t counted = 0; ///< rows with a normal whose nearest vertex has a face
};

/**
 * Each row's normal (NaN or zero: none) against its nearest bun_zipper vertex's area-weighted
 * normal.
 */
inline NormalErrors
againstTheBunnysFaces(const Cloud& cloud, const std::vector<Eigen::Vector3f>& normals)
{
  static const auto bunny = test_clouds::bunnyMesh();
  static const auto truth = test_clouds::vertexNormals(bunny);
  pcl::search::KdTree<pcl::PointXYZ> vertices;
  vertices.setInputCloud(bunny.cloud);
  NormalErrors e;
  std::size_t wrong = 0;
  pcl::Indices nearest(1);
  std::vector<float> d(1);
  for (std::size_t r = 0; r < cloud.size(); ++r) {
    const Eigen::Vector3f& a = normals[r];
    if (!a.allFinite() || a.norm() == 0.f)
      continue;
    vertices.nearestKSearch(cloud[r], 1, nearest, d);
    const Eigen::Vector3f& t = truth[nearest[0]];
    if (t.norm() == 0.f)
      continue;
    const double c = std::abs(a.normalized().dot(t.normalized()));
    const double angle = std::acos(std::min(1.0, c)) * 180.0 / M_PI;
    e.mean += angle;
    wrong += angle > 30.0 ? 1 : 0;
    ++e.counted;
  }
  if (e.counted > 0) {
    e.mean /= static_cast<double>(e.counted);
    e.over_30 = static_cast<double>(wrong) / static_cast<double>(e.counted);
  }
  else
    e.mean = NAN;
  return e;
}

/** The frames' normals, NaN where a row has no frame. */
inline std::vector<Eigen::Vector3f>
normalsOf(const pcl::PointCloud<pcl_ribbons::RibbonFrame>& frames)
{
  std::vector<Eigen::Vector3f> n(frames.size(), Eigen::Vector3f::Constant(NAN));
  for (std::size_t r = 0; r < frames.size(); ++r)
    if (frames[r].valid)
      n[r] = frames[r].getNormalVector3fMap();
  return n;
}

/** PCL's NormalEstimationOMP over the k nearest (its kd-tree), as PCL users run it. */
inline std::vector<Eigen::Vector3f>
pclNormals(const Cloud::ConstPtr& cloud, int k, int threads)
{
  pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne(threads);
  ne.setInputCloud(cloud);
  ne.setSearchMethod(pcl::make_shared<pcl::search::KdTree<pcl::PointXYZ>>());
  ne.setKSearch(k);
  pcl::PointCloud<pcl::Normal> normals;
  ne.compute(normals);
  std::vector<Eigen::Vector3f> n(normals.size());
  for (std::size_t r = 0; r < normals.size(); ++r)
    n[r] = normals[r].getNormalVector3fMap();
  return n;
}

} // namespace normal_errors
