// Stage "frames": H_p, pruning and the weighted PCA of §3.1.1.
#include "stages.h"
#include <pcl_ribbons/detail/large_buffers.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Eigenvalues>

#include "frame_math.h"

namespace pcl_ribbons {
namespace detail {
std::size_t
LocalFrames::linearRows() const
{
  std::size_t n = 0;
  for (std::size_t r = 0; r < size(); ++r)
    n += valid[r] && linear[r];
  return n;
}

void
LocalFrames::resize(std::size_t n, int threads)
{
  assignLarge(alpha1, n, Eigen::Vector3f::Zero(), threads);
  assignLarge(alpha2, n, Eigen::Vector3f::Zero(), threads);
  assignLarge(alpha3, n, Eigen::Vector3f::Zero(), threads);
  assignLarge(scale, n, 0.f, threads);
  assignLarge(curvature, n, 0.f, threads);
  assignLarge(k1, n, std::numeric_limits<float>::quiet_NaN(), threads);
  assignLarge(k2, n, std::numeric_limits<float>::quiet_NaN(), threads);
  assignLarge(valid, n, std::uint8_t{ 0 }, threads);
  assignLarge(oriented, n, std::uint8_t{ 0 }, threads);
  assignLarge(linear, n, std::uint8_t{ 0 }, threads);
  assignLarge(stray, n, std::uint8_t{ 0 }, threads);
  given_pairs = given_opposite = 0;
  given_signs_dropped = false;
  field = false;
  free_arm.clear();
}

namespace {

/**
 * A collinear neighbourhood: the middle eigenvalue is this small against the largest. The closed
 * form solver resolves near-double eigenvalues to about sqrt(double eps), so not smaller.
 */
constexpr double collinear_ratio = 1e-6;

/**
 * A pruned neighbourhood this much longer than wide (middle over largest eigenvalue) is checked
 * against the whole row: on a line scan the pruning keeps one scan line only (docs/design.md,
 * "H_p and the weight"). Chosen as measured: docs/tuning.md.
 */
constexpr double anisotropic_ratio = 0.25;

/**
 * A pruned neighbourhood this far from flat (surface variation lambda0 / sum) may be flat only up
 * to range noise: its normal is then checked against the whole row's (docs/design.md, "H_p and the
 * weight"). Clean samplings have few such rows, a scan with range noise of a spacing most. Chosen
 * as measured: docs/tuning.md.
 */
constexpr double noisy_variation = 0.02;

/**
 * Range noise leaves lambda0 about the same over the whole row as over the pruned prefix, while
 * curvature or a surface's far side raises it (curvature by about the fourth power of the
 * radius): the whole row's normal is taken where its lambda0 grows less than this. Chosen as
 * measured: docs/tuning.md.
 */
constexpr double noise_lambda0_growth = 2.5;

/** The weighted PCA of one row: its H (mean neighbour distance), eigenvalues and axes. */
struct Pca
{
  double h = 0.0;
  double h_nearest = 0.0; ///< the mean distance to the first `nearest` of the row (weightedPca)
  Eigen::Vector3d lambda; ///< ascending
  Eigen::Matrix3d axes;   ///< columns: the eigenvectors of lambda
  bool linear = false;    ///< along one line even over the whole row (LocalFrames::linear)
  /**
   * The normal of `wider` (a PCA of more of the row), with this PCA's largest axis turned into its
   * tangent plane: the ribbons keep following the pruned set's direction. Unchanged where that
   * axis is (nearly) the wider normal.
   */
  void takeNormalOf(const Pca& wider)
  {
    const Eigen::Vector3d n = wider.axes.col(0);
    Eigen::Vector3d e_max = axes.col(2) - axes.col(2).dot(n) * n;
    if (!(e_max.norm() > 1e-3))
      return;
    e_max.normalize();
    axes.col(0) = n;
    axes.col(1) = n.cross(e_max).normalized();
    axes.col(2) = e_max;
  }
  /** Surface variation lambda0 / sum. */
  double variation() const
  {
    const double sum = lambda.sum();
    return sum > 0.0 ? std::max(0.0, lambda[0]) / sum : 0.0;
  }
};

/** The weighted sums of a WPCA: p itself (weight 1, at distance 0) and the neighbours added. */
struct WeightedSums
{
  double wsum = 1.0;
  double s1[3] = { 0.0, 0.0, 0.0 };
  double s2[6] = { 0.0, 0.0, 0.0, 0.0, 0.0, 0.0 }; // the lower triangle: 00 10 20 11 21 22

