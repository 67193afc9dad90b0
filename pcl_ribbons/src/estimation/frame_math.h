// Internal to the estimation: frame helpers the frames, the strays and Alg. 1 share.
#pragma once

#include <cstddef>
#include <limits>

#include <Eigen/Core>

#include "stages.h"

namespace pcl_ribbons {
namespace detail {

/** Component of v orthogonal to the unit vector n. */
inline Eigen::Vector3f
tangentPart(const Eigen::Vector3f& v, const Eigen::Vector3f& n)
{
  return v - v.dot(n) * n;
}

/** Row r without a frame: `valid` = 0 and NaN in every float of the frame. */
inline void
markInvalid(std::size_t r, LocalFrames& out)
{
  const float nan = std::numeric_limits<float>::quiet_NaN();
  out.alpha1[r].setConstant(nan);
  out.alpha2[r].setConstant(nan);
  out.alpha3[r].setConstant(nan);
  out.scale[r] = nan;
  out.curvature[r] = nan;
  out.k1[r] = out.k2[r] = nan;
  out.valid[r] = 0;
  out.oriented[r] = 0;
  out.linear[r] = 0;
}

} // namespace detail
} // namespace pcl_ribbons
