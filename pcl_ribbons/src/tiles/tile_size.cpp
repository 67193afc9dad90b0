// The tiles' size from the memory there is, and the source's bounds (docs/design.md, "Tiles").
#include <pcl_ribbons/tiled_ribbons.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include "estimation/stages.h"

#include "tile_records.h"

namespace pcl_ribbons {
namespace tiles {

SourceBounds
scanBounds(PointSource& source, TileExchange* exchange)
{
  constexpr std::size_t block = std::size_t{ 1 } << 16;
  std::vector<float> xyz(3 * block);
  RangeReader rows(source, ownRows(source, exchange));
  SourceBounds b;
  b.lo.setConstant(std::numeric_limits<double>::infinity());
  b.hi.setConstant(-std::numeric_limits<double>::infinity());
  for (std::size_t n; (n = rows.read(xyz.data(), nullptr, nullptr, block)) > 0;) {
    for (std::size_t i = 0; i < n; ++i) {
      const float* p = &xyz[3 * i];
      if (!detail::usablePoint(p[0], p[1], p[2]))
        continue;
      ++b.usable;
      for (int a = 0; a < 3; ++a) {
        b.lo[a] = std::min(b.lo[a], double(p[a]));
        b.hi[a] = std::max(b.hi[a], double(p[a]));
      }
    }
    b.rows += n;
  }
  if (!exchange || exchange->size() <= 1)
    return b;
  // The processes' bounds: counts added, boxes joined (the same in any order); sent as plain
  // numbers (an Eigen vector is not trivially copyable).
  struct Box
  {
    std::uint64_t rows, usable;
    double lo[3], hi[3];
  };
  const Box mine{ b.rows, b.usable, { b.lo[0], b.lo[1], b.lo[2] }, { b.hi[0], b.hi[1], b.hi[2] } };
  SourceBounds all;
  all.lo = b.lo;
  all.hi = b.hi;
  for (const Box& r : gathered(std::vector<Box>{ mine }, exchange)) {
    all.rows += r.rows;
    all.usable += r.usable;
    for (int a = 0; a < 3; ++a) {
      all.lo[a] = std::min(all.lo[a], r.lo[a]);
      all.hi[a] = std::max(all.hi[a], r.hi[a]);
    }
  }
  return all;
}

} // namespace tiles

using tiles::gathered;
using tiles::RangeReader;
using tiles::scanBounds;

RowRange
rowsOfRank(std::uint64_t rows, int rank, int ranks)
{
  if (ranks <= 1)
    return { 0, rows };
  // rows * rank / ranks without overflow for any 64-bit row count.
  const auto at = [&](int r) {
    const std::uint64_t k = static_cast<std::uint64_t>(r), n = static_cast<std::uint64_t>(ranks);
    return rows / n * k + rows % n * k / n;
  };
  return { at(rank), at(rank + 1) - at(rank) };
}

SourceBounds
sourceBounds(PointSource& source, TileExchange* exchange)
{
  return scanBounds(source, exchange);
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
  // At most a quarter of the tiles a run may have (from 23 ranks on).
  return ranks > 1 ? std::min(32 * std::size_t(ranks) * std::size_t(ranks), tiles::max_tiles / 4)
                   : 1;
}

double
automaticTileSize(PointSource& source,
                  double memory_bytes,
                  SourceBounds& bounds,
                  std::size_t min_tiles,
                  TileExchange* exchange)
{
  bounds = scanBounds(source, exchange);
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
  const double memory_points = (memory_bytes - whole) / per_tile_point;
  const double extent = std::max((hi - lo).maxCoeff(), 1e-30);
  const std::size_t wanted =
    std::max<std::size_t>(1, std::min<std::uint64_t>(min_tiles, usable / min_tiles_points));
  if (memory_points >= double(usable) && wanted == 1)
    return extent * (1.0 + 1e-6); // one tile
  const double budget_points = std::min(memory_points, double(max_automatic_tile_points));
  constexpr int cells = 128;
  const double cell = extent / cells * (1.0 + 1e-9);
  std::vector<std::uint32_t> hist(std::size_t(cells) * cells * cells, 0);
  constexpr std::size_t block = std::size_t{ 1 } << 16;
  std::vector<float> xyz(3 * block);
  RangeReader rows(source, tiles::ownRows(source, exchange));
  for (std::size_t n; (n = rows.read(xyz.data(), nullptr, nullptr, block)) > 0;)
    for (std::size_t i = 0; i < n; ++i) {
      const float* p = &xyz[3 * i];
      if (!detail::usablePoint(p[0], p[1], p[2]))
        continue;
      int c[3];
      for (int a = 0; a < 3; ++a)
        c[a] = std::clamp(static_cast<int>((p[a] - lo[a]) / cell), 0, cells - 1);
      ++hist[(std::size_t(c[2]) * cells + c[1]) * cells + c[0]];
    }
  if (exchange && exchange->size() > 1) {
    // Every process's counts added, sent as (cell, count) of its cells holding points.
    std::vector<std::array<std::uint32_t, 2>> mine;
    for (std::size_t c = 0; c < hist.size(); ++c)
      if (hist[c] > 0)
        mine.push_back({ static_cast<std::uint32_t>(c), hist[c] });
    std::fill(hist.begin(), hist.end(), 0);
    for (const auto& [c, count] : gathered(mine, exchange))
      hist[c] += count;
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
