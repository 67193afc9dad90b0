#include <pcl_ribbons/detail/estimation_stages.h>
#include <pcl_ribbons/detail/grid_knn.h>
#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/errors.h>

#include "float_points.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <memory>
#include <numeric>
#include <thread>

#include <Eigen/Eigenvalues>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#include <flann/flann.hpp>

#ifdef _OPENMP
#include <omp.h>
#endif
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace pcl_ribbons {
namespace detail {

namespace {
std::atomic<bool> portable_link_loops{ false };
} // namespace

void
usePortableLinkLoops(bool portable)
{
  portable_link_loops.store(portable);
}

void
throwInvalidInput(const std::string& what)
{
  throw InvalidInputError(what);
}

void
adviseHugePages(const void* data, std::size_t bytes) noexcept
{
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  if (data == nullptr || bytes < large_buffer_bytes)
    return;
  constexpr std::uintptr_t huge = std::uintptr_t{ 2 } << 20;
  const auto first = reinterpret_cast<std::uintptr_t>(data);
  const std::uintptr_t begin = (first + huge - 1) & ~(huge - 1);
  const std::uintptr_t end = (first + bytes) & ~(huge - 1);
  if (end > begin)
    (void)madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)data;
  (void)bytes;
#endif
}

int
resolveThreadCount(thread_count requested)
{
#ifdef _OPENMP
  if (requested == 0)
    return std::max(1, omp_get_num_procs());
  return static_cast<int>(std::min<thread_count>(requested, 1024));
#else
  (void)requested;
  return 1;
#endif
}

namespace {

/** Drops the query itself from a result row (by identity, so duplicates of it stay). */
template<typename IndexIt, typename DistIt>
std::size_t
copyWithoutSelf(index_t self_data_index,
                IndexIt idx,
                DistIt dst,
                std::size_t found,
                std::size_t keep,
                const std::vector<index_t>& data_to_row,
                index_t* out_idx,
                float* out_dst)
{
  std::size_t written = 0;
  bool skipped = false;
  const auto points = static_cast<std::ptrdiff_t>(data_to_row.size());
  for (std::size_t j = 0; j < found && written < keep; ++j) {
    const auto data_index = static_cast<std::ptrdiff_t>(idx[j]); // FLANN's int or nanoflann's
    const float d = dst[j];
    if (!skipped && data_index == self_data_index) {
      skipped = true;
      continue;
    }
    // FLANN leaves a slot at -1 (and its distance at infinity) where it found nothing.
    if (data_index < 0 || static_cast<std::ptrdiff_t>(data_index) >= points || !(d < INFINITY))
      continue;
    out_idx[written] = data_to_row[data_index];
    out_dst[written] = d;
    ++written;
  }
  return written;
}

/** nanoflann's view of the centred float copy of the finite points, and its tree. */
using CentredCloud = FloatPoints<>;
using KdTree = FloatTree<>;

/** At most this many distances for the grid's leftover rows by brute force, else a tree. */
constexpr std::size_t brute_force_comparisons = std::size_t{ 1 } << 28;

/** Rows a k-NN chunk holds: its first row's search starts cold (see searchNeighbours). */
constexpr std::ptrdiff_t knn_chunk = 4096;

/**
 * A k-nearest result set for nanoflann that may start with a bound (a warm start): the k-th
 * nearest distance is known to be at most `bound`, so the tree prunes with it from the first
 * leaf on. Every point is still offered once by the tree, so nothing is counted twice; sorted by
 * distance, ties by the lower index. Memory O(k).
 */
class WarmKnn
{
public:
  explicit WarmKnn(std::size_t k)
    : k_(k)
    , idx_(k)
    , dst_(k)
  {
  }

  /** A new query; `bound` >= its k-th nearest distance (infinity: none known). */
  void start(float bound)
  {
    count_ = 0;
    bound_ = bound;
  }

  std::size_t size() const { return count_; }
  bool full() const { return count_ == k_; }
  /**
   * nanoflann offers a point only when it is nearer than this: just past the k-th distance, so
   * that a point as far as the k-th but of a lower index still comes (ties to the lower index).
   */
  float worstDist() const
  {
    return full() ? std::nextafter(dst_[k_ - 1], std::numeric_limits<float>::infinity()) : bound_;
  }
  const std::uint32_t* indices() const { return idx_.data(); }
  const float* distances() const { return dst_.data(); }

  bool addPoint(float dist, std::uint32_t index)
  {
    if (full() && !(dist < dst_[k_ - 1] || (dist == dst_[k_ - 1] && index < idx_[k_ - 1])))
      return true;
    std::size_t at = full() ? k_ - 1 : count_++;
    while (at > 0 && (dst_[at - 1] > dist || (dst_[at - 1] == dist && idx_[at - 1] > index))) {
      dst_[at] = dst_[at - 1];
      idx_[at] = idx_[at - 1];
      --at;
    }
    dst_[at] = dist;
    idx_[at] = index;
    return true;
  }

private:
  std::size_t k_;
  std::size_t count_ = 0;
  float bound_ = std::numeric_limits<float>::max();
  std::vector<std::uint32_t> idx_;
  std::vector<float> dst_;
};

/**
 * Points a kd-tree leaf holds: 48 measured fastest at k = 32 and 1M points (12: 2.04 s, 24: 1.72,
 * 48: 1.65, 96: 1.89, before the warm start).
 */
constexpr std::size_t kd_leaf_size = 48;

/**
 * spatialOrder's duplicates: `rows` (positions `pos`, cells `key`) sorted stably by cell, so that
 * equal points, having equal cells, come in one run of equal keys in row order (firstCopies). The
 * later rows of a point leave rows and pos for `duplicates`.
 */
void
dropDuplicates(const std::vector<std::uint32_t>& key,
               std::vector<index_t>& rows,
               std::vector<Eigen::Vector3f>& pos,
               std::vector<DuplicateRow>& duplicates)
{
  std::vector<std::uint32_t> first;
  firstCopies(
    rows.size(),
    [&](std::size_t i, std::size_t j) { return key[i] == key[j]; },
    [&](std::size_t i) { return pos[i]; },
    first);
  for (std::size_t i = 0; i < rows.size(); ++i)
    if (first[i] != i)
      duplicates.emplace_back(rows[i], rows[first[i]]);
  if (duplicates.empty())
    return;
  std::size_t kept = 0;
  for (std::size_t i = 0; i < rows.size(); ++i)
    if (first[i] == i) {
      rows[kept] = rows[i];
      pos[kept++] = pos[i];
    }
  rows.resize(kept);
  pos.resize(kept);
  std::sort(duplicates.begin(), duplicates.end());
}

} // namespace

std::vector<index_t>
spatialOrder(const PointRows& points,
             std::vector<DuplicateRow>* duplicates,
             std::vector<Eigen::Vector3f>* xyz_in_order)
{
  if (duplicates)
    duplicates->clear();
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = -lo;
  std::vector<index_t> rows;
  reserveLarge(rows, points.size());
  for (std::size_t r = 0; r < points.size(); ++r) {
    if (!points.finite[r])
      continue;
    rows.push_back(static_cast<index_t>(r));
    lo = lo.cwiseMin(points.xyz[r]);
    hi = hi.cwiseMax(points.xyz[r]);
  }
  if (rows.empty())
    return rows;
  // 10 bits an axis (a 1024^3 lattice) is plenty for locality, and a 30-bit key sorts in three
  // stable 10-bit radix passes.
  const float extent = std::max((hi - lo).maxCoeff(), std::numeric_limits<float>::min());
  const float cells = 1023.f;
  std::vector<std::uint32_t> key;
  resizeLarge(key, rows.size());
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const Eigen::Vector3f q = (points.xyz[rows[i]] - lo) / extent * cells;
    std::uint64_t code = 0;
    for (int a = 0; a < 3; ++a)
      code |= spreadBits(static_cast<std::uint64_t>(std::min(std::max(q[a], 0.f), cells))) << a;
    key[i] = static_cast<std::uint32_t>(code);
  }
  std::vector<index_t> sorted;
  resizeLarge(sorted, rows.size());
  std::vector<std::uint32_t> sorted_key;
  resizeLarge(sorted_key, rows.size());
  for (int shift = 0; shift < 30; shift += 10) {
    std::size_t count[1025] = { 0 };
    for (const std::uint32_t k : key)
      ++count[((k >> shift) & 1023u) + 1];
    for (int d = 0; d < 1024; ++d)
      count[d + 1] += count[d];
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const std::size_t at = count[(key[i] >> shift) & 1023u]++;
      sorted[at] = rows[i];
      sorted_key[at] = key[i];
    }
    rows.swap(sorted);
    key.swap(sorted_key);
  }
  if (duplicates || xyz_in_order) {
    // The positions in this order, gathered once (the caller's copy, where it asks for one).
    std::vector<Eigen::Vector3f> own;
    std::vector<Eigen::Vector3f>& pos = xyz_in_order ? *xyz_in_order : own;
    resizeLarge(pos, rows.size());
    for (std::size_t i = 0; i < rows.size(); ++i)
      pos[i] = points.xyz[rows[i]];
    if (duplicates)
      dropDuplicates(key, rows, pos, *duplicates);
  }
  return rows;
}

