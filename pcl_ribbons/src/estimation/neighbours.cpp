// Stage "neighbours": the k nearest (or all within a radius) of every node, in one parallel pass.
#include "stages.h"
#include "grid_knn.h"
#include <pcl_ribbons/detail/large_buffers.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <vector>

#include "float_points.h"

#include <flann/flann.hpp>

namespace pcl_ribbons {
namespace detail {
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

/**
 * At most this many distances for the grid's leftover rows by brute force, else a tree (speed
 * only); chosen as measured: docs/tuning.md.
 */
constexpr std::size_t brute_force_comparisons = std::size_t{ 1 } << 28;

/** Rows a k-NN chunk holds: its first row's search starts cold (see treeRows). */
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

/** Points a kd-tree leaf holds (speed only); chosen as measured: docs/tuning.md. */
constexpr std::size_t kd_leaf_size = 48;

/**
 * The rows of a k-nearest table as they are answered, in the data's order: row i's nearest with
 * the query itself dropped (by identity, so its duplicates stay) at i * keep, how many in found[i].
 */
struct TableRows : KnnRowSink
{
  TableRows(NeighbourTable& table_in,
            const std::vector<index_t>& data_to_row_in,
            std::size_t keep_in,
            int threads)
    : table(table_in)
    , data_to_row(data_to_row_in)
    , keep(keep_in)
  {
    assignLarge(found, data_to_row_in.size(), 0u, threads);
  }

  NeighbourTable& table;
  const std::vector<index_t>& data_to_row;
  std::size_t keep;
  std::vector<std::uint32_t> found;

  void writeRow(std::size_t i, const std::uint32_t* idx, const float* dst, std::size_t count)
  {
    found[i] = static_cast<std::uint32_t>(copyWithoutSelf(static_cast<index_t>(i),
                                                          idx,
                                                          dst,
                                                          count,
                                                          keep,
                                                          data_to_row,
                                                          table.indices.data() + i * keep,
                                                          table.sqr_distances.data() + i * keep));
  }
  void write(std::uint32_t row,
             const std::uint32_t* idx,
             const float* dst,
             std::size_t count) override
  {
    writeRow(row, idx, dst, count);
  }
};

/**
 * The finite rows (`data_to_row`, in row order) and a copy of them centred on `query.centre` or
 * else on the middle of their box, x y z floats, row after row; no copy for fewer than two rows.
 */
void
centredCopy(const PointRows& points,
            const NeighbourQuery& query,
            int threads,
            std::vector<index_t>& data_to_row,
            std::vector<float>& data)
{
  const std::size_t n = points.size();
  reserveLarge(data_to_row, n);
  touchPages(data_to_row.data(), data_to_row.capacity() * sizeof(index_t), threads);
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
    return;
  const Eigen::Vector3f centre = query.centre ? *query.centre : Eigen::Vector3f(0.5f * (lo + hi));
  resizeLarge(data, 3 * m, threads);
  for (std::size_t i = 0; i < m; ++i) {
    const Eigen::Vector3f q = points.xyz[data_to_row[i]] - centre;
    data[3 * i] = q.x();
    data[3 * i + 1] = q.y();
    data[3 * i + 2] = q.z();
  }
}

/**
 * The grid's leftover rows (far outliers), each compared with every point: fewer distances than
 * building a tree over the whole cloud for them.
 */
void
bruteForceRows(const std::vector<float>& data,
               std::size_t m,
               std::size_t ask,
               const std::vector<HardRow>& hard,
               int threads,
               TableRows& rows)
{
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
      rows.writeRow(i, result.indices(), result.distances(), result.size());
    }
  }
}

/**
 * Rows by nanoflann's kd-tree over the centred copy: the grid's leftover rows where `gridded`,
 * else every row.
 */
