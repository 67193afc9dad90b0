// The tiles' size from the memory there is, and the source's bounds (docs/design.md, "Tiles").
#include <pcl_ribbons/tiled_ribbons.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "estimation/stages.h"

#include "tile_records.h"

namespace pcl_ribbons {
namespace tiles {

void
scanBounds(PointSource& source,
           std::uint64_t& rows,
           std::uint64_t& usable,
           Eigen::Vector3d& lo,
           Eigen::Vector3d& hi)
{
  constexpr std::size_t block = std::size_t{ 1 } << 16;
  std::vector<float> xyz(3 * block);
  source.rewind();
  lo.setConstant(std::numeric_limits<double>::infinity());
  hi.setConstant(-std::numeric_limits<double>::infinity());
  rows = usable = 0;
  for (std::size_t n; (n = source.read(xyz.data(), block)) > 0;) {
    for (std::size_t i = 0; i < n; ++i) {
      const float* p = &xyz[3 * i];
      if (!detail::usablePoint(p[0], p[1], p[2]))
        continue;
      ++usable;
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], double(p[a]));
        hi[a] = std::max(hi[a], double(p[a]));
      }
    }
    rows += n;
  }
}

} // namespace tiles

using tiles::scanBounds;

SourceBounds
sourceBounds(PointSource& source)
{
  SourceBounds bounds;
  scanBounds(source, bounds.rows, bounds.usable, bounds.lo, bounds.hi);
  return bounds;
}

double
automaticTileSize(PointSource& source, double memory_bytes)
{
  SourceBounds bounds;
  return automaticTileSize(source, memory_bytes, bounds);
}

double
automaticTileSize(PointSource& source, double memory_bytes, SourceBounds& bounds)
{
  return automaticTileSize(source, memory_bytes, bounds, 1);
}

std::size_t
minTilesForRanks(int ranks)
{
  return ranks > 1 ? 16 * std::size_t(ranks) * std::size_t(ranks) : 1;
}

double
automaticTileSize(PointSource& source,
                  double memory_bytes,
                  SourceBounds& bounds,
                  std::size_t min_tiles)
{
  scanBounds(source, bounds.rows, bounds.usable, bounds.lo, bounds.hi);
  const std::uint64_t usable = bounds.usable;
  const Eigen::Vector3d& lo = bounds.lo;
  const Eigen::Vector3d& hi = bounds.hi;
  if (usable == 0)
    return 0.0;
  // While tiles are estimated the whole cloud keeps positions, rows, links, flags and H_p; a tile
  // needs a fixed number of bytes for each point of it and its halo (both chosen as measured, with
  // a margin: docs/tuning.md).
  const double whole = 40.0 * double(usable);
  const double per_tile_point = 650.0;
  const double budget_points = (memory_bytes - whole) / per_tile_point;
  const double extent = std::max((hi - lo).maxCoeff(), 1e-30);
  const std::size_t wanted =
    std::max<std::size_t>(1, std::min<std::uint64_t>(min_tiles, usable / min_tiles_points));
  if (budget_points >= double(usable) && wanted == 1)
    return extent * (1.0 + 1e-6); // one tile
  constexpr int cells = 128;
  const double cell = extent / cells * (1.0 + 1e-9);
  std::vector<std::uint32_t> hist(std::size_t(cells) * cells * cells, 0);
  constexpr std::size_t block = std::size_t{ 1 } << 16;
  std::vector<float> xyz(3 * block);
  source.rewind();
  for (std::size_t n; (n = source.read(xyz.data(), block)) > 0;)
    for (std::size_t i = 0; i < n; ++i) {
      const float* p = &xyz[3 * i];
      if (!detail::usablePoint(p[0], p[1], p[2]))
        continue;
      int c[3];
      for (int a = 0; a < 3; ++a)
        c[a] = std::clamp(static_cast<int>((p[a] - lo[a]) / cell), 0, cells - 1);
      ++hist[(std::size_t(c[2]) * cells + c[1]) * cells + c[0]];
    }
  for (int s = cells; s >= 1; --s) {
    const int t = (cells + s - 1) / s;
    std::vector<std::uint64_t> count(std::size_t(t) * t * t, 0);
    for (int z = 0; z < cells; ++z)
      for (int y = 0; y < cells; ++y)
        for (int x = 0; x < cells; ++x)
          count[(std::size_t(z / s) * t + y / s) * t + x / s] +=
            hist[(std::size_t(z) * cells + y) * cells + x];
    const auto tiles = static_cast<std::size_t>(
      std::count_if(count.begin(), count.end(), [](std::uint64_t c) { return c > 0; }));
    if (double(*std::max_element(count.begin(), count.end())) <= std::max(budget_points, 0.0) &&
        tiles >= wanted)
      return s * cell;
  }
  // The densest cell alone is over the budget, or the points fill fewer cells than the tiles
  // wanted: the smallest tiles the grid gives.
  return cell;
}

} // namespace pcl_ribbons