NeighbourTable
searchNeighbours(const PointRows& points, const NeighbourQuery& query, thread_count threads)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = points.size();
  NeighbourTable table;
  assignLarge(table.offsets, n + 1, 0);

  // The tree and the queries share one centred copy of the finite rows, in row order.
  std::vector<index_t> data_to_row;
  reserveLarge(data_to_row, n);
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = -lo;
  for (std::size_t r = 0; r < n; ++r)
    if (points.finite[r]) {
      data_to_row.push_back(static_cast<index_t>(r));
      lo = lo.cwiseMin(points.xyz[r]);
      hi = hi.cwiseMax(points.xyz[r]);
    }
  const std::size_t m = data_to_row.size();
  if (m < 2)
    return table;
  const Eigen::Vector3f centre = query.centre ? *query.centre : Eigen::Vector3f(0.5f * (lo + hi));
  std::vector<float> data;
  resizeLarge(data, 3 * m);
  for (std::size_t i = 0; i < m; ++i) {
    const Eigen::Vector3f q = points.xyz[data_to_row[i]] - centre;
    data[3 * i] = q.x();
    data[3 * i + 1] = q.y();
    data[3 * i + 2] = q.z();
  }
  if (query.k > 0) {
    const std::size_t keep = std::min<std::size_t>(static_cast<std::size_t>(query.k), m - 1);
    const std::size_t ask = keep + 1;
    // Most rows are answered on a grid of cells (gridNearest); the rest, and every row where a
    // grid does not suit the cloud, by nanoflann's kd-tree over the centred copy. Either way each
    // row's answer is exact, ties to the lower index, and the query itself is dropped (by
    // identity, so its duplicates stay) as the row is written to the table; the table does not
    // depend on the thread count.
    resizeLarge(table.indices, m * keep);
    resizeLarge(table.sqr_distances, m * keep);
    std::vector<std::uint32_t> found(m);
    const auto writeRow =
      [&](std::size_t i, const std::uint32_t* idx, const float* dst, std::size_t count) {
        found[i] =
          static_cast<std::uint32_t>(copyWithoutSelf(static_cast<index_t>(i),
                                                     idx,
                                                     dst,
                                                     count,
                                                     keep,
                                                     data_to_row,
                                                     table.indices.data() + i * keep,
                                                     table.sqr_distances.data() + i * keep));
      };
    struct TableSink : KnnRowSink
    {
      const decltype(writeRow)& write_row;
      explicit TableSink(const decltype(writeRow)& w)
        : write_row(w)
      {
      }
      void write(std::uint32_t row,
                 const std::uint32_t* idx,
                 const float* dst,
                 std::size_t count) override
      {
        write_row(row, idx, dst, count);
      }
    } sink(writeRow);
    std::vector<HardRow> hard;
    const bool gridded =
      query.method == KnnMethod::grid && gridNearest(data.data(), m, ask, threads, sink, hard);
    // A few rows left (far outliers): each compared with every point, which costs less than
    // building a tree over the whole cloud (0.2 s at 1M points) for them.
    if (gridded && !hard.empty() && hard.size() * m <= brute_force_comparisons) {
#pragma omp parallel num_threads(threads)
      {
        WarmKnn result(ask);
#pragma omp for schedule(dynamic, 1)
        for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(hard.size()); ++r) {
          const std::size_t i = hard[r].row;
          const float* q = data.data() + 3 * i;
          float bound = hard[r].bound;
          if (bound < std::numeric_limits<float>::max())
            bound = std::nextafter(bound * 1.0001f, std::numeric_limits<float>::max());
          result.start(bound);
          for (std::size_t j = 0; j < m; ++j) {
            const float* x = data.data() + 3 * j;
            // Summed as nanoflann sums it, so that every search agrees to the bit.
            const float dx = q[0] - x[0], dy = q[1] - x[1], dz = q[2] - x[2];
            const float d = dx * dx + dy * dy + dz * dz;
            if (d < result.worstDist())
              result.addPoint(d, static_cast<std::uint32_t>(j));
          }
          writeRow(i, result.indices(), result.distances(), result.size());
        }
      }
      hard.clear();
    }
    if (!gridded || !hard.empty()) {
      const CentredCloud cloud{ data.data(), m };
      KdTree tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(kd_leaf_size));
      tree.buildIndex();
      const std::ptrdiff_t rows =
        gridded ? static_cast<std::ptrdiff_t>(hard.size()) : static_cast<std::ptrdiff_t>(m);
#pragma omp parallel num_threads(threads)
      {
        WarmKnn result(ask);
        std::vector<std::uint32_t> previous;
        previous.reserve(ask);
#pragma omp for schedule(static, knn_chunk)
        for (std::ptrdiff_t r = 0; r < rows; ++r) {
          const std::size_t i = gridded ? hard[r].row : static_cast<std::size_t>(r);
          const float* q = data.data() + 3 * i;
          // A bound on this row's (k+1)-th nearest distance lets the tree prune from its first
          // leaf on: from the grid's candidates, or (warm start) from the previous row's results
          // (queries run in spatial order, so they are near); a chunk's first row starts cold,
          // so every row's search is the same whatever thread runs its chunk.
          float bound = std::numeric_limits<float>::max();
          if (gridded)
            bound = hard[r].bound;
          else if (r % knn_chunk != 0 && previous.size() == ask) {
            bound = 0.f;
            for (const std::uint32_t c : previous) {
              const float* x = data.data() + 3 * c;
              const float dx = x[0] - q[0], dy = x[1] - q[1], dz = x[2] - q[2];
              bound = std::max(bound, dx * dx + dy * dy + dz * dz);
            }
          }
          // Ties at the bound must still be offered: nanoflann keeps only dist < worstDist().
          if (bound < std::numeric_limits<float>::max())
            bound = std::nextafter(bound * 1.0001f, std::numeric_limits<float>::max());
          result.start(bound);
          tree.findNeighbors(result, q, nanoflann::SearchParams(0, 0.f, false));
          previous.assign(result.indices(), result.indices() + result.size());
          writeRow(i, result.indices(), result.distances(), result.size());
        }
      }
    }
    bool short_rows = false;
    for (std::size_t i = 0; i < m; ++i)
      short_rows = short_rows || found[i] < keep;
    if (short_rows) {
      // Rows with empty slots (extreme coordinates): close the gaps, front to back.
      std::size_t at = 0;
      for (std::size_t i = 0; i < m; ++i) {
        std::copy_n(table.indices.data() + i * keep, found[i], table.indices.data() + at);
        std::copy_n(
          table.sqr_distances.data() + i * keep, found[i], table.sqr_distances.data() + at);
        at += found[i];
      }
      table.indices.resize(at);
      table.sqr_distances.resize(at);
    }
    else {
      table.indices.resize(m * keep);
      table.sqr_distances.resize(m * keep);
    }
    // Finite rows keep their order in the data, so only the offsets need the non-finite rows.
    for (std::size_t i = 0; i < m; ++i)
      table.offsets[data_to_row[i] + 1] = found[i];
    std::partial_sum(table.offsets.begin(), table.offsets.end(), table.offsets.begin());
    return table;
  }

  flann::Matrix<float> matrix(data.data(), m, 3);
  flann::Index<flann::L2_Simple<float>> index(matrix, flann::KDTreeSingleIndexParams(15));
  index.buildIndex();
  flann::SearchParams params;
  params.cores = threads;
  params.sorted = true;
  params.eps = 0.0f;
  params.checks = flann::FLANN_CHECKS_UNLIMITED;
  std::vector<std::vector<int>> idx;
  std::vector<std::vector<float>> dst;
  params.max_neighbors = -1;
  index.radiusSearch(matrix, idx, dst, static_cast<float>(query.radius * query.radius), params);
  for (std::size_t i = 0; i < m; ++i)
    table.offsets[data_to_row[i] + 1] = idx[i].empty() ? 0 : idx[i].size() - 1;
  std::partial_sum(table.offsets.begin(), table.offsets.end(), table.offsets.begin());
  resizeLarge(table.indices, table.offsets.back());
  resizeLarge(table.sqr_distances, table.offsets.back());
#pragma omp parallel for num_threads(threads) schedule(static)
  for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(m); ++i) {
    const index_t row = data_to_row[i];
    const std::size_t out = table.offsets[row];
    const std::size_t keep = table.offsets[row + 1] - out;
    copyWithoutSelf(static_cast<index_t>(i),
                    idx[i].begin(),
                    dst[i].begin(),
                    idx[i].size(),
                    keep,
                    data_to_row,
                    table.indices.data() + out,
                    table.sqr_distances.data() + out);
  }
  return table;
}

std::size_t
LocalFrames::linearRows() const
{
  std::size_t n = 0;
  for (std::size_t r = 0; r < size(); ++r)
    n += valid[r] && linear[r];
  return n;
}

void
LocalFrames::resize(std::size_t n)
{
  assignLarge(alpha1, n, Eigen::Vector3f::Zero());
  assignLarge(alpha2, n, Eigen::Vector3f::Zero());
  assignLarge(alpha3, n, Eigen::Vector3f::Zero());
  assignLarge(scale, n, 0.f);
  assignLarge(curvature, n, 0.f);
  assignLarge(k1, n, std::numeric_limits<float>::quiet_NaN());
  assignLarge(k2, n, std::numeric_limits<float>::quiet_NaN());
  assignLarge(valid, n, 0);
  assignLarge(oriented, n, 0);
  assignLarge(linear, n, 0);
  assignLarge(stray, n, 0);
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
 * "H_p and the weight").
 */
constexpr double anisotropic_ratio = 0.25;

