// Internal to the library: the stages of the estimation (§3.1 of the paper) as plain functions on
// the stage values (detail/stage_values.h); the stage list (pipeline.cpp) runs them in order, and
// the tests check and time each on its own.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <tuple>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/detail/stage_values.h>
#include <pcl_ribbons/direction_field.h>
#include <pcl_ribbons/link_params.h>

namespace pcl_ribbons {
namespace detail {

/**
 * \brief The median of `v`: its element at size / 2, `v` partly sorted to find it (0 when
 * empty).
 */
template<typename T>
double
medianOf(std::vector<T>& v)
{
  if (v.empty())
    return 0.0;
  const auto middle = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), middle, v.end());
  return static_cast<double>(*middle);
}

/** \brief How searchNeighbours finds k nearest (the same answer either way). */
enum class KnnMethod : std::uint8_t { grid, kd_tree };

/** \brief What the neighbour search looks for: k nearest (k > 0) or all within radius (> 0). */
struct NeighbourQuery
{
  int k = 0;
  double radius = 0.0;
  /** For k nearest: the grid with the kd-tree where it cannot answer, or the kd-tree alone. */
  KnnMethod method = KnnMethod::grid;
  /**
   * Where the search's float copy of the points is centred (null: the middle of their bounding
   * box). A tile passes its whole cloud's, so that distances round as they do in one piece.
   */
  const Eigen::Vector3f* centre = nullptr;
};

/**
 * \brief The copies among n points sorted stably by a key that equal points share, so that a
 * point's copies come in one run of equal keys, its first first (`sameKey(i, j)`: whether i and j
 * have the same key; `at(i)`: point i's position). `first[i]` is the position of point i's first
 * copy, i itself where it is the first. A run is compared pair by pair up to 16 points, sorted
 * by position beyond (a pile of identical points). For spatialOrder and the tiles alike.
 */
template<typename SameKey, typename At>
void
firstCopies(std::size_t n, const SameKey& sameKey, const At& at, std::vector<std::uint32_t>& first)
{
  first.resize(n);
  std::vector<std::uint32_t> run;
  for (std::size_t s = 0, e; s < n; s = e) {
    e = s + 1;
    while (e < n && sameKey(s, e))
      ++e;
    for (std::size_t i = s; i < e; ++i)
      first[i] = static_cast<std::uint32_t>(i);
    if (e - s <= 16) {
      for (std::size_t i = s + 1; i < e; ++i)
        for (std::size_t j = s; j < i; ++j)
          if (first[j] == j && at(j) == at(i)) {
            first[i] = static_cast<std::uint32_t>(j);
            break;
          }
      continue;
    }
    run.resize(e - s);
    std::iota(run.begin(), run.end(), static_cast<std::uint32_t>(s));
    std::sort(run.begin(), run.end(), [&](std::uint32_t a, std::uint32_t b) {
      const Eigen::Vector3f p = at(a), q = at(b);
      return std::make_tuple(p.x(), p.y(), p.z(), a) < std::make_tuple(q.x(), q.y(), q.z(), b);
    });
    for (std::size_t i = 1, f = 0; i < run.size(); ++i)
      if (at(run[i]) == at(run[f]))
        first[run[i]] = run[f];
      else
        f = i;
  }
}

/**
 * \brief The finite rows sorted along a Morton (Z-order) curve of their bounding box.
 *
 * Points in this order are near each other in memory when they are near in space, so every
 * stage reads its neighbours from the cache (RibbonEstimation reorders its input so).
 * With `duplicates`, a row whose x, y, z equal an earlier row's is left out of the order and
 * listed there instead, by row (the graph's nodes are distinct points: RibbonGraph). With
 * `xyz_in_order`, the positions of the rows returned, in their order.
 */
std::vector<index_t> spatialOrder(const PointRows& points,
                                  std::vector<DuplicateRow>* duplicates = nullptr,
                                  std::vector<Eigen::Vector3f>* xyz_in_order = nullptr,
                                  int threads = 1);

/**
 * \brief The neighbours stage: one k-NN (or radius) pass over all finite rows.
 *
 * A centred copy of the finite points: k nearest on a grid of cells (gridNearest) with a
 * nanoflann kd-tree for the rows it leaves (or the tree alone, `query.method`), queried in row
 * order (so give rows in spatialOrder() for speed); FLANN for a radius (docs/design.md, "k-NN").
 * Exact, ties to the lower index, and deterministic: the result does not depend on `threads`
 * nor on the method. With fewer than k + 1 finite points every point gets all the others.
 */
NeighbourTable searchNeighbours(const PointRows& points,
                                const NeighbourQuery& query,
                                thread_count threads);

