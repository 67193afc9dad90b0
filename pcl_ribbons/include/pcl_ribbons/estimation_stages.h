/**
 * \file estimation_stages.h
 * \brief The stages of RibbonEstimation (§3.1 of the paper) as plain functions on flat arrays.
 *
 * RibbonEstimation is a thin pcl::Feature around these; they are public so that each stage can be
 * tested, saved and timed on its own. Every array is indexed by row (one row per point).
 */
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/ribbon_frame.h>

namespace pcl_ribbons {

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
  std::vector<index_t> indices;
  std::vector<float> sqr_distances;

  std::size_t rows() const { return offsets.size() - 1; }
  std::size_t count(std::size_t r) const { return offsets[r + 1] - offsets[r]; }
};

/** \brief What the neighbour search looks for: k nearest (k > 0) or all within radius (> 0). */
struct NeighbourQuery
{
  int k = 0;
  double radius = 0.0;
};

/**
 * \brief The finite rows sorted along a Morton (Z-order) curve of their bounding box.
 *
 * Points in this order are near each other in memory when they are near in space: every stage
 * runs several times faster on rows in this order (RibbonEstimation reorders its input so).
 */
std::vector<index_t> spatialOrder(const PointRows& points);

/**
 * \brief Stage 1: one batched k-NN (or radius) pass over all finite rows.
 *
 * A centred copy of the finite points feeds one FLANN kd-tree, queried in a single batch in row
 * order (so give rows in spatialOrder() for speed). Deterministic: the result does not depend on
 * `threads`. With fewer than k + 1 finite points every point gets all the others.
 */
NeighbourTable searchNeighbours(const PointRows& points, const NeighbourQuery& query, int threads);

/** \brief The local frames of §3.1.1, structure of arrays, one entry per row. */
struct LocalFrames
{
  std::vector<Eigen::Vector3f> alpha1; ///< u direction
  std::vector<Eigen::Vector3f> alpha2; ///< v direction
  std::vector<Eigen::Vector3f> alpha3; ///< normal
  std::vector<float> scale;            ///< H_p
  std::vector<float> curvature;        ///< surface variation
  std::vector<std::uint8_t> valid;
  std::vector<std::uint8_t> oriented;

  void resize(std::size_t n);
  std::size_t size() const { return valid.size(); }
};

/**
 * \brief Stage 2: H_p, neighbour pruning and weighted PCA with Levin's Gaussian weight.
 *
 * H_p is the mean distance to the neighbours. Neighbours farther than H_p are dropped (the two
 * nearest are always kept); the rest and p itself are weighted with w = exp(-|p - p_i|^2 / H_p^2)
 * (DESIGN.md item 1: the paper's printed exponent is not scale-free). The covariance is taken
 * about the weighted mean, in double, relative to p. A row is invalid when it is not finite, has
 * fewer than 2 neighbours, H_p is 0 (all its neighbours coincide with it) or its neighbourhood is
 * collinear (no tangent plane). Where `normals` is non-null and a row's normal is finite and
 * non-zero, alpha3 is that normal, the tangent frame is built around it, and `oriented` is set.
 */
LocalFrames estimateLocalFrames(const PointRows& points,
                                const NeighbourTable& neighbours,
                                const std::vector<Eigen::Vector3f>* normals,
                                int threads);

/** \brief Which neighbour of a half-line becomes Left/Right (Up/Down), see linkPoint(). */
enum class LinkRule : std::uint8_t {
  /** The paper (§3.1.3): the smallest projection onto the line on that side. */
  paper_projection,
  /**
   * Among the paper's candidates on that side, the one with the least |d|^2 + w * lateral^2
   * (lateral: the offset from the line; w: LinkParams::lateral_weight): the nearest point,
   * with a pull towards the line so that ribbons zigzag less.
   */
  nearest_in_cone
};