/**
 * A pruned neighbourhood this far from flat (surface variation lambda0 / sum) may be flat only up
 * to range noise: its normal is then checked against the whole row's (docs/design.md, "H_p and the
 * weight"). Clean samplings have few such rows (0.4% of 1M random points on bun_zipper), a scan
 * with range noise of a spacing most.
 */
constexpr double noisy_variation = 0.02;

/**
 * Range noise leaves lambda0 about the same over the whole row as over the pruned prefix, while
 * curvature or a surface's far side raises it (curvature by about the fourth power of the
 * radius): the whole row's normal is taken where its lambda0 grows less than this.
 */
constexpr double noise_lambda0_growth = 2.5;

/** Component of v orthogonal to the unit vector n. */
inline Eigen::Vector3f
tangentPart(const Eigen::Vector3f& v, const Eigen::Vector3f& n)
{
  return v - v.dot(n) * n;
}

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
    // across it), then the sums in registers. Kept in one loop the sums went through the stack at
    // every neighbour, with loads that straddled two stores (a stall each): half of this stage.
    // The same operations in the same order, so the same bits as Eigen's `s2 += w * d * d^T`;
    // only the lower triangle is kept, all that computeDirect reads.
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
  // is at least twice as wide (about 2% of the rows on isotropic samplings, most of a line scan's).
  // Under range noise the pruned prefix (about half the row) gives a normal twice as noisy as the
  // whole row's: where the prefix is far from flat but the whole row no more so in lambda0 (noise,
  // not curvature), the whole row's normal is taken (the noisy scan's normals 12.5 -> 7.4 degrees
  // from the faces).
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

void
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
  out.resize(n);
#pragma omp parallel for num_threads(threads) schedule(static, 256)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(n); ++r) {
    if (estimateOneFrame(r, points, neighbours, normals, scale, out))
      out.valid[r] = 1;
    else
      markInvalid(r, out);
  }
  return out;
}

TwoLayers
twoLayersOf(std::vector<float> apart, std::size_t sampled)
{
  TwoLayers out;
  out.sampled = sampled;
  if (sampled > 0)
    out.share = static_cast<double>(apart.size()) / static_cast<double>(sampled);
  out.apart = apart;
  out.separation = medianOf(apart);
  return out;
}

TwoLayers
twoLayers(const PointRows& points,
          const NeighbourTable& neighbours,
          const LocalFrames& frames,
          std::size_t rows)
{
  std::size_t sampled = 0;
  std::vector<float> apart;
  std::vector<double> d;
  for (std::size_t r = 0; r < std::min(rows, frames.size()); r += two_layer_stride) {
    if (!frames.valid[r] || neighbours.count(r) < 8)
      continue;
    ++sampled;
    const Eigen::Vector3d n = frames.alpha3[r].cast<double>();
    const Eigen::Vector3d p = points.xyz[r].cast<double>();
    d.assign(1, 0.0); // the row itself
    for (std::size_t j = neighbours.offsets[r]; j < neighbours.offsets[r + 1]; ++j)
      d.push_back(n.dot(points.xyz[neighbours.indices[j]].cast<double>() - p));
    double mean = 0.0;
    for (const double x : d)
      mean += x;
    mean /= static_cast<double>(d.size());
    double m2 = 0.0, m4 = 0.0;
    for (const double x : d) {
      const double y = (x - mean) * (x - mean);
      m2 += y;
      m4 += y * y;
    }
    m2 /= static_cast<double>(d.size());
    m4 /= static_cast<double>(d.size());
    const double spread = std::sqrt(m2);
    if (m2 > 0.0 && m4 / (m2 * m2) < two_layer_kurtosis &&
        spread > two_layer_spread * static_cast<double>(frames.scale[r]))
      apart.push_back(static_cast<float>(2.0 * spread / static_cast<double>(frames.scale[r])));
  }
  return twoLayersOf(std::move(apart), sampled);
}

DepthTerrace
terraceOf(const std::vector<Eigen::Vector3d>& offsets,
          const Eigen::Vector3d& axis,
          double h,
          double tolerance,
          std::vector<double>& depth,
          bool roughness)
{
  DepthTerrace out;
  out.h = h;
  depth.assign(1, 0.0); // the row itself
  std::size_t same = 0; // neighbours on the row's own level
  for (const Eigen::Vector3d& d : offsets) {
    depth.push_back(axis.dot(d));
    same += std::abs(depth.back()) <= tolerance;
  }
  // A terraced row shares its level with a few of its neighbours; where fewer than two do (every
  // row of a cloud whose depths are not rounded), nothing more is looked at.
  if (same < 2)
    return out;
  std::sort(depth.begin(), depth.end());
  std::size_t levels = 1;
  double level = depth[0], step = std::numeric_limits<double>::infinity();
  for (std::size_t i = 1; i < depth.size(); ++i) {
    if (depth[i] - depth[i - 1] <= tolerance)
      continue; // the same level
    step = std::min(step, depth[i] - level);
    level = depth[i];
    ++levels;
  }
  out.step = levels >= 2 ? step : 0.0;
  out.terraced =
    levels >= 2 && levels * depth_step_points <= depth.size() && step >= depth_step_spacing * h;
  if (!out.terraced)
    return out;
  // The plane of the row and its neighbours, in double.
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& d : offsets) {
    sum += d;
    second += d * d.transpose();
  }
  const auto count = static_cast<double>(offsets.size() + 1);
  out.centroid = sum / count;
  const Eigen::Matrix3d cov = second / count - out.centroid * out.centroid.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
  solver.computeDirect(cov);
  out.normal = solver.eigenvectors().col(0);
  const double along = std::abs(out.normal.dot(axis));
  out.roughness = std::numeric_limits<double>::quiet_NaN();
  if (!roughness || along <= 0.3)
    return out;
  // The spread off a quadric over the plane (z = ax^2 + bxy + cy^2 + dx + ey + f), not off the
  // plane: a curved surface sampled exactly (rings of a lathed model) lies on it, points rounded to
  // a step do not.
  const Eigen::Vector3d eu = solver.eigenvectors().col(2), ev = solver.eigenvectors().col(1);
  Eigen::Matrix<double, 6, 6> ata = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> atz = Eigen::Matrix<double, 6, 1>::Zero();
  double zz = 0.0;
  const auto add = [&](const Eigen::Vector3d& d) {
    const Eigen::Vector3d q = d - out.centroid;
    const double x = q.dot(eu), y = q.dot(ev), z = q.dot(out.normal);
    Eigen::Matrix<double, 6, 1> row;
    row << x * x, x * y, y * y, x, y, 1.0;
    ata += row * row.transpose();
    atz += row * z;
    zz += z * z;
  };
  add(Eigen::Vector3d::Zero());
  for (const Eigen::Vector3d& d : offsets)
    add(d);
  const Eigen::Matrix<double, 6, 1> coef = ata.ldlt().solve(atz);
  // Least squares: the residual's sum of squares is z.z - coef.(A^T z).
  const double residual = std::max(0.0, zz - coef.dot(atz)) / count;
  out.roughness = std::sqrt(residual) / (step * along);
  return out;
}

namespace {

/** Row r's DepthTerrace (not terraced where it is not finite or has fewer than 8 neighbours). */
DepthTerrace
terraceOfRow(const PointRows& points,
             const NeighbourTable& neighbours,
             std::size_t r,
             const Eigen::Vector3d& origin,
             const Eigen::Vector3d& axis,
             const FrameScale& scale,
             std::vector<Eigen::Vector3d>& offsets,
             std::vector<double>& depth,
             bool roughness)
{
  const std::size_t m = neighbours.count(r);
  if (!points.finite[r] || m < 8)
    return {};
  const Eigen::Vector3d p = points.xyz[r].cast<double>();
  const double tolerance = depth_step_tolerance * (p - origin).norm();
  // terraceOf's first test, before the rest is gathered: most clouds fail it at every row.
  std::size_t same = 0;
  for (std::size_t j = neighbours.offsets[r]; j < neighbours.offsets[r + 1] && same < 2; ++j)
    same += std::abs(axis.dot(points.xyz[neighbours.indices[j]].cast<double>() - p)) <= tolerance;
  if (same < 2)
    return {};
  const std::size_t h_count = scale.h_neighbours > 0 ? std::min(scale.h_neighbours, m) : m;
  double h = 0.0;
  offsets.clear();
  for (std::size_t j = 0; j < m; ++j) {
    const std::size_t at = neighbours.offsets[r] + j;
    offsets.push_back(points.xyz[neighbours.indices[at]].cast<double>() - p);
    if (j < h_count)
      h += std::sqrt(static_cast<double>(neighbours.sqr_distances[at]));
  }
  return terraceOf(offsets, axis, h / static_cast<double>(h_count), tolerance, depth, roughness);
}

} // namespace

DepthSteps
depthStepsOf(std::vector<double> steps, std::vector<double> roughness, std::size_t sampled)
{
  DepthSteps out;
  out.sampled = sampled;
  if (sampled > 0)
    out.share = static_cast<double>(steps.size()) / static_cast<double>(sampled);
  out.step = medianOf(steps);
  roughness.erase(
    std::remove_if(roughness.begin(), roughness.end(), [](double x) { return std::isnan(x); }),
    roughness.end());
  out.roughness = medianOf(roughness);
  return out;
}