/** \brief Which neighbours make a row's H_p (the PCA takes the whole row). */
/**
 * \brief When given normals are not oriented after all (checkGivenNormalSigns): their signs at
 * random (this share of neighbouring pairs face opposite ways or more) ...
 */
inline constexpr double random_signs_share = 0.1;
/** ... or each turned towards the viewpoint (this share of them face it or more) ... */
inline constexpr double viewpoint_turned_share = 0.99;
/**
 * ... on a surface seen from around, where that flips them along the curve at which it turns
 * away: this share of neighbouring pairs face opposite ways or more (outward normals flip at a
 * few pairs in ten thousand; a single-view scan turned towards its sensor flips nowhere). The
 * three shares are chosen as measured: docs/tuning.md.
 */
inline constexpr double turned_opposite_share = 0.001;

/**
 * \brief The frames stage (§3.1.1): H_p, neighbour pruning and weighted PCA with Levin's Gaussian
 * weight.
 *
 * H_p is the mean distance to the neighbours. Neighbours farther than H_p are dropped (the two
 * nearest are always kept); the rest and p itself are weighted with w = exp(-|p - p_i|^2 / H_p^2)
 * (docs/design.md, "H_p and the weight": the paper's printed exponent is not scale-free). The
 * covariance is taken about the weighted mean, in double, relative to p. A row is invalid when it
 * is not finite, has fewer than 2 neighbours, H_p is 0 (all its neighbours coincide with it) or its
 * neighbourhood is collinear (no tangent plane). Where `normals` is non-null and a row's normal is
 * finite and non-zero, alpha3 is that normal, the tangent frame is built around it, and `oriented`
 * is set (checkGivenNormalSigns may then take the signs back). With
 * `scale.h_neighbours` > 0, H_p is the mean distance to that many nearest while the PCA takes the
 * whole row (the wide neighbourhood), pruned and weighed with the row's own mean distance; the
 * frame's curvature is that PCA's surface variation.
 */
LocalFrames estimateLocalFrames(const PointRows& points,
                                const NeighbourTable& neighbours,
                                const std::vector<Eigen::Vector3f>* normals,
                                thread_count threads,
                                const FrameScale& scale = {});

/**
 * \brief The normal signs stage: whether given normals' signs mean anything. Counts, over the pairs
 * of a row and one of its scale's nearest that both have a given normal, those facing opposite ways
 * (LocalFrames::given_pairs, given_opposite), and how many of the normals face `viewpoint` (and
 * the origin, PCL's default viewpoint whatever the sensor's). Where
 * the signs are at random or were turned towards the viewpoint on a surface seen from around
 * (random_signs_share, viewpoint_turned_share, turned_opposite_share), a picture trusting them
 * would shade whole regions from behind: the directions stay, no row stays oriented
 * (given_signs_dropped).
 */
void checkGivenNormalSigns(const PointRows& points,
                           const NeighbourTable& neighbours,
                           const FrameScale& scale,
                           const Eigen::Vector3f& viewpoint,
                           thread_count threads,
                           LocalFrames& frames);

/** \brief What checkGivenNormalSigns counts, and its rule on them. */
struct GivenSignCounts
{
  std::size_t pairs = 0, opposite = 0, given = 0, facing = 0, facing_origin = 0;
  /** Whether the signs mean nothing (random, or turned towards a viewpoint on a closed surface). */
  bool signsMeanNothing() const;
};

/** \brief The cloud's verdict given to every row: no row stays oriented (given_signs_dropped). */
void dropGivenNormalSigns(LocalFrames& frames);

/**
 * \brief A stray is at least this many times farther from its H_p's k nearest than they are from
 * theirs (the median of their H_p): a point off the surface near it, as dust, a flying pixel or a
 * registration's left-over gives. Surfaces, however unevenly sampled, stay under 1.7
 * (docs/design.md, "Input", stray points).
 */
inline constexpr double stray_spacing_jump = 3.0;
/**
 * \brief Or a stray's H_p is this many times the cloud's median and its neighbourhood is a volume
 * (surface variation over stray_variation): strays among strays, off any surface.
 */
inline constexpr double stray_sparse_spacing = 4.0;
inline constexpr double stray_variation = 0.05;
/** \brief Rounds of rejectStrays: the second sees the strays the first one's hid. */
inline constexpr int stray_rounds = 2;