void
treeRows(const std::vector<float>& data,
         std::size_t m,
         std::size_t ask,
         bool gridded,
         const std::vector<HardRow>& hard,
         int threads,
         TableRows& table_rows)
{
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
      table_rows.writeRow(i, result.indices(), result.distances(), result.size());
    }
  }
}

/**
 * The table's rows packed (rows with empty slots, from extreme coordinates, closed up front to
 * back) and its offsets, the non-finite rows given none.
 */
void
packRows(const TableRows& rows, std::size_t m, NeighbourTable& table)
{
  const std::size_t keep = rows.keep;
  const std::vector<std::uint32_t>& found = rows.found;
  bool short_rows = false;
  for (std::size_t i = 0; i < m; ++i)
    short_rows = short_rows || found[i] < keep;
  if (short_rows) {
    // Rows with empty slots (extreme coordinates): close the gaps, front to back.
    std::size_t at = 0;
    for (std::size_t i = 0; i < m; ++i) {
      std::copy_n(table.indices.data() + i * keep, found[i], table.indices.data() + at);
      std::copy_n(table.sqr_distances.data() + i * keep, found[i], table.sqr_distances.data() + at);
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
    table.offsets[rows.data_to_row[i] + 1] = found[i];
  std::partial_sum(table.offsets.begin(), table.offsets.end(), table.offsets.begin());
}

/**
 * The k nearest of every row. Most rows are answered on a grid of cells (gridNearest); the rest,
 * and every row where a grid does not suit the cloud, by nanoflann's kd-tree over the centred
 * copy. Either way each row's answer is exact, ties to the lower index, and the query itself is
 * dropped (by identity, so its duplicates stay) as the row is written to the table; the table
 * does not depend on the thread count.
 */
void
nearestRows(const NeighbourQuery& query,
            const std::vector<index_t>& data_to_row,
            const std::vector<float>& data,
            int threads,
            NeighbourTable& table)
{
  const std::size_t m = data_to_row.size();
  const std::size_t keep = std::min<std::size_t>(static_cast<std::size_t>(query.k), m - 1);
  const std::size_t ask = keep + 1;
  resizeLarge(table.indices, m * keep);
  resizeLarge(table.sqr_distances, m * keep);
  TableRows rows(table, data_to_row, keep, threads);
  std::vector<HardRow> hard;
  const bool gridded =
    query.method == KnnMethod::grid && gridNearest(data.data(), m, ask, threads, rows, hard);
  // A few rows left (far outliers): by brute force, under brute_force_comparisons distances.
  if (gridded && !hard.empty() && hard.size() * m <= brute_force_comparisons) {
    bruteForceRows(data, m, ask, hard, threads, rows);
    hard.clear();
  }
  if (!gridded || !hard.empty())
    treeRows(data, m, ask, gridded, hard, threads, rows);
  packRows(rows, m, table);
}

/** All rows within query.radius of every row, by FLANN's kd-tree over the centred copy. */
void
radiusRows(const NeighbourQuery& query,
           const std::vector<index_t>& data_to_row,
           std::vector<float>& data,
           int threads,
           NeighbourTable& table)
{
  const std::size_t m = data_to_row.size();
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
}

} // namespace

NeighbourTable
searchNeighbours(const PointRows& points, const NeighbourQuery& query, thread_count threads)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = points.size();
  NeighbourTable table;
  const int nt = static_cast<int>(threads);
  assignLarge(table.offsets, n + 1, std::size_t{ 0 }, nt);
  // The tree and the queries share one centred copy of the finite rows, in row order.
  std::vector<index_t> data_to_row;
  std::vector<float> data;
  centredCopy(points, query, nt, data_to_row, data);
  if (data_to_row.size() < 2)
    return table;
  if (query.k > 0)
    nearestRows(query, data_to_row, data, static_cast<int>(threads), table);
  else
    radiusRows(query, data_to_row, data, static_cast<int>(threads), table);
  return table;
}
} // namespace detail
} // namespace pcl_ribbons