DepthSteps
depthSteps(const PointRows& points,
           const NeighbourTable& neighbours,
           const FrameScale& scale,
           const Eigen::Vector3f& origin,
           const Eigen::Vector3f& axis,
           std::size_t rows)
{
  std::size_t sampled = 0;
  std::vector<Eigen::Vector3d> offsets;
  std::vector<double> depth, steps, roughness;
  const Eigen::Vector3d o = origin.cast<double>(), a = axis.cast<double>().normalized();
  for (std::size_t r = 0; r < std::min(rows, points.size()); r += depth_step_stride) {
    if (!points.finite[r] || neighbours.count(r) < 8)
      continue;
    ++sampled;
    const DepthTerrace t = terraceOfRow(points, neighbours, r, o, a, scale, offsets, depth, true);
    if (t.terraced) {
      steps.push_back(t.step / t.h);
      roughness.push_back(t.roughness);
    }
  }
  return depthStepsOf(std::move(steps), std::move(roughness), sampled);
}

PointRows
mendDepthSteps(const PointRows& points,
               const NeighbourTable& neighbours,
               const FrameScale& scale,
               const Eigen::Vector3f& origin,
               const Eigen::Vector3f& axis,
               thread_count threads,
               DepthSteps& steps,
               std::size_t counted_rows)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = points.size();
  const Eigen::Vector3d o = origin.cast<double>(), a = axis.cast<double>().normalized();
  PointRows out = points;
  std::size_t mended = 0;
  // One pass, on the points as given: a second on the moved points gave the quantised scan's
  // normals 6.79 degrees against 6.97 and its hatching's tone 0.849 against 0.846, but shorter
  // u-ribbons (77 against 85 weighted mean length).
#pragma omp parallel num_threads(threads) reduction(+ : mended)
  {
    std::vector<Eigen::Vector3d> offsets;
    std::vector<double> depth;
#pragma omp for schedule(static, 256)
    for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(n); ++r) {
      const auto row = static_cast<std::size_t>(r);
      const DepthTerrace t =
        terraceOfRow(points, neighbours, row, o, a, scale, offsets, depth, false);
      if (!t.terraced)
        continue;
      mended += row < counted_rows;
      const double along = t.normal.dot(a);
      if (std::abs(along) < 1e-3)
        continue; // the plane runs along the axis: no point on it along the axis
      // Onto the plane along the axis, within the point's own level.
      const double half = 0.5 * t.step;
      out.xyz[row] = (points.xyz[row].cast<double>() +
                      std::clamp(t.normal.dot(t.centroid) / along, -half, half) * a)
                       .cast<float>();
    }
  }
  steps.mended = mended;
  return out;
}

std::size_t
rejectStrays(const NeighbourTable& neighbours,
             const FrameScale& scale,
             thread_count threads,
             LocalFrames& frames,
             const std::vector<std::uint8_t>* judged,
             double cloud_median)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = frames.size();
  const std::size_t k_min = std::max<std::size_t>(scale.h_neighbours, 2);
  std::vector<std::uint8_t> stray(n, 0);
  std::size_t count = 0;
  // Two rounds: strays near strays hide each other in the first (their nearest' spacing is as
  // wide as theirs); the second compares with the frames the first left.
  for (int round = 0; round < stray_rounds; ++round) {
    // The framed rows' median H_p, unless the cloud's is given (a tile).
    std::vector<float> framed_scale;
    std::size_t framed = 0;
    if (!(cloud_median > 0.0))
      framed_scale.reserve(n);
    for (std::size_t r = 0; r < n; ++r)
      if (frames.valid[r]) {
        ++framed;
        if (!(cloud_median > 0.0))
          framed_scale.push_back(frames.scale[r]);
      }
    if (framed < 2 * k_min)
      break;
    const double median = cloud_median > 0.0 ? cloud_median : medianOf(framed_scale);
    const double sparse = stray_sparse_spacing * median;
    std::size_t found = 0;
#pragma omp parallel for num_threads(threads) schedule(static, 1024) reduction(+ : found)
    for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(n); ++r) {
      if (!frames.valid[r] || (judged && !(*judged)[static_cast<std::size_t>(r)]))
        continue;
      const double h = frames.scale[r];
      bool is_stray = h > sparse && frames.curvature[r] > stray_variation;
      if (!is_stray) {
        const std::size_t begin = neighbours.offsets[r];
        const std::size_t all = neighbours.count(r);
        const std::size_t k = scale.h_neighbours > 0 ? std::min(all, scale.h_neighbours) : all;
        // h over stray_spacing_jump times the median of the framed nearest' H_p, counted: the
        // median (the m/2-th smallest) is below h / jump exactly when more than m/2 of them are
        // (an nth_element a row was most of this pass: 0.15 s at 1M points, 0.04 s counted).
        std::size_t m = 0, below = 0;
        for (std::size_t j = begin; j < begin + k && m < 64; ++j) {
          const index_t q = neighbours.indices[j];
          const bool framed = frames.valid[q] != 0;
          m += framed ? 1 : 0;
          below += framed && h > stray_spacing_jump * static_cast<double>(frames.scale[q]) ? 1 : 0;
        }
        is_stray = m >= 2 && below > m / 2;
      }
      stray[r] = is_stray ? 1 : 0;
      found += is_stray ? 1 : 0;
    }
    // Decided on the round's frames as they came in, then marked: any order, any thread count.
    for (std::size_t r = 0; r < n; ++r)
      if (stray[r]) {
        markInvalid(r, frames);
        frames.stray[r] = 1;
        stray[r] = 0;
      }
    count += found;
    if (found == 0)
      break;
  }
  return count;
}

void
checkGivenNormalSigns(const PointRows& points,
                      const NeighbourTable& neighbours,
                      const FrameScale& scale,
                      const Eigen::Vector3f& viewpoint,
                      thread_count threads,
                      LocalFrames& frames)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = frames.size();
  // Facing the viewpoint, and the origin: PCL's NormalEstimation turns them towards (0, 0, 0)
  // unless told otherwise, whatever the cloud's sensor origin.
  std::size_t pairs = 0, opposite = 0, given = 0, facing = 0, facing_origin = 0;
#pragma omp parallel for num_threads(threads) schedule(static, 1024)                               \
  reduction(+ : pairs, opposite, given, facing, facing_origin)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(n); ++r) {
    if (!frames.valid[r] || !frames.oriented[r])
      continue;
    ++given;
    facing += frames.alpha3[r].dot(viewpoint - points.xyz[r]) >= 0.f ? 1 : 0;
    facing_origin += frames.alpha3[r].dot(points.xyz[r]) <= 0.f ? 1 : 0;
    const std::size_t begin = neighbours.offsets[r];
    const std::size_t all = neighbours.count(r);
    const std::size_t k = scale.h_neighbours > 0 ? std::min(all, scale.h_neighbours) : all;
    for (std::size_t j = begin; j < begin + k; ++j) {
      const index_t q = neighbours.indices[j];
      if (!frames.valid[q] || !frames.oriented[q])
        continue;
      ++pairs;
      opposite += frames.alpha3[r].dot(frames.alpha3[q]) < 0.f ? 1 : 0;
    }
  }
  frames.given_pairs = pairs;
  frames.given_opposite = opposite;
  const double share = pairs > 0 ? static_cast<double>(opposite) / static_cast<double>(pairs) : 0.0;
  const double most = viewpoint_turned_share * static_cast<double>(given);
  const bool turned = given > 0 && (static_cast<double>(facing) >= most ||
                                    static_cast<double>(facing_origin) >= most);
  if (share >= random_signs_share || (turned && share >= turned_opposite_share)) {
    frames.given_signs_dropped = true;
    std::fill(frames.oriented.begin(), frames.oriented.end(), std::uint8_t{ 0 });
  }
}

void
Links::resize(std::size_t n)
{
  resizeLarge(left, n);
  resizeLarge(right, n);
  resizeLarge(up, n);
  resizeLarge(down, n);
  std::iota(left.begin(), left.end(), 0);
  std::iota(right.begin(), right.end(), 0);
  std::iota(up.begin(), up.end(), 0);
  std::iota(down.begin(), down.end(), 0);
}

namespace {

/** The best candidate so far on one half-line: the lowest (key, lateral, row) wins. */
struct HalfLineBest
{
  index_t row = -1;
  float key = std::numeric_limits<float>::infinity();
  float lateral = std::numeric_limits<float>::infinity();

  /** A NaN key never wins (a candidate outside the cone, offered without a branch). */
  void offer(index_t q, float k, float lat)
  {
    // Without short circuits: the outcomes are random, and branches on them mispredict.
    const bool better =
      (k < key) | ((k == key) & ((lat < lateral) | ((lat == lateral) & (q < row))));
    row = better ? q : row;
    key = better ? k : key;
    lateral = better ? lat : lateral;
  }
};

} // namespace