/**
 * \brief The strays stage: strays lose their frames (`valid` = 0, NaN frame, as markInvalid):
 * points whose H_p (over `scale`'s nearest) is stray_spacing_jump times their nearest's median H_p,
 * or stray_sparse_spacing times the median H_p of every framed row with a surface variation over
 * stray_variation; they are marked in `stray`. In stray_rounds rounds, each decided on the
 * frames the one before left, so in any order and thread count the same rows. Returns how many.
 * With fewer than 2 * k framed rows there is nothing to compare with: no stray. With `judged`,
 * only the rows where it is non-zero may become strays (a tile's rows whose decision is its own;
 * a done tile's halo rows keep theirs) and only those are counted; every framed row still counts
 * in the medians. With `cloud_median` > 0, that is the median H_p the second rule compares with
 * (a tile's rows are not the cloud's) instead of the framed rows'.
 */
std::size_t rejectStrays(const NeighbourTable& neighbours,
                         const FrameScale& scale,
                         thread_count threads,
                         LocalFrames& frames,
                         const std::vector<std::uint8_t>* judged = nullptr,
                         double cloud_median = 0.0);

/** \brief twoLayers samples every this many rows (in spatial order). */
inline constexpr std::size_t two_layer_stride = 16;
/**
 * \brief A neighbourhood holds two layers where its offsets along the normal have a kurtosis
 * (fourth moment over the squared second) under this (two equal layers: 1, noise on one layer:
 * 3) and spread over two_layer_spread H_p (below it, layers within the noise).
 */
inline constexpr double two_layer_kurtosis = 1.6;
inline constexpr double two_layer_spread = 0.25;
/** \brief RibbonEstimation warns from this share of two-layer neighbourhoods up. */
inline constexpr double two_layer_warning_share = 0.03;

/**
 * \brief Neighbourhoods holding two surfaces a little apart (overlapping scans not registered
 * onto each other, or both sides of a sheet thinner than the neighbourhood), on every
 * two_layer_stride-th framed row: the offsets of the row and its neighbours along its normal from
 * their mean, with a kurtosis under two_layer_kurtosis and a spread over two_layer_spread H_p.
 * Two layers d apart put half the points at +d/2 and half at -d/2: d is twice the spread. The
 * frames' normals hold (the layers are parallel), but links hop between the layers. Only rows
 * under `rows` are looked at (a tile's core). Read only.
 */
TwoLayers twoLayers(const PointRows& points,
                    const NeighbourTable& neighbours,
                    const LocalFrames& frames,
                    std::size_t rows = std::numeric_limits<std::size_t>::max());

/** \brief The share and median separation of the distances `apart` over `sampled` rows. */
TwoLayers twoLayersOf(std::vector<float> apart, std::size_t sampled);

/** \brief One neighbourhood's depths: whether they are terraced, their step and plane. */
struct DepthTerrace
{
  bool terraced = false;
  double step = 0.0; ///< least distance between adjacent levels (0 on one level)
  double h = 0.0;    ///< the row's H_p
  /** Where terraced: the least-squares plane of the row and its neighbours, relative to the row. */
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::Zero();
  /**
   * Where terraced and the plane faces the axis (|normal . axis| over 0.3): the RMS distance of
   * the points from their least-squares quadric over the plane, over step |normal . axis| (the
   * spread of their depths about the surface, in steps); else NaN.
   */
  double roughness = 0.0;
};

/**
 * \brief The terrace test on one neighbourhood: `offsets` holds its neighbours' positions minus the
 * row's (the row itself is the origin), `h` its H_p, depths along `axis` (a unit vector) within
 * `tolerance` one level; `depth` is scratch. Without `roughness` it is left NaN (the mending
 * needs the plane only).
 */
DepthTerrace terraceOf(const std::vector<Eigen::Vector3d>& offsets,
                       const Eigen::Vector3d& axis,
                       double h,
                       double tolerance,
                       std::vector<double>& depth,
                       bool roughness = true);

/**
 * \brief The share of terraced rows among `sampled` and the medians of their steps over H_p and of
 * their roughness (`steps` and `roughness`: one per terraced row; NaN roughness not counted).
 */
DepthSteps depthStepsOf(std::vector<double> steps,
                        std::vector<double> roughness,
                        std::size_t sampled);

/**
 * \brief Depth quantised in steps (terraces) on every depth_step_stride-th row under `rows`: depths
 * are (p - origin) . axis, axis a unit vector (the sensor's viewing axis: PCL's sensor looks along
 * its +z). Read only.
 */
DepthSteps depthSteps(const PointRows& points,
                      const NeighbourTable& neighbours,
                      const FrameScale& scale,
                      const Eigen::Vector3f& origin,
                      const Eigen::Vector3f& axis,
                      std::size_t rows = std::numeric_limits<std::size_t>::max());

/**
 * \brief The depth steps stage, where depthSteps calls for it (DepthSteps::mend): each terraced
 * row's point moved along `axis` onto the plane of its whole row (DepthTerrace: its least-squares
 * plane, unweighted), by at most half the row's step (the point's true depth lies within its
 * level). The frames are then estimated on the moved points; the cloud keeps its own. Returns the
 * moved copy; `steps.mended` says how many of the rows under `counted_rows` (a tile's core) were
 * terraced.
 */