/** \brief Parameters of frame alignment and connectivity. */
struct LinkParams
{
  /** Candidates for the links are the neighbours within this multiple of H_p (the paper: 1). */
  float link_radius_factor = 1.5f;
  LinkRule rule = LinkRule::nearest_in_cone;
  /**
   * The w of LinkRule::nearest_in_cone. 0 (the default) measured best on the quality table; a
   * few (3) gives straighter ribbons (about 2-4 degrees less turning) for a few more singletons.
   */
  float lateral_weight = 0.0f;
  /**
   * After Alg. 1, make the links mutual where they can be: p's Right is q exactly when q's Left
   * is p (Up/Down alike), chosen point by point in spatial order, nearest first, among the
   * candidates that lie in the cones of both points (nearest by d^2 + lateral_weight * lateral^2,
   * whatever `rule` is). Where no mutual partner is left a point keeps its one-sided link.
   * Ribbons then run into each other's middles far less often: on the quality clouds the
   * length-weighted mean length grows by 18-44% and singletons fall by two thirds or more; on an
   * irregular mesh (bun_zipper) ribbons turn a few degrees more. Off is the paper's one-sided
   * choice.
   */
  bool mutual_links = true;
  /** Alg. 1 frame alignment; off leaves the raw PCA frames (for direction-field users). */
  bool align = true;
  /** Seed of the pseudo-random order in which Alg. 1 picks its start points. */
  std::uint64_t seed = 0x5eedULL;
};

/** \brief The links of §3.1.3, one entry per row; a row's own index where there is none. */
struct Links
{
  std::vector<index_t> left, right, up, down;

  void resize(std::size_t n);
  std::size_t size() const { return left.size(); }
};

/**
 * \brief Connectivity of one point (§3.1.3) with its current frame.
 *
 * Candidates are the valid neighbours within `link_radius_factor * H_p`. Those at least as close
 * to l_p1 as to l_p2 (|d.alpha1| >= |d.alpha2|) are ordered along alpha1: Left takes the negative
 * side, Right the positive one; Up/Down likewise along alpha2. Ties go to the point nearer the
 * line, then to the lower row.
 */
void linkPoint(std::size_t p,
               const PointRows& points,
               const NeighbourTable& neighbours,
               const LocalFrames& frames,
               const LinkParams& params,
               Links& links);

/**
 * \brief Stages 3 and 4: frame alignment (Alg. 1) breadth first from pseudo-random seeds, with the
 * connectivity of each point computed as it is processed (Alg. 1 lines 7-10).
 *
 * Alignment projects the processed point's alpha1 and alpha2 onto the neighbour's tangent plane
 * and Gram-Schmidts them (DESIGN.md item 4); where a projection degenerates the neighbour keeps its
 * own PCA axis, sign-matched. Unoriented normals are flipped so that each frame is right-handed,
 * which also carries one normal orientation along each breadth-first tree. Then, with
 * LinkParams::mutual_links, the links are made mutual where they can be. Alignment and the
 * matching are serial (the matching's candidates are classified on `threads` threads): the result
 * depends only on the input and the seed.
 */
Links alignFramesAndLink(const PointRows& points,
                         const NeighbourTable& neighbours,
                         LocalFrames& frames,
                         const LinkParams& params,
                         int threads = 1);

/**
 * \brief Optional last stage: normals turned towards a viewpoint (as PCL's
 * flipNormalTowardsViewpoint), for a scan seen from its sensor. Where alpha3 points away from
 * the viewpoint, alpha3 and alpha2 are negated (the frame stays right-handed and alpha1, which
 * u-ribbons follow, is kept) and Up and Down are swapped, so Up stays on alpha2's positive side.
 * Every valid row becomes `oriented`; rows whose normal the user gave are left as they are.
 */
void orientTowardsViewpoint(const PointRows& points,
                            const Eigen::Vector3f& viewpoint,
                            LocalFrames& frames,
                            Links& links);

/** \brief A deterministic pseudo-random permutation of 0..n-1 (same on every platform). */
std::vector<index_t> seededPermutation(std::size_t n, std::uint64_t seed);

/** \brief The point after b when walking from a to b along Left/Right (DESIGN.md item 6). */
index_t nextAlong(const std::vector<index_t>& first,
                  const std::vector<index_t>& second,
                  const std::vector<Eigen::Vector3f>& xyz,
                  index_t a,
                  index_t b);

/** \brief Resolves 0 to the number of cores, and caps at what OpenMP can give. */
int resolveThreadCount(int requested);

} // namespace pcl_ribbons