namespace {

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

/**
 * Connectivity of one point (§3.1.3) with its current frame. Candidates are the valid neighbours
 * within link_radius_factor * H_p; those in the cone of alpha1 (inCone) are ordered along it: Left
 * takes the negative side, Right the positive one; Up/Down likewise along alpha2. Ties go to the
 * point nearer the line, then to the lower node. `out` is Right, Left, Up, Down (p itself where
 * there is none).
 */
void
oneSidedLinks(std::size_t p,
              const ArraysView& view,
              const NeighbourTable& neighbours,
              const LocalFrames& frames,
              const LinkParams& params,
              index_t (&out)[4])
{
  const index_t self = static_cast<index_t>(p);
  std::fill(out, out + 4, self);
  if (!frames.valid[p])
    return;
  const Eigen::Vector3f origin = view.xyz(self);
  const Eigen::Vector3f a1 = view.a1(self);
  const Eigen::Vector3f a2 = view.a2(self);
  const float reach = params.link_radius_factor * frames.scale[p];
  const float reach2 = reach * reach;
  const bool nearest = params.rule == LinkRule::nearest_in_cone;
  const float lw = params.lateral_weight;

  HalfLineBest left, right, up, down;
  for (std::size_t j = neighbours.offsets[p]; j < neighbours.offsets[p + 1]; ++j) {
    const float d2 = neighbours.sqr_distances[j];
    if (d2 > reach2)
      break; // sorted by distance
    const index_t q = neighbours.indices[j];
    if (!(d2 > 0.f) || !view.valid(q))
      continue;
    const Eigen::Vector3f d = view.xyz(q) - origin;
    const float a = d.dot(a1);
    const float b = d.dot(a2);
    if (inCone(a, b))
      (a < 0.f ? left : right).offer(q, nearest ? d2 + lw * b * b : std::abs(a), std::abs(b));
    if (inCone(b, a))
      (b < 0.f ? down : up).offer(q, nearest ? d2 + lw * a * a : std::abs(b), std::abs(a));
  }
  const HalfLineBest* best[4] = { &right, &left, &up, &down };
  for (int s = 0; s < 4; ++s)
    if (best[s]->row >= 0)
      out[s] = best[s]->row;
}

/**
 * Connectivity of one point (§3.1.3) with its current frame, into `links` (oneSidedLinks).
 */
void
linkPoint(std::size_t p,
          const ArraysView& view,
          const NeighbourTable& neighbours,
          const LocalFrames& frames,
          const LinkParams& params,
          Links& links)
{
  index_t out[4];
  oneSidedLinks(p, view, neighbours, frames, params, out);
  links.right[p] = out[0];
  links.left[p] = out[1];
  links.up[p] = out[2];
  links.down[p] = out[3];
}

} // namespace

std::vector<index_t>
seededPermutation(std::size_t n, std::uint64_t seed)
{
  std::vector<index_t> order;
  resizeLarge(order, n);
  std::iota(order.begin(), order.end(), 0);
  std::uint64_t state = seed;
  auto next = [&state]() { // SplitMix64: fixed output on every platform
    std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  };
  for (std::size_t i = n; i > 1; --i)
    std::swap(order[i - 1], order[next() % i]);
  return order;
}

namespace {

/**
 * Reorients the frame of k after the processed point h (Alg. 1 line 15). With a direction field
 * k keeps its own axis (§6: "omit the alignment of local frames"), or with a free arm the arm of
 * its cross nearest h's; only the sign comes from h.
 */
void
reorient(std::size_t k, std::size_t h, LocalFrames& frames)
{
  const Eigen::Vector3f n = frames.alpha3[k];
  Eigen::Vector3f a1 = frames.alpha1[k];
  if (frames.field) {
    if (frames.free_arm[k]) {
      const Eigen::Vector3f other = n.cross(a1);
      if (std::abs(other.dot(frames.alpha1[h])) > std::abs(a1.dot(frames.alpha1[h]))) {
        a1 = other;
        std::swap(frames.k1[k], frames.k2[k]);
      }
      frames.free_arm[k] = 0;
    }
  }
  else {
    // Below this length the projection of alpha1_h is too short to carry a direction (alpha1_h
    // stands within 15 degrees of k's normal): k keeps its own axis.
    constexpr float degenerate = 0.25f;
    const Eigen::Vector3f new1 = tangentPart(frames.alpha1[h], n);
    if (new1.norm() >= degenerate)
      a1 = new1.normalized();
  }
  if (a1.dot(frames.alpha1[h]) < 0.f)
    a1 = -a1;
  // Gram-Schmidt of the projected alpha2_h against a1 within the plane is +-(n x a1).
  Eigen::Vector3f a2 = n.cross(a1).normalized();
  const bool flip = a2.dot(frames.alpha2[h]) < 0.f;
  if (flip)
    a2 = -a2;
  frames.alpha1[k] = a1;
  frames.alpha2[k] = a2;
  if (flip && !frames.oriented[k]) {
    frames.alpha3[k] = -n; // keep the frame right-handed
    if (frames.field) {
      frames.k1[k] = -frames.k1[k]; // curvatures are signed against the normal
      frames.k2[k] = -frames.k2[k];
    }
  }
}

} // namespace

namespace {

/** Which of p's slots a neighbour could fill mutually. */
enum MutualSide : std::uint8_t {
  not_mutual = 0,
  right_side = 1, ///< q is p's Right and p is q's Left
  left_side = 2,
  up_side = 3,
  down_side = 4
};

/** How many candidates of each side are kept per point for the matching (see mutualLinks). */
constexpr std::size_t kept_per_side = 6;

/** A candidate for a mutual link: its cost and its offset in p's table row. */
struct Candidate
{
  float cost;
  std::uint32_t offset;
  bool operator<(const Candidate& o) const
  {
    return cost < o.cost || (cost == o.cost && offset < o.offset);
  }
};

/**
 * Calls take(side, candidate) for p's candidates for mutual links: the neighbours q that lie in
 * one of p's cones (those of linkPoint, within p's reach) with p in the opposite cone of q; the
 * cost is linkPoint's (|d|^2 plus the lateral term). Sides are MutualSide values; every other
 * neighbour within reach comes with not_mutual (so that a caller need not branch on it).
 */
template<typename Take>
void
forEachMutualCandidate(std::size_t p,
                       const ArraysView& view,
                       const NeighbourTable& neighbours,
                       const LocalFrames& frames,
                       const LinkParams& params,
                       Take&& take)
{
  const auto self = static_cast<index_t>(p);
  if (!frames.valid[p])
    return;
  const float reach = params.link_radius_factor * frames.scale[p];
  const float reach2 = reach * reach;
  const float lw = params.lateral_weight;
  const std::size_t first = neighbours.offsets[p], last = neighbours.offsets[p + 1];
  const Eigen::Vector3f origin = view.xyz(self);
  const Eigen::Vector3f a1 = view.a1(self);
  const Eigen::Vector3f a2 = view.a2(self);
  for (std::size_t j = first; j < last; ++j) {
    const float d2 = neighbours.sqr_distances[j];
    if (d2 > reach2)
      break; // sorted by distance
    const index_t q = neighbours.indices[j];
    if (!(d2 > 0.f) || !view.valid(q))
      continue;
    const Eigen::Vector3f d = view.xyz(q) - origin;
    const float a = d.dot(a1), b = d.dot(a2);
    const bool cone_a = inCone(a, b), cone_b = inCone(b, a);
    const float aq = d.dot(view.a1(q)), bq = d.dot(view.a2(q));
    const auto offset = static_cast<std::uint32_t>(j - first);
    // The cones of linkPoint, seen from p and from q (p must lie on q's opposite side). Written
    // without short circuits: the outcomes are random, and branches on them mispredict.
    const bool lr = cone_a & inCone(aq, bq) & ((a > 0.f) == (aq > 0.f));
    const bool ud = !lr & cone_b & inCone(bq, aq) & ((b > 0.f) == (bq > 0.f));
    const int side = lr * (right_side + (a < 0.f)) + ud * (up_side + (b < 0.f));
    const float lateral = lr ? b : a;
    take(side, Candidate{ d2 + lw * lateral * lateral, offset });
  }
}

#if defined(__SSE2__)
/**
 * What the candidates loop reads of a row, in one place: its position, then its alpha1 and alpha2
 * as pairs of components (x of both, y of both, z of both), NaN for a row without a frame.
 */
struct LinkRow
{
  float xyz[4];
  float pairs[6];
};

/** The rows of forEachMutualCandidateSse. */
std::vector<LinkRow>
linkRows(const ArraysView& view, thread_count threads)
{
  std::vector<LinkRow> rows;
  resizeLarge(rows, view.points.size());
  const float nan = std::numeric_limits<float>::quiet_NaN();
#pragma omp parallel for num_threads(threads) schedule(static, 4096)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(rows.size()); ++r) {
    const auto q = static_cast<index_t>(r);
    LinkRow& row = rows[r];
    const Eigen::Vector3f& x = view.xyz(q);
    row.xyz[0] = x[0], row.xyz[1] = x[1], row.xyz[2] = x[2], row.xyz[3] = 0.f;
    const bool valid = view.valid(q);
    for (int c = 0; c < 3; ++c) {
      row.pairs[2 * c] = valid ? view.a1(q)[c] : nan;
      row.pairs[2 * c + 1] = valid ? view.a2(q)[c] : nan;
    }
  }
  return rows;
}

/**
 * Side and lateral term of every outcome of the four cone tests and four signs of
 * forEachMutualCandidateSse: bits 0-2 the MutualSide, bit 3 set where the lateral offset is b.
 */
struct SideTable
{
  std::uint8_t entry[256] = {};
  constexpr SideTable()
  {
    for (int i = 0; i < 256; ++i) {
      const auto bit = [i](int b) { return (i >> b & 1) != 0; };
      // Cones of a (on b), b (on a), aq (on bq), bq (on aq); then the signs of a, b, aq, bq. A
      // cone holds only where its value is not zero, so there a sign bit is "below zero".
      const bool lr = bit(0) && bit(2) && bit(4) == bit(6);
      const bool ud = !lr && bit(1) && bit(3) && bit(5) == bit(7);
      const int side = lr ? right_side + bit(4) : ud ? up_side + bit(5) : not_mutual;
      entry[i] = static_cast<std::uint8_t>(side | (lr ? 8 : 0));
    }
  }
};