PointRows mendDepthSteps(const PointRows& points,
                         const NeighbourTable& neighbours,
                         const FrameScale& scale,
                         const Eigen::Vector3f& origin,
                         const Eigen::Vector3f& axis,
                         thread_count threads,
                         DepthSteps& steps,
                         std::size_t counted_rows = std::numeric_limits<std::size_t>::max());

/**
 * \brief The direction field stage (§6 of the paper), optional: the frames follow a direction field
 * instead of Alg. 1's carried axis.
 *
 * DirectionField::curvature fits a quadric z = ax^2 + bxy + cy^2 + dx + ey + f to each row's
 * neighbours in its PCA frame (Gaussian weights over the row's RMS distance), takes the shape
 * operator at the point as a curvature tensor and averages the tensors over the neighbours
 * (FieldParams::tensor_sweeps); DirectionField::input projects `directions` (one per row) onto
 * the tangent plane. The field is then smoothed as a cross field (u, v, -u, -v alike) together
 * with the line field of u: Jacobi sweeps in which each row averages its nearest neighbours'
 * crosses and lines (4- and 2-fold angles in its tangent plane) and adds its own raw ones,
 * weighted by their confidence (curvature: |k1 - k2|, and for the line | |k1| - |k2| |, against
 * the tensor's standard error; input: 1 where usable, else 0). Where the line field is coherent
 * alpha1 is the arm of the cross nearest it; elsewhere the row is a free arm. alpha2 = n x
 * alpha1; k1, k2 are the normal curvatures along alpha1 and alpha2. Sets frames.field. The result
 * does not depend on `threads`. DirectionField::paper does nothing.
 */
void estimateDirectionField(const PointRows& points,
                            const NeighbourTable& neighbours,
                            LocalFrames& frames,
                            DirectionField field,
                            const FieldParams& params,
                            const std::vector<Eigen::Vector3f>* directions,
                            thread_count threads);

/**
 * \brief The alignment and links stage: frame alignment (Alg. 1) breadth first from pseudo-random
 * seeds, and the connectivity of §3.1.3.
 *
 * Alignment projects the processed point's alpha1 and alpha2 onto the neighbour's tangent plane
 * and Gram-Schmidts them (docs/design.md, "Alg. 1"); where a projection degenerates the neighbour
 * keeps its own PCA axis, sign-matched. Unoriented normals are flipped so that each frame is
 * right-handed, which also carries one normal orientation along each breadth-first tree. With
 * LinkParams::alignment_neighbours = n > 0 a frame is carried to the n nearest neighbours and the
 * links are then made on `threads` threads from the final frames; with 0, as the paper, to the
 * point's links, computed as it is reached (serial). Then, with LinkParams::mutual_links, the
 * links are made mutual where they can be (candidates found in parallel, matched in one serial
 * pass). The result depends only on the input and the seed, never on `threads`.
 *
 * `preset` names rows whose frames are aligned already (for a tile, the rows of the tiles done
 * before it, docs/design.md "Tiles"): they keep their frames and Alg. 1 starts from all of them
 * at once, in the order given, before any seed, so that the other rows continue them. With
 * mutual links, `fixed` are pairs matched already (a done tile's mutual links into this one):
 * they are matched first, in the order given, where both slots are free.
 */
Links alignFramesAndLink(const PointRows& points,
                         const NeighbourTable& neighbours,
                         LocalFrames& frames,
                         const LinkParams& params,
                         thread_count threads = 1,
                         const std::vector<index_t>& preset = {},
                         const std::vector<FixedLink>& fixed = {});

/**
 * \brief The orientation stage, optional and last: normals turned towards a viewpoint (as PCL's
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

/**
 * \brief For tests: the links' portable loops instead of their SSE versions (the mutual
 * candidates, the one-sided rest), which are used where the compiler targets SSE2. Both give the
 * same links to the bit. Set it between estimations, not during one.
 */
PCL_RIBBONS_EXPORT void usePortableLinkLoops(bool portable);

/**
 * \brief The cone rule of §3.1.3, the one place it is written: a step d with coordinate `along`
 * on a line (alpha1 for Left/Right) and `across` on the other lies in that line's cone when
 * |along| >= |across| and along != 0 (its side is the sign of along). A step on a diagonal lies in
 * both cones.
 */
inline bool
inCone(float along, float across)
{
  // The comparison first, branch-free: the faster order in the linking loops (docs/tuning.md).
  return std::abs(along) >= std::abs(across) && along != 0.f;
}

} // namespace detail
} // namespace pcl_ribbons
