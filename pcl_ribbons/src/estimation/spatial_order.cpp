// Stage "spatial order": the nodes, the finite points each once, along a Morton curve of their box.
#include "stages.h"
#include "grid_knn.h"
#include "radix_sort.h"
#include <pcl_ribbons/detail/large_buffers.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

namespace pcl_ribbons {
namespace detail {
namespace {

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
             std::vector<Eigen::Vector3f>* xyz_in_order,
             int threads)
{
  if (duplicates)
    duplicates->clear();
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = -lo;
  std::vector<index_t> rows;
  reserveLarge(rows, points.size());
  touchPages(rows.data(), rows.capacity() * sizeof(index_t), threads);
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
  resizeLarge(key, rows.size(), threads);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const Eigen::Vector3f q = (points.xyz[rows[i]] - lo) / extent * cells;
    std::uint64_t code = 0;
    for (int a = 0; a < 3; ++a)
      code |= spreadBits(static_cast<std::uint64_t>(std::min(std::max(q[a], 0.f), cells))) << a;
    key[i] = static_cast<std::uint32_t>(code);
  }
  stableRadixSort(key, rows, 30, 10, threads);
  if (duplicates || xyz_in_order) {
    // The positions in this order, gathered once (the caller's copy, where it asks for one).
    std::vector<Eigen::Vector3f> own;
    std::vector<Eigen::Vector3f>& pos = xyz_in_order ? *xyz_in_order : own;
    resizeLarge(pos, rows.size(), threads);
    for (std::size_t i = 0; i < rows.size(); ++i)
      pos[i] = points.xyz[rows[i]];
    if (duplicates)
      dropDuplicates(key, rows, pos, *duplicates);
  }
  return rows;
}

} // namespace detail
} // namespace pcl_ribbons