/** Made when compiled: no guard for a first use in the candidates loop, one table for all. */
constexpr SideTable side_table{};

/**
 * forEachMutualCandidate over LinkRows, the four projections of an offset (on p's alpha1 and
 * alpha2, on q's) in one SSE register and the outcome of the cone tests from a table: the same
 * sides and the same costs to the bit (the same products, summed in Eigen's order x + (y + z)),
 * with a side-0 key for the neighbours forEachMutualCandidate skips (invalid ones, duplicates of
 * p). The scalar version took about 100 instructions per neighbour.
 */
template<typename Take>
void
forEachMutualCandidateSse(std::size_t p,
                          const std::vector<LinkRow>& rows,
                          const NeighbourTable& neighbours,
                          const LinkParams& params,
                          float scale,
                          Take&& take)
{
  const float reach = params.link_radius_factor * scale;
  const float reach2 = reach * reach;
  const __m128 lw = _mm_set1_ps(params.lateral_weight);
  const __m128 zero = _mm_setzero_ps();
  const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
  const LinkRow& me = rows[p];
  const __m128 origin = _mm_loadu_ps(me.xyz);
  // Lanes 0 and 1 of each column: p's alpha1 and alpha2 component; lanes 2 and 3 come from q.
  const __m128 px = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs));
  const __m128 py = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs + 2));
  const __m128 pz = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs + 4));
  const std::size_t first = neighbours.offsets[p], last = neighbours.offsets[p + 1];
  alignas(16) float lateral[4];
  for (std::size_t j = first; j < last; ++j) {
    const float d2 = neighbours.sqr_distances[j];
    if (d2 > reach2)
      break; // sorted by distance
    const LinkRow& row = rows[neighbours.indices[j]];
    const __m128 d = _mm_sub_ps(_mm_loadu_ps(row.xyz), origin);
    const __m128 cx = _mm_loadh_pi(px, reinterpret_cast<const __m64*>(row.pairs));
    const __m128 cy = _mm_loadh_pi(py, reinterpret_cast<const __m64*>(row.pairs + 2));
    const __m128 cz = _mm_loadh_pi(pz, reinterpret_cast<const __m64*>(row.pairs + 4));
    const __m128 dx = _mm_shuffle_ps(d, d, _MM_SHUFFLE(0, 0, 0, 0));
    const __m128 dy = _mm_shuffle_ps(d, d, _MM_SHUFFLE(1, 1, 1, 1));
    const __m128 dz = _mm_shuffle_ps(d, d, _MM_SHUFFLE(2, 2, 2, 2));
    // a, b, aq, bq
    const __m128 v =
      _mm_add_ps(_mm_mul_ps(dx, cx), _mm_add_ps(_mm_mul_ps(dy, cy), _mm_mul_ps(dz, cz)));
    const __m128 mag = _mm_and_ps(v, abs_mask);
    const __m128 across = _mm_shuffle_ps(mag, mag, _MM_SHUFFLE(2, 3, 0, 1));
    int cones = _mm_movemask_ps(_mm_and_ps(_mm_cmpge_ps(mag, across), _mm_cmpneq_ps(v, zero)));
    cones &= -static_cast<int>(d2 > 0.f);
    const std::uint8_t e = side_table.entry[cones | _mm_movemask_ps(v) << 4];
    _mm_store_ps(lateral, _mm_mul_ps(_mm_mul_ps(lw, v), v));
    take(e & 7, Candidate{ d2 + lateral[e >> 3], static_cast<std::uint32_t>(j - first) });
  }
}

/**
 * oneSidedLinks over LinkRows, the four half-lines (Right, Left, Up, Down) in the lanes of one
 * register: each neighbour is offered to all four, with a NaN cost (never better) where it lies
 * outside a half-line's cone. The same links: the same costs to the bit, the same order of
 * offers, HalfLineBest's comparison lane by lane.
 */
void
oneSidedLinksSse(std::size_t p,
                 const std::vector<LinkRow>& rows,
                 const NeighbourTable& neighbours,
                 const LocalFrames& frames,
                 const LinkParams& params,
                 index_t (&out)[4])
{
  const index_t self = static_cast<index_t>(p);
  std::fill(out, out + 4, self);
  if (!frames.valid[p])
    return;
  const float reach = params.link_radius_factor * frames.scale[p];
  const float reach2 = reach * reach;
  const bool nearest = params.rule == LinkRule::nearest_in_cone;
  const __m128 lw = _mm_set1_ps(params.lateral_weight);
  const __m128 zero = _mm_setzero_ps();
  const __m128 nan = _mm_set1_ps(std::numeric_limits<float>::quiet_NaN());
  const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
  // Lanes Right and Up take the positive side of their axis, Left and Down the negative one.
  const __m128 positive = _mm_castsi128_ps(_mm_set_epi32(0, -1, 0, -1));
  const LinkRow& me = rows[p];
  const __m128 origin = _mm_loadu_ps(me.xyz);
  const __m128 px = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs));
  const __m128 py = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs + 2));
  const __m128 pz = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs + 4));
  __m128 key = _mm_set1_ps(std::numeric_limits<float>::infinity());
  __m128 lateral = key;
  __m128i row = _mm_set1_epi32(-1);
  for (std::size_t j = neighbours.offsets[p]; j < neighbours.offsets[p + 1]; ++j) {
    const float d2 = neighbours.sqr_distances[j];
    if (d2 > reach2)
      break; // sorted by distance
    const index_t q = neighbours.indices[j];
    const LinkRow& other = rows[q];
    const __m128 d = _mm_sub_ps(_mm_loadu_ps(other.xyz), origin);
    const __m128 dx = _mm_shuffle_ps(d, d, _MM_SHUFFLE(0, 0, 0, 0));
    const __m128 dy = _mm_shuffle_ps(d, d, _MM_SHUFFLE(1, 1, 1, 1));
    const __m128 dz = _mm_shuffle_ps(d, d, _MM_SHUFFLE(2, 2, 2, 2));
    // a, b, 0, 0
    const __m128 v =
      _mm_add_ps(_mm_mul_ps(dx, px), _mm_add_ps(_mm_mul_ps(dy, py), _mm_mul_ps(dz, pz)));
    const __m128 mag = _mm_and_ps(v, abs_mask);
    const __m128 cone = _mm_and_ps(
      _mm_cmpge_ps(mag, _mm_shuffle_ps(mag, mag, _MM_SHUFFLE(2, 3, 0, 1))), _mm_cmpneq_ps(v, zero));
    // Per half-line: its axis's cone, on its side (a value in a cone is not zero, so its sign
    // bit is "below zero"); q valid and not at p.
    const __m128 negative = _mm_castsi128_ps(_mm_srai_epi32(_mm_castps_si128(v), 31));
    __m128 in =
      _mm_and_ps(_mm_shuffle_ps(cone, cone, _MM_SHUFFLE(1, 1, 0, 0)),
                 _mm_xor_ps(_mm_shuffle_ps(negative, negative, _MM_SHUFFLE(1, 1, 0, 0)), positive));
    in = d2 > 0.f && frames.valid[q] ? in : zero;
    // Right/Left: cost d2 + lw b^2 (or |a|), lateral |b|; Up/Down: d2 + lw a^2 (or |b|), |a|.
    const __m128 term = _mm_mul_ps(_mm_mul_ps(lw, v), v);
    const __m128 cost =
      nearest ? _mm_add_ps(_mm_set1_ps(d2), _mm_shuffle_ps(term, term, _MM_SHUFFLE(0, 0, 1, 1)))
              : _mm_shuffle_ps(mag, mag, _MM_SHUFFLE(1, 1, 0, 0));
    const __m128 lat = _mm_shuffle_ps(mag, mag, _MM_SHUFFLE(0, 0, 1, 1));
    const __m128 k = _mm_or_ps(_mm_and_ps(in, cost), _mm_andnot_ps(in, nan));
    const __m128i qv = _mm_set1_epi32(q);
    const __m128 better =
      _mm_or_ps(_mm_cmplt_ps(k, key),
                _mm_and_ps(_mm_cmpeq_ps(k, key),
                           _mm_or_ps(_mm_cmplt_ps(lat, lateral),
                                     _mm_and_ps(_mm_cmpeq_ps(lat, lateral),
                                                _mm_castsi128_ps(_mm_cmplt_epi32(qv, row))))));
    key = _mm_or_ps(_mm_and_ps(better, k), _mm_andnot_ps(better, key));
    lateral = _mm_or_ps(_mm_and_ps(better, lat), _mm_andnot_ps(better, lateral));
    const __m128i take = _mm_castps_si128(better);
    row = _mm_or_si128(_mm_and_si128(take, qv), _mm_andnot_si128(take, row));
  }
  alignas(16) index_t best[4];
  _mm_store_si128(reinterpret_cast<__m128i*>(best), row);
  for (int s = 0; s < 4; ++s)
    if (best[s] >= 0)
      out[s] = best[s];
}
#endif

