/**
 * \file detail/stage_values.h
 * \brief Internal: the values the estimation's stages pass one another (the points, their
 * neighbours, frames, links, what the input checks found) and the graph they make. Not part of
 * the product's API; installed because RibbonEstimation's template (PCL_NO_PRECOMPILE) holds
 * them (detail/stage_list.h). Every array is indexed by node (the finite points, in the order
 * the stages run them).
 */
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <tuple>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/direction_field.h>
#include <pcl_ribbons/link_params.h>
#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/types.h>

namespace pcl_ribbons {
namespace detail {

/** \brief Positions of the points, one row each; `finite[r]` is 0 where row r holds NaN/Inf. */
struct PointRows
{
  std::vector<Eigen::Vector3f> xyz;
  std::vector<std::uint8_t> finite;

  std::size_t size() const { return xyz.size(); }
};

/**
 * \brief Neighbour lists in compressed-row form: row r's neighbours are
 * `indices[offsets[r] .. offsets[r+1])`, nearest first, the point itself excluded.
 */
struct NeighbourTable
{
  std::vector<std::size_t> offsets{ 0 };
  /**
   * Not zeroed when sized (UninitialisedVector): the search's threads write every entry, so the
   * pages are first touched by the threads that fill them, in parallel.
   */
  UninitialisedVector<index_t> indices;
  UninitialisedVector<float> sqr_distances;

  std::size_t rows() const { return offsets.size() - 1; }
  std::size_t count(std::size_t r) const { return offsets[r + 1] - offsets[r]; }
};

/** \brief A row whose point an earlier row holds: (the row, the first row with that point). */
using DuplicateRow = std::pair<index_t, index_t>;

/** \brief The local frames of §3.1.1, structure of arrays, one entry per row. */
struct LocalFrames
{
  std::vector<Eigen::Vector3f> alpha1; ///< u direction
  std::vector<Eigen::Vector3f> alpha2; ///< v direction
  std::vector<Eigen::Vector3f> alpha3; ///< normal
  std::vector<float> scale;            ///< H_p
  std::vector<float> curvature;        ///< surface variation
  std::vector<float> k1, k2;           ///< along alpha1 and alpha2 (curvature field); else NaN
  std::vector<std::uint8_t> valid;
  std::vector<std::uint8_t> oriented;
  /**
   * 1 where the frame's neighbourhood lies along one line even over the whole row (the PCA's
   * middle eigenvalue under a quarter of the largest): scan lines farther apart than the row
   * reaches, a wire. Such a normal is the noise's, not the surface's (docs/design.md, "H_p and the
   * weight").
   */
  std::vector<std::uint8_t> linear;
  /** 1 where rejectStrays took the row's frame away (it is then not `valid`). */
  std::vector<std::uint8_t> stray;
  /** Rows with a frame and `linear` set. */
  std::size_t linearRows() const;
  /**
   * Pairs of a row and one of its scale's nearest, both with a given normal, and those whose
   * given normals face opposite ways (negative dot product); whether that share was too high for
   * the normals' signs to be kept (estimateLocalFrames).
   */
  std::size_t given_pairs = 0, given_opposite = 0;
  bool given_signs_dropped = false;
  /**
   * Set by estimateDirectionField: alpha1 is a field's direction, which Alg. 1 keeps (up to its
   * sign) instead of carrying its neighbour's.
   */
  bool field = false;
  /**
   * With `field`, per row: 1 where the field is a cross without a measured u (flat, umbilic, no
   * direction given), so that Alg. 1 may take any of its four arms for alpha1 (the one nearest
   * the frame it is carried from).
   */
  std::vector<std::uint8_t> free_arm;

