/**
 * \file stroke_layout.h
 * \brief Internal: the camera-independent part of the strokes, laid out in drawing order.
 */
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/stroke_geometry.h>

namespace pcl_ribbons {
namespace detail {

/**
 * \brief Every ribbon with its ends extended as §4 does (or not), point after point, with the
 * vector across it (t x n) already computed. Laid out in drawing order, so a rebuild for a new
 * camera reads memory front to back.
 */
struct StrokeLayout
{
  struct Point
  {
    Eigen::Vector3f x;
    Eigen::Vector3f normal;
    Eigen::Vector3f side;
    float scale;
    index_t index; ///< the graph node
    std::uint8_t oriented;
  };
  UninitialisedVector<Point> points;
  std::vector<std::uint32_t> offsets{ 0 }; ///< ribbon r: points [offsets[r], offsets[r+1])
  /** Set s holds ribbons [set_begin[s], set_begin[s+1]). */
  std::vector<std::uint32_t> set_begin{ 0 };
  /** The ribbons longest first (ties: lower index first), the order strokes are chosen in. */
  std::vector<std::uint32_t> by_length;
  /** Per ribbon: the box of its points (min, max) and their largest H_p, to skip a view misses. */
  std::vector<Eigen::Vector3f> box_min, box_max;
  std::vector<float> max_scale;
  /** Per graph node, the normals the strokes are drawn with (empty: the graph's own). */
  std::vector<Eigen::Vector3f> node_normals;
  bool extended = false;

  std::size_t ribbons() const { return offsets.size() - 1; }
  std::size_t sets() const { return set_begin.size() - 1; }
};

/**
 * \brief For tests: the drawing's portable loops instead of their SSE versions (the widths and
 * screen points of a view), which are used where the compiler targets SSE2. Both give the same
 * strokes to the bit. Set it between drawings, not during one.
 */
PCL_RIBBONS_EXPORT void usePortableStrokeLoops(bool portable);

/**
 * \brief For tests: the width and the screen point (x, y, depth, pixels per unit) of every
 * layout point for a view with a spacing (the camera's picture size), as buildStrokes computes
 * them; screen is empty without a spacing.
 */
PCL_RIBBONS_EXPORT void viewPoints(const StrokeSource& src,
                                   const Camera& camera,
                                   const StrokeParams& style,
                                   thread_count threads,
                                   std::vector<float>& widths,
                                   std::vector<Eigen::Vector4f>& screen);

/** \brief The layout of the ribbons of `sets` over `graph` (src/strokes/stroke_layout.cpp). */
StrokeLayout layoutStrokes(const RibbonGraph& graph,
                           const std::vector<std::shared_ptr<const RibbonSet>>& sets,
                           bool extend_ends,
                           thread_count threads);

} // namespace detail
} // namespace pcl_ribbons
