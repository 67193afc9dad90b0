// Internal to the estimation: what Alg. 1 (alignment.cpp) calls of the links (links.cpp).
#pragma once

#include "stages.h"

namespace pcl_ribbons {
namespace detail {

/** What the links read of a point: position, alpha1, alpha2, valid, from the stage arrays. */
struct ArraysView
{
  const PointRows& points;
  const LocalFrames& frames;
  const Eigen::Vector3f& xyz(index_t q) const { return points.xyz[q]; }
  const Eigen::Vector3f& a1(index_t q) const { return frames.alpha1[q]; }
  const Eigen::Vector3f& a2(index_t q) const { return frames.alpha2[q]; }
  bool valid(index_t q) const { return frames.valid[q] != 0; }
};

/** Connectivity of one point (§3.1.3) with its current frame, into `links` (oneSidedLinks). */
void linkPoint(std::size_t p,
               const ArraysView& view,
               const NeighbourTable& neighbours,
               const LocalFrames& frames,
               const LinkParams& params,
               Links& links);

/**
 * The links made mutual where they can be (LinkParams::mutual_links): p's Right is q exactly when
 * q's Left is p (Up/Down alike); with `one_sided_rest` the slots left without a mate get their
 * one-sided link. `fixed` are pairs matched already, matched first.
 */
void mutualLinks(const PointRows& points,
                 const NeighbourTable& neighbours,
                 const LocalFrames& frames,
                 const LinkParams& params,
                 thread_count threads,
                 bool one_sided_rest,
                 Links& links,
                 const std::vector<FixedLink>& fixed);

} // namespace detail
} // namespace pcl_ribbons