  /**
   * Adds the row's neighbours [from, to) (positions in its row), offsets relative to p and
   * divided by h. Added in order, so the sums over a prefix, then the rest, are the bits of the
   * sums over the whole.
   */
  void add(std::size_t r,
           const PointRows& points,
           const NeighbourTable& neighbours,
           std::size_t from,
           std::size_t to,
           double h)
  {
    const std::size_t begin = neighbours.offsets[r];
    // Coordinates relative to p and divided by H_p: exact differences, an O(1) covariance.
    const Eigen::Vector3d p = points.xyz[r].cast<double>();
    // In blocks: first the offsets and weights (std::exp is a call, and every register is lost
    // across it), then the sums in registers. Kept in one loop the sums would go through the stack
    // at every neighbour, with loads that straddle two stores (a stall each). The same operations
    // in the same order, so the same bits as Eigen's `s2 += w * d * d^T`; only the lower triangle
    // is kept, all that computeDirect reads. The block's size chosen as measured: docs/tuning.md.
    constexpr std::size_t block = 64;
    double d[3][block], w[block];
    double sw = wsum, t1[3] = { s1[0], s1[1], s1[2] };
    double t2[6] = { s2[0], s2[1], s2[2], s2[3], s2[4], s2[5] };
    for (std::size_t at = begin + from; at < begin + to; at += block) {
      const std::size_t m = std::min(block, begin + to - at);
      for (std::size_t i = 0; i < m; ++i) {
        const Eigen::Vector3f& q = points.xyz[neighbours.indices[at + i]];
        for (int c = 0; c < 3; ++c)
          d[c][i] = (static_cast<double>(q[c]) - p[c]) / h;
        w[i] = std::exp(-((d[0][i] * d[0][i] + d[1][i] * d[1][i]) + d[2][i] * d[2][i]));
      }
      for (std::size_t i = 0; i < m; ++i) {
        const double wi = w[i];
        const double wd[3] = { wi * d[0][i], wi * d[1][i], wi * d[2][i] };
        sw += wi;
        for (int c = 0; c < 3; ++c)
          t1[c] += wd[c];
        t2[0] += wd[0] * d[0][i];
        t2[1] += wd[1] * d[0][i];
        t2[2] += wd[2] * d[0][i];
        t2[3] += wd[1] * d[1][i];
        t2[4] += wd[2] * d[1][i];
        t2[5] += wd[2] * d[2][i];
      }
    }
    wsum = sw;
    std::copy(t1, t1 + 3, s1);
    std::copy(t2, t2 + 6, s2);
  }

