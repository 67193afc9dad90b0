/**
 * \file grid_knn.h
 * \brief Internal: the exact k-nearest search of searchNeighbours on a uniform grid of cells
 * (docs/design.md, "k-NN"). Not part of the product's API.
 */
#pragma once

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include <pcl_ribbons/types.h>

namespace pcl_ribbons {
namespace detail {

/**
 * \brief Spreads the low 21 bits of x so that two zero bits separate each (one axis of a 63-bit
 * Morton key).
 */
inline std::uint64_t
spreadBits(std::uint64_t x)
{
  x &= 0x1fffffULL;
  x = (x | x << 32) & 0x1f00000000ffffULL;
  x = (x | x << 16) & 0x1f0000ff0000ffULL;
  x = (x | x << 8) & 0x100f00f00f00f00fULL;
  x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
  x = (x | x << 2) & 0x1249249249249249ULL;
  return x;
}

/** \brief Where gridNearest puts each row it answers. */
class KnnRowSink
{
public:
  virtual ~KnnRowSink() = default;
  /**
   * Row `row`'s `count` nearest (itself included), by distance then lower index: indices into
   * the data and squared distances. Called from several threads, once per row, for distinct rows.
   */
  virtual void write(std::uint32_t row,
                     const std::uint32_t* indices,
                     const float* sqr_distances,
                     std::size_t count) = 0;
};

/** \brief A row the grid left to the kd-tree, with an upper bound on its ask-th nearest distance.
 */
struct HardRow
{
  std::uint32_t row;
  float bound; ///< squared; std::numeric_limits<float>::max() where none is known
};

/**
 * \brief The `ask` nearest of each of the `m` points of `xyz` (x y z floats, row after row)
 * among the same points, by distance then lower index, the point itself included.
 *
 * The points are binned in cubic cells about as wide as the distance to the ask-th nearest, and
 * each row compares itself with the points of its own and the 26 cells around it. A row is
 * answered where its ask-th nearest is closer than any point outside those cells can be (so the
 * answer is exact); the others (sparse places, cells crowded by duplicates) are returned in
 * `hard`, sorted by row, for the caller to search otherwise. Returns false, answering nothing,
 * where a grid does not suit the cloud (few points, a zero or astronomically large extent
 * against the spacing). The answer does not depend on `threads`.
 */
bool gridNearest(const float* xyz,
                 std::size_t m,
                 std::size_t ask,
                 int threads,
                 KnnRowSink& sink,
                 std::vector<HardRow>& hard);

/**
 * \brief The typical distance from a point of `xyz` (m points) to its ask-th nearest (the
 * upper quartile over a sample; what gridNearest sizes its cells by); 0 where there are too few
 * points to tell.
 */
double typicalReach(const float* xyz, std::size_t m, std::size_t ask);

/**
 * \brief For tests: the grid's distance and counting loops compiled for the baseline CPU
 * instead of their AVX2 versions (used where the CPU has AVX2). Both give the same table to the
 * bit. Set it between searches, not during one.
 */
PCL_RIBBONS_EXPORT void useBaselineKnnLoops(bool baseline);

} // namespace detail
} // namespace pcl_ribbons