  /** Every array sized n and reset; fresh pages first touched on `threads` threads. */
  void resize(std::size_t n, int threads = 1);
  std::size_t size() const { return valid.size(); }
};

struct FrameScale
{
  /** H_p is the mean distance to this many nearest (0: the whole row). */
  std::size_t h_neighbours = 0;
};

/** \brief What twoLayers found. */
struct TwoLayers
{
  std::size_t sampled = 0; ///< framed rows looked at
  double share = 0.0;      ///< of them, those whose neighbourhood holds two layers
  /** Median distance between the two layers where there are two, over the row's H_p. */
  double separation = 0.0;
  /** Each such distance, in row order (for a tiled run's median over every tile). */
  std::vector<float> apart;
};

/** \brief depthSteps samples every this many rows (in spatial order), as twoLayers. */
inline constexpr std::size_t depth_step_stride = 16;
/**
 * \brief A row's neighbourhood is terraced where its depths along the sensor's axis (the row and
 * its neighbours) take at most one level for every depth_step_points of them, on two levels or
 * more, two of its neighbours or more on its own, and adjacent levels lie at least
 * depth_step_spacing H_p apart (depth quantised coarser
 * than the points' spacing: a Kinect or stereo camera at range). Depths within
 * depth_step_tolerance of the point's distance to the sensor are one level.
 */
inline constexpr std::size_t depth_step_points = 3;
inline constexpr double depth_step_spacing = 0.5;
inline constexpr double depth_step_tolerance = 1e-5;
/**
 * \brief The depths are mended (mendDepthSteps) where this share of the sampled rows is terraced
 * or more ...
 */
inline constexpr double depth_step_share = 0.2;
/**
 * \brief ... and the median roughness of the terraced ones (DepthTerrace::roughness) is this or
 * more: depths rounded to a step s lie up to s / 2 off the surface, uniformly (an RMS of 0.29 s),
 * while exact samples in rings of one depth (a lathed or UV-sphere model's vertices, their axis
 * along z) lie on it, and must not be moved. Chosen as measured: docs/tuning.md.
 */
inline constexpr double depth_step_roughness = 0.1;

/** \brief What depthSteps found. */
struct DepthSteps
{
  std::size_t sampled = 0; ///< finite rows with 8 neighbours or more looked at
  double share = 0.0;      ///< of them, the terraced ones
  /** Median step between adjacent levels where terraced, over the row's H_p. */
  double step = 0.0;
  /** Median DepthTerrace::roughness of the terraced rows where it is measured (0: none). */
  double roughness = 0.0;
  std::size_t mended = 0; ///< rows whose depth mendDepthSteps moved
  /** \brief Whether the share and roughness call for mendDepthSteps. */
  bool mend() const { return share >= depth_step_share && roughness >= depth_step_roughness; }
};

/**
 * \brief A mutual link made already: p's slot (0 Right, 1 Left, 2 Up, 3 Down) is q, and q's
 * opposite slot is p; q = -1 where p's slot is taken by a mate outside the rows.
 */
struct FixedLink
{
  index_t p;
  int slot;
  index_t q;
};

/** \brief The links of §3.1.3, one entry per row; a row's own index where there is none. */
struct Links
{
  std::vector<index_t> left, right, up, down;

  /** Every slot of n rows its own row (no link), on `threads` threads. */
  void resize(std::size_t n, int threads = 1);
  std::size_t size() const { return left.size(); }
};

using pcl_ribbons::max_coordinate;
using pcl_ribbons::resolveThreadCount;
using pcl_ribbons::usablePoint;

/**
 * \brief The graph of the stages' results: nodes are the rows of `points`, `order[i]` the
 * output row of node i, `rows` the output's size. Moves the arrays in.
 */
PCL_RIBBONS_EXPORT RibbonGraph assembleGraph(PointRows&& points,
                                             LocalFrames&& frames,
                                             Links&& links,
                                             std::vector<index_t>&& order,
                                             std::size_t rows,
                                             thread_count threads,
                                             const std::vector<DuplicateRow>& duplicates = {});

} // namespace detail
} // namespace pcl_ribbons