  /** The covariance's eigenvalues and axes into `out`. */
  void solve(Pca& out) const
  {
    const Eigen::Vector3d mean = Eigen::Vector3d(s1[0], s1[1], s1[2]) / wsum;
    Eigen::Matrix3d sum2;
    sum2 << s2[0], s2[1], s2[2], s2[1], s2[3], s2[4], s2[2], s2[4], s2[5];
    const Eigen::Matrix3d cov = sum2 / wsum - mean * mean.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
    solver.computeDirect(cov);
    out.lambda = solver.eigenvalues();
    out.axes = solver.eigenvectors();
  }
};

/**
 * Pruning and WPCA over the whole row, with its mean distance as H; false without a frame. The
 * mean distance to the row's first `nearest` (0 < nearest < the row) comes in the same pass.
 */
bool
weightedPca(std::size_t r,
            const PointRows& points,
            const NeighbourTable& neighbours,
            std::size_t nearest,
            Pca& out)
{
  const std::size_t begin = neighbours.offsets[r];
  const std::size_t count = neighbours.count(r);
  double h = 0.0;
  for (std::size_t j = begin; j < begin + count; ++j) {
    h += std::sqrt(static_cast<double>(neighbours.sqr_distances[j]));
    if (j + 1 == begin + nearest)
      out.h_nearest = h / static_cast<double>(nearest);
  }
  h /= static_cast<double>(count);
  if (!(h > 0.0))
    return false;

  // Neighbours are sorted by distance: the pruned set is a prefix, at least two long.
  const double h2 = h * h;
  std::size_t kept = 0;
  while (kept < count && neighbours.sqr_distances[begin + kept] <= h2)
    ++kept;
  kept = std::max<std::size_t>(kept, 2);
  out.h = h;
  WeightedSums sums;
  sums.add(r, points, neighbours, 0, kept, h);
  sums.solve(out);
  const auto planarity = [](const Pca& pca) {
    return pca.lambda[2] > 0.0 ? pca.lambda[1] / pca.lambda[2] : 0.0;
  };
  // Where the samples are much closer along one direction than across it (a line scanner's
  // lines, a spinning LiDAR's rings) the pruned prefix is one scan line: the PCA's second axis is
  // then noise, and so is the normal. The whole row reaches the next lines; it is taken where it
  // is at least twice as wide (few rows on isotropic samplings, most of a line scan's; the factor
  // chosen as measured: docs/tuning.md). Under range noise the pruned prefix (about half the row)
  // gives a normal twice as noisy as the whole row's: where the prefix is far from flat but the
  // whole row no more so in lambda0 (noise, not curvature), the whole row's normal is taken.
  const double pruned_planarity = planarity(out);
  const bool thin = pruned_planarity < anisotropic_ratio;
  const bool noisy = out.variation() > noisy_variation;
  if (kept < count && (thin || noisy)) {
    Pca whole = out;
    sums.add(r, points, neighbours, kept, count, h); // the rest of the row
    sums.solve(whole);
    if (thin && planarity(whole) > 2.0 * pruned_planarity)
      out = whole;
    else if (noisy && whole.lambda[0] < noise_lambda0_growth * out.lambda[0])
      out.takeNormalOf(whole);
  }
  out.linear = planarity(out) < anisotropic_ratio;
  return out.lambda[2] > 0.0 && out.lambda[1] > collinear_ratio * out.lambda[2];
}

/**
 * H_p over the scale's nearest neighbours, the frame from WPCA over the whole row; false where the
 * row has no frame.
 */
bool
estimateOneFrame(std::size_t r,
                 const PointRows& points,
                 const NeighbourTable& neighbours,
                 const std::vector<Eigen::Vector3f>* normals,
                 const FrameScale& scale,
                 LocalFrames& out)
{
  const std::size_t all = neighbours.count(r);
  if (!points.finite[r] || all < 2)
    return false;
  const std::size_t k = scale.h_neighbours > 0 ? std::min(all, scale.h_neighbours) : all;
  Pca pca;
  if (!weightedPca(r, points, neighbours, k < all ? k : 0, pca))
    return false;
  const double h = k < all ? pca.h_nearest : pca.h;
  if (!(h > 0.0))
    return false;
  const Eigen::Matrix3d& axes = pca.axes;

  const Eigen::Vector3f e_max = axes.col(2).cast<float>().normalized();
  const Eigen::Vector3f e_mid = axes.col(1).cast<float>().normalized();
  Eigen::Vector3f a3 = axes.col(0).cast<float>().normalized();
  Eigen::Vector3f a1 = e_max;
  bool oriented = false;

  if (normals) {
    const Eigen::Vector3f& given = (*normals)[r];
    const float len = given.norm();
    if (std::isfinite(len) && len > 1e-6f) {
      a3 = given / len;
      a1 = tangentPart(e_max, a3);
      if (a1.norm() < 0.1f)
        a1 = tangentPart(e_mid, a3);
      a1.normalize();
      oriented = true;
    }
  }

  out.alpha1[r] = a1;
  out.alpha3[r] = a3;
  out.alpha2[r] = a3.cross(a1).normalized();
  out.scale[r] = static_cast<float>(h);
  out.curvature[r] = static_cast<float>(pca.variation());
  out.oriented[r] = oriented ? 1 : 0;
  out.linear[r] = pca.linear && !oriented ? 1 : 0; // a given normal is the surface's
  return true;
}

} // namespace

LocalFrames
estimateLocalFrames(const PointRows& points,
                    const NeighbourTable& neighbours,
                    const std::vector<Eigen::Vector3f>* normals,
                    thread_count threads,
                    const FrameScale& scale)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = points.size();
  LocalFrames out;
  out.resize(n, static_cast<int>(threads));
#pragma omp parallel for num_threads(threads) schedule(static, 256)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(n); ++r) {
    if (estimateOneFrame(r, points, neighbours, normals, scale, out))
      out.valid[r] = 1;
    else
      markInvalid(r, out);
  }
  return out;
}

} // namespace detail
} // namespace pcl_ribbons