/**
 * The candidates of each side of one point as sortable keys: the cost's bits (non-negative floats
 * order as their bits) then the row offset, Candidate's order. Appended without a branch (the
 * sides come at random: an insertion per candidate into a sorted list mispredicted, and was 30%
 * of a run's time at 1M points); row 0 takes the not_mutual ones and is never read.
 */
struct SideCandidates
{
  static constexpr std::size_t most = 256; ///< rows longer than 255 are not kept (see below)
  std::uint64_t key[5][most];
  std::uint32_t count[5];

  /**
   * Fills the sides with row p's candidates (a row of at most 255). The five counts live in one
   * register, a byte each, while the row is walked: kept in `count`, each key's index was a load
   * of the count the previous key had just stored (most keys are not_mutual), a stall per key.
   */
  template<typename ForEach>
  void fill(ForEach&& forEach)
  {
    std::uint64_t packed = 0;
    forEach([&](int side, const Candidate& c) {
      std::uint32_t bits;
      std::memcpy(&bits, &c.cost, sizeof bits);
      const unsigned shift = 8u * static_cast<unsigned>(side);
      key[side][packed >> shift & 0xff] = static_cast<std::uint64_t>(bits) << 32 | c.offset;
      packed += std::uint64_t{ 1 } << shift;
    });
    for (unsigned s = 0; s < 5; ++s)
      count[s] = static_cast<std::uint32_t>(packed >> (8u * s) & 0xff);
  }
  /** The cheapest kept_per_side of side s (1-4) at its front, cheapest first. */
  void sortFront(int s)
  {
    // Each key passes through a sorted front of fixed length (a loop of known trip count): an
    // insertion sort of the whole side, whose exits mispredict at every key, took 0.17-0.2 s of
    // this pass at 1M points; the front about 0.1 s. The keys past the front are never needed
    // in order (the matching lists the side again where all its front is taken).
    std::uint64_t front[kept_per_side];
    std::fill(front, front + kept_per_side, ~std::uint64_t{ 0 });
    std::uint64_t* k = key[s];
    // Each exchange without a branch: GCC made some of std::min's and std::max's branches,
    // which mispredicted about once a key (cachegrind: 21 mispredictions a point in this pass,
    // 7.5 after). Two conditional moves on x86-64 (the lesser stays, the greater goes on; the
    // operands early-clobbered, as `lesser` is written before `f` is read); elsewhere masks
    // (the same exchange, twice the instructions).
    for (std::uint32_t j = 0; j < count[s]; ++j) {
      std::uint64_t x = k[j];
      for (std::size_t i = 0; i < kept_per_side; ++i) {
        const std::uint64_t f = front[i];
#if defined(__GNUC__) && defined(__x86_64__)
        std::uint64_t lesser = f;
        asm("cmpq %[f], %[x]\n\t"
            "cmovbq %[x], %[lesser]\n\t"
            "cmovbq %[f], %[x]"
            : [lesser] "+&r"(lesser), [x] "+&r"(x)
            : [f] "r"(f)
            : "cc");
        front[i] = lesser;
#else
        const std::uint64_t swap = (f ^ x) & (std::uint64_t{ 0 } - std::uint64_t{ x < f });
        front[i] = f ^ swap; // the lesser
        x ^= swap;           // the greater goes on
#endif
      }
    }
    std::copy(front, front + kept_per_side, k);
  }
};

/**
 * Links that are mutual where they can be (LinkParams::mutual_links): each point in spatial order
 * takes, for each of its four slots still empty, the cheapest candidate (forEachMutualCandidate)
 * whose opposite slot is still empty, so that p's Right is q exactly when q's Left is p. Slots
 * left empty keep the one-sided link of linkPoint. The sides are independent (a neighbour lies on
 * one side, and each side reads and sets its own bits), so each side walks its own list: the best
 * few of each side are found in parallel, and a side whose few are all taken while more exist
 * lists the rest then (rare). The matching is one serial pass in a fixed order, so the result does
 * not depend on the thread count. With `one_sided_rest` the slots left without a mate are given
 * their one-sided link (oneSidedLinks) afterwards, in parallel, for the points that have such a
 * slot; otherwise they keep what `links` held (Alg. 1's links).
 */
void
mutualLinks(const PointRows& points,
            const NeighbourTable& neighbours,
            const LocalFrames& frames,
            const LinkParams& params,
            thread_count threads,
            bool one_sided_rest,
            Links& links,
            const std::vector<FixedLink>& fixed)
{
  const std::size_t n = frames.size();
  const ArraysView view{ points, frames };
  constexpr std::size_t per_point = 4 * kept_per_side;
  std::vector<std::uint8_t> offsets; // per point and side, the kept candidates' row offsets
  resizeLarge(offsets, per_point * n);
  std::vector<std::uint8_t> counts; // per point and side: count, bit 7 set where truncated
  assignLarge(counts, 4 * n, 0);
#if defined(__SSE2__)
  const bool sse = !portable_link_loops.load();
  const std::vector<LinkRow> link_rows = sse ? linkRows(view, threads) : std::vector<LinkRow>();
#endif
  // The best few candidates of each side of a row.
  const auto candidates = [&](std::size_t p, SideCandidates& sides) {
    // Offsets must fit a byte; a longer row (a radius search) marks every side truncated, and
    // the matching lists those sides in full.
    if (!frames.valid[p])
      return;
    const bool long_row = neighbours.count(p) > 255;
    if (long_row)
      std::fill(sides.count, sides.count + 5, 0u);
    else
      sides.fill([&](auto&& take) {
#if defined(__SSE2__)
        if (sse) {
          forEachMutualCandidateSse(p, link_rows, neighbours, params, frames.scale[p], take);
          return;
        }
#endif
        forEachMutualCandidate(p, view, neighbours, frames, params, take);
      });
    for (int s = 0; s < 4; ++s) {
      sides.sortFront(s + 1);
      const std::uint32_t found = sides.count[s + 1];
      const std::size_t kept = std::min<std::size_t>(found, kept_per_side);
      for (std::size_t i = 0; i < kept; ++i)
        offsets[per_point * p + kept_per_side * s + i] =
          static_cast<std::uint8_t>(sides.key[s + 1][i]);
      counts[4 * p + s] =
        static_cast<std::uint8_t>(kept | ((found > kept_per_side || long_row) ? 0x80 : 0));
    }
  };

  // Slot s of p (right, left, up, down) is matched when bit s of matched[p] is set; its link is
  // then the mate, otherwise the one-sided link.
  std::vector<index_t>* slot[4] = { &links.right, &links.left, &links.up, &links.down };
  std::vector<std::uint8_t> matched;
  assignLarge(matched, n, 0);
  const int opposite[4] = { 1, 0, 3, 2 };
  std::vector<const FixedLink*> elsewhere;
  for (const FixedLink& f : fixed) {
    const int o = opposite[f.slot];
    if (f.q < 0) { // taken by a mate elsewhere: not matched here, but not free
      matched[f.p] |= static_cast<std::uint8_t>(1 << f.slot);
      elsewhere.push_back(&f);
      continue;
    }
    if ((matched[f.p] >> f.slot & 1) || (matched[f.q] >> o & 1))
      continue;
    matched[f.p] |= static_cast<std::uint8_t>(1 << f.slot);
    matched[f.q] |= static_cast<std::uint8_t>(1 << o);
    (*slot[f.slot])[f.p] = f.q;
    (*slot[o])[f.q] = f.p;
  }
  // Row p's empty slots, each with the cheapest candidate whose opposite slot is free.
  std::vector<Candidate> all;
  const auto match = [&](std::size_t p) {
    const std::size_t first = neighbours.offsets[p];
    for (int s = 0; s < 4; ++s) {
      if (matched[p] >> s & 1)
        continue;
      const int o = opposite[s];
      auto tryMate = [&](std::uint32_t offset) {
        const index_t q = neighbours.indices[first + offset];
        if (matched[q] >> o & 1)
          return false;
        matched[p] |= static_cast<std::uint8_t>(1 << s);
        matched[q] |= static_cast<std::uint8_t>(1 << o);
        (*slot[s])[p] = q;
        (*slot[o])[q] = static_cast<index_t>(p);
        return true;
      };
      const std::uint8_t c = counts[4 * p + s];
      const std::size_t kept = c & 0x7f;
      bool done = false;
      for (std::size_t i = 0; i < kept && !done; ++i)
        done = tryMate(offsets[per_point * p + kept_per_side * s + i]);
      if (done || !(c & 0x80))
        continue;
      // All kept ones are taken and more exist: the side's whole list, past the kept ones.
      all.clear();
      const auto onSide = [&](int side, Candidate x) {
        if (side - 1 == s)
          all.push_back(x);
      };
#if defined(__SSE2__)
      if (sse)
        forEachMutualCandidateSse(p, link_rows, neighbours, params, frames.scale[p], onSide);
      else
#endif
        forEachMutualCandidate(p, view, neighbours, frames, params, onSide);
      std::sort(all.begin(), all.end());
      for (std::size_t i = kept; i < all.size() && !done; ++i)
        done = tryMate(all[i].offset);
    }
  };

  // The candidates in chunks of rows, on every thread, and the matching, serial in row order, on
  // thread 0 as the chunks come in (it computes chunks too while the next one to match is not
  // done): the matching overlaps the candidates instead of following them. Which thread computes
  // which chunk does not matter, so the links are the same for any thread count.
  constexpr std::size_t chunk_rows = 4096;
  const std::size_t chunks = (n + chunk_rows - 1) / chunk_rows;
  std::unique_ptr<std::atomic<bool>[]> computed(new std::atomic<bool>[chunks]);
  for (std::size_t c = 0; c < chunks; ++c)
    computed[c].store(false, std::memory_order_relaxed);
  std::atomic<std::size_t> next_chunk{ 0 };
  all.reserve(256);
  std::exception_ptr failed; // an allocation failure of the matching, rethrown after the threads
#pragma omp parallel num_threads(threads)
  {
    std::unique_ptr<SideCandidates> sides(new SideCandidates);
    // Computes the next chunk nobody has taken; false when none is left.
    const auto computeOne = [&]() {
      const std::size_t c = next_chunk.fetch_add(1, std::memory_order_relaxed);
      if (c >= chunks)
        return false;
      for (std::size_t p = c * chunk_rows; p < std::min(n, (c + 1) * chunk_rows); ++p)
        candidates(p, *sides);
      computed[c].store(true, std::memory_order_release);
      return true;
    };
    if (omp_get_thread_num() == 0)
      try {
        for (std::size_t c = 0; c < chunks; ++c) {
          while (!computed[c].load(std::memory_order_acquire))
            if (!computeOne())
              std::this_thread::yield(); // chunk c is being computed elsewhere
          for (std::size_t p = c * chunk_rows; p < std::min(n, (c + 1) * chunk_rows); ++p)
            match(p);
        }
      } catch (...) {
        failed = std::current_exception();
      }
    else
      while (computeOne()) {
      }
  }
  if (failed)
    std::rethrow_exception(failed);
  if (!one_sided_rest)
    return;
  // The slots left without a mate take the one-sided link, in parallel and only where needed
  // (the points with all four slots matched, 78% of 1M random points, skip a second pass over
  // the row).
  auto oneSided = [&](std::size_t p, std::uint8_t mated) {
    index_t out[4];
#if defined(__SSE2__)
    if (sse)
      oneSidedLinksSse(p, link_rows, neighbours, frames, params, out);
    else
#endif
      oneSidedLinks(p, view, neighbours, frames, params, out);
    for (int s = 0; s < 4; ++s)
      if (!(mated >> s & 1))
        (*slot[s])[p] = out[s];
  };
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1024)
  for (std::ptrdiff_t p = 0; p < static_cast<std::ptrdiff_t>(n); ++p)
    if (frames.valid[p] && matched[p] != 0xf)
      oneSided(p, matched[p]);
  for (const FixedLink* f : elsewhere)
    oneSided(f->p, static_cast<std::uint8_t>(~(1u << f->slot)));
}

} // namespace

