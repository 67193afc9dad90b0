// Moller-Trumbore: where a ray from the origin along d meets a triangle, for the tests' ray casts
// (quality_clouds::kinectScan's depths, mesh_truth::silhouetteTruthExact's hidden lines).
#pragma once

#include <cmath>

#include <Eigen/Core>

namespace ray_triangle {

/**
 * Whether the ray t d (t any real) meets the triangle a, a + e1, a + e2 (a relative to the ray's
 * origin) inside it; its t where it does. A triangle whose |det| is under `min_det` (edge-on to
 * the ray) is missed.
 */
inline bool
hit(const Eigen::Vector3d& a,
    const Eigen::Vector3d& e1,
    const Eigen::Vector3d& e2,
    const Eigen::Vector3d& d,
    double min_det,
    double& t)
{
  const Eigen::Vector3d pv = d.cross(e2);
  const double det = e1.dot(pv);
  if (std::abs(det) < min_det)
    return false;
  const Eigen::Vector3d tv = -a;
  const double b1 = tv.dot(pv) / det;
  if (b1 < 0.0 || b1 > 1.0)
    return false;
  const Eigen::Vector3d qv = tv.cross(e1);
  const double b2 = d.dot(qv) / det;
  if (b2 < 0.0 || b1 + b2 > 1.0)
    return false;
  t = e2.dot(qv) / det;
  return true;
}

} // namespace ray_triangle