namespace {

/**
 * Alg. 1 along the `spread` nearest neighbours: breadth first from the preset rows (in the order
 * given), then from seeds in a pseudo-random order, each row reached taking its frame from the
 * row it was reached from (reorient). A row's frame depends only on its own and on that parent's
 * final frame, and a parent comes before its children in the walk's order. So one thread walks,
 * recording only the order and each row's parent, and another follows behind it turning the
 * frames in that order: the same frames as turning them during the walk, to the bit, whatever
 * runs when (on one thread, the walk then the turning).
 */
void
alignAlongNearest(const NeighbourTable& neighbours,
                  LocalFrames& frames,
                  std::size_t spread,
                  const std::vector<index_t>& preset,
                  std::uint64_t seed,
                  std::vector<std::uint8_t>& unprocessed,
                  thread_count threads)
{
  const std::size_t n = frames.size();
  detail::UninitialisedVector<index_t> order, parent; // every row at most once
  resizeLarge(order, n);
  resizeLarge(parent, n);
  // Allocated here, not on the walking thread: nothing below allocates, so nothing throws there.
  const std::vector<index_t> seeds = seededPermutation(n, seed);
  std::atomic<std::size_t> published{ 0 }; // order[0, published) may be turned
  std::atomic<bool> walked{ false };
  const auto walkAll = [&]() {
    std::size_t size = 0;
    // The walk visits rows in breadth-first order, all over memory, and would wait on each
    // row's neighbours: their offsets are fetched 16 rows ahead, the neighbours themselves 8.
    const auto walk = [&](std::size_t head) {
      for (; head < size; ++head) {
#if defined(__GNUC__)
        if (head + 16 < size)
          __builtin_prefetch(neighbours.offsets.data() + order[head + 16]);
        if (head + 8 < size)
          __builtin_prefetch(neighbours.indices.data() + neighbours.offsets[order[head + 8]]);
#endif
        const index_t h = order[head];
        const std::size_t first = neighbours.offsets[h];
        const std::size_t last = std::min(neighbours.offsets[h + 1], first + spread);
        for (std::size_t j = first; j < last; ++j) {
          const index_t k = neighbours.indices[j];
          if (!unprocessed[k])
            continue;
          unprocessed[k] = 0;
          parent[k] = h;
          order[size++] = k;
        }
        if ((head & 255) == 0)
          published.store(size, std::memory_order_release);
      }
    };
    const auto start = [&](index_t r) { // a row that keeps its frame: preset, or a seed
      unprocessed[r] = 0;
      parent[r] = -1;
      order[size++] = r;
    };
    // Frames already aligned (a neighbouring tile's) are one front that the others continue.
    for (const index_t p : preset)
      if (unprocessed[p])
        start(p);
    walk(0);
    for (const index_t r : seeds)
      if (unprocessed[r]) {
        const std::size_t head = size;
        start(r);
        walk(head);
      }
    published.store(size, std::memory_order_release);
    walked.store(true, std::memory_order_release);
  };
  const auto turnAll = [&]() {
    std::size_t i = 0;
    for (;;) {
      const bool last = walked.load(std::memory_order_acquire);
      const std::size_t end = published.load(std::memory_order_acquire);
      for (; i < end; ++i) {
        const index_t k = order[i];
        if (parent[k] >= 0)
          reorient(k, parent[k], frames);
      }
      if (last)
        return;
      std::this_thread::yield();
    }
  };
  if (threads < 2) {
    walkAll();
    turnAll();
    return;
  }
#pragma omp parallel num_threads(2)
  {
    if (omp_get_num_threads() < 2) {
      walkAll();
      turnAll();
    }
    else if (omp_get_thread_num() == 0)
      walkAll();
    else
      turnAll();
  }
}

} // namespace

Links
alignFramesAndLink(const PointRows& points,
                   const NeighbourTable& neighbours,
                   LocalFrames& frames,
                   const LinkParams& params,
                   thread_count threads,
                   const std::vector<index_t>& preset,
                   const std::vector<FixedLink>& fixed)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = frames.size();
  Links links;
  links.resize(n);
  // Links from final frames, for all points in parallel (one-sided, then mutual).
  auto linkAll = [&]() {
    if (params.mutual_links) {
      mutualLinks(points, neighbours, frames, params, threads, true, links, fixed);
      return;
    }
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
    for (std::ptrdiff_t p = 0; p < static_cast<std::ptrdiff_t>(n); ++p)
      linkPoint(p, ArraysView{ points, frames }, neighbours, frames, params, links);
  };
  if (!params.align) {
    linkAll();
    return links;
  }

  std::vector<std::uint8_t> unprocessed(frames.valid);
  std::vector<index_t> queue;
  reserveLarge(queue, n);
  const std::size_t spread = static_cast<std::size_t>(std::max(0, params.alignment_neighbours));
  if (spread > 0) {
    alignAlongNearest(neighbours, frames, spread, preset, params.seed, unprocessed, threads);
    linkAll();
    return links;
  }
  const ArraysView live{ points, frames };
  // The paper's Alg. 1, breadth first from what the queue holds: h's links from its frame as it
  // is reached (lines 7-10), then its Up, Down, Left and Right (one serial pass).
  auto drain = [&]() {
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const index_t h = queue[head];
      linkPoint(h, live, neighbours, frames, params, links);
      for (const index_t k : { links.up[h], links.down[h], links.left[h], links.right[h] }) {
        if (!unprocessed[k])
          continue;
        unprocessed[k] = 0;
        reorient(k, h, frames);
        queue.push_back(k);
      }
    }
  };
  // Frames already aligned (a neighbouring tile's) are one front that the others continue.
  queue.clear();
  for (const index_t p : preset)
    if (unprocessed[p]) {
      unprocessed[p] = 0;
      queue.push_back(p);
    }
  drain();
  for (const index_t seed : seededPermutation(n, params.seed)) {
    if (!unprocessed[seed])
      continue;
    unprocessed[seed] = 0;
    queue.clear();
    queue.push_back(seed);
    drain();
  }
  if (params.mutual_links)
    mutualLinks(points, neighbours, frames, params, threads, false, links, fixed);
  return links;
}

void
orientTowardsViewpoint(const PointRows& points,
                       const Eigen::Vector3f& viewpoint,
                       LocalFrames& frames,
                       Links& links)
{
  for (std::size_t r = 0; r < frames.size(); ++r) {
    if (!frames.valid[r] || frames.oriented[r])
      continue;
    frames.oriented[r] = 1;
    if (frames.alpha3[r].dot(viewpoint - points.xyz[r]) >= 0.f)
      continue;
    frames.alpha3[r] = -frames.alpha3[r];
    frames.alpha2[r] = -frames.alpha2[r];
    frames.k1[r] = -frames.k1[r]; // signed against the normal
    frames.k2[r] = -frames.k2[r];
    std::swap(links.up[r], links.down[r]);
  }
}

} // namespace detail
} // namespace pcl_ribbons
