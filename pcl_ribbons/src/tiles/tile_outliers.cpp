// --remove-outliers from tiles (docs/design.md, "Tiles"): a pass of its own finds each point's
// mean distance to its k nearest tile by tile, with a halo, and the whole cloud's mean and
// standard deviation of those; the run proper then reads the source with the outliers' rows not
// finite, so that every phase after sees the cloud one piece filters.
#include "tiled_run.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>

#include <pcl_ribbons/outliers.h>

#include "estimation/grid_knn.h"
#include "estimation/stages.h"

namespace pcl_ribbons {
namespace tiles {

namespace {

/** The mean distance to a row's neighbours, summed nearest first as statisticalOutliers does. */
template<typename SquaredDistances>
double
meanDistance(const SquaredDistances& d, std::size_t from, std::size_t to)
{
  double sum = 0.0;
  for (std::size_t j = from; j < to; ++j)
    sum += std::sqrt(static_cast<double>(d[j]));
  return sum / static_cast<double>(to - from);
}

/** The source with some rows not finite: the run after the outlier pass reads it. */
class RowsLeftOut : public PointSource
{
public:
  RowsLeftOut(PointSource& s, const std::vector<bool>& out)
    : s_(s)
    , out_(out)
  {
  }
  std::uint64_t rows() const override { return s_.rows(); }
  void rewind() override
  {
    s_.rewind();
    next_ = 0;
  }
  void seek(std::uint64_t row) override
  {
    s_.seek(row);
    next_ = std::min(row, rows()); // as the sources clamp
  }
  std::size_t read(float* xyz, std::size_t max) override
  {
    return readWithVectors(xyz, nullptr, nullptr, max);
  }
  bool hasNormals() const override { return s_.hasNormals(); }
  bool hasDirections() const override { return s_.hasDirections(); }
  std::size_t readWithVectors(float* xyz,
                              float* normals,
                              float* directions,
                              std::size_t max) override
  {
    const std::size_t n = s_.readWithVectors(xyz, normals, directions, max);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (std::size_t i = 0; i < n; ++i)
      if (next_ + i < out_.size() && out_[next_ + i])
        xyz[3 * i] = xyz[3 * i + 1] = xyz[3 * i + 2] = nan;
    next_ += n;
    return n;
  }
  Eigen::Vector3f sensorOrigin() const override { return s_.sensorOrigin(); }
  Eigen::Vector3f sensorAxis() const override { return s_.sensorAxis(); }
  Eigen::Vector3d origin() const override { return s_.origin(); }

private:
  PointSource& s_;
  const std::vector<bool>& out_;
  std::uint64_t next_ = 0;
};

/** The writer of the outlier pass, which writes nothing. */
struct NoRows : TiledRibbonWriter
{
  void begin(std::uint64_t, std::uint64_t) override {}
  void frames(const FrameRow*, std::size_t) override {}
  void ribbon(RibbonDirection, const index_t*, std::size_t) override {}
  void commit() override {}
};

} // namespace

/**
 * The outlier pass: the points binned and made nodes as the run makes them (a point's copies
 * one node), then the rule over the nodes: one tile runs statisticalOutliers itself, as one
 * piece does; more search tile by tile.
 */
OutlierRows
TiledRun::findOutliers()
{
  readBounds();
  binPoints();
  makeTiles();
  makeNodes();
  prepareLookups();
  return outlierRows(one_tile_ ? onePieceOutliers() : tiledOutliers());
}

/** One tile: statisticalOutliers over the points in the order of their first rows (one piece's). */
std::vector<std::uint8_t>
TiledRun::onePieceOutliers() const
{
  std::vector<std::uint32_t> by_row(n_);
  std::iota(by_row.begin(), by_row.end(), 0u);
  std::sort(by_row.begin(), by_row.end(), [&](std::uint32_t a, std::uint32_t b) {
    return row_of_[a] < row_of_[b];
  });
  std::vector<Eigen::Vector3f> xyz(n_);
  for (std::size_t i = 0; i < n_; ++i)
    xyz[i] = whole_.xyz[by_row[i]];
  const std::vector<std::uint8_t> in_row_order =
    statisticalOutliers(xyz, est_.k, params_.remove_outliers, static_cast<thread_count>(threads_));
  std::vector<std::uint8_t> outlier(n_, 0);
  for (std::size_t i = 0; i < n_; ++i)
    outlier[by_row[i]] = in_row_order[i];
  return outlier;
}

/**
 * The rule's limit, the cloud's mean plus remove_outliers standard deviations, from every tile's
 * sums added in tile order; NaN (no outlier) under two means, as statisticalOutliers.
 */
double
TiledRun::outlierLimit(const std::vector<TileSums>& every) const
{
  std::vector<TileSums> in_order(tiles_.size());
  for (const TileSums& s : every)
    in_order[s.tile] = s;
  double sum = 0.0, sum2 = 0.0;
  std::uint64_t counted = 0;
  for (const TileSums& s : in_order) {
    sum += s.sum;
    sum2 += s.sum2;
    counted += s.counted;
  }
  if (counted < 2)
    return std::numeric_limits<double>::quiet_NaN();
  const double c = static_cast<double>(counted);
  const double sigma = std::sqrt(std::max(0.0, (sum2 - sum * sum / c) / (c - 1.0)));
  return sum / c + params_.remove_outliers * sigma;
}

/**
 * Tiles: each node's mean distance to its k nearest (outlierMeans), each tile's sums of them, the
 * cloud's sums in tile order (the same in any number of processes: each does its share of the
 * tiles and the sums are exchanged), then each process's outliers exchanged. 1 per outlier node.
 */
std::vector<std::uint8_t>
TiledRun::tiledOutliers()
{
  const int ranks = params_.exchange ? params_.exchange->size() : 1;
  const int rank = params_.exchange ? params_.exchange->rank() : 0;
  std::vector<std::size_t> mine; // this process's tiles
  for (std::size_t ti = 0; ti < tiles_.size(); ++ti)
    if (static_cast<int>(ti % std::size_t(ranks)) == rank)
      mine.push_back(ti);
  std::vector<double> mean(n_, std::numeric_limits<double>::quiet_NaN()); // NaN: no neighbour
  std::vector<TileSums> sums;
  for (const std::size_t ti : mine) {
    outlierMeans(ti, mean);
    TileSums s;
    s.tile = ti;
    for (std::size_t node = tiles_[ti].first; node < tiles_[ti].first + tiles_[ti].count; ++node)
      if (mean[node] >= 0.0) {
        s.sum += mean[node];
        s.sum2 += mean[node] * mean[node];
        ++s.counted;
      }
    sums.push_back(s);
    report_("finding outliers", double(ti + 1) / double(tiles_.size()));
  }
  const double limit = outlierLimit(gathered(sums, params_.exchange));
  std::vector<std::uint32_t> found;
  for (const std::size_t ti : mine)
    for (std::size_t node = tiles_[ti].first; node < tiles_[ti].first + tiles_[ti].count; ++node)
      if (mean[node] > limit)
        found.push_back(static_cast<std::uint32_t>(node));
  std::vector<std::uint8_t> outlier(n_, 0);
  for (const std::uint32_t node : gathered(found, params_.exchange))
    outlier[node] = 1;
  return outlier;
}

/**
 * Tile ti's nodes' mean distances to their k nearest into `mean`: the core searched with a halo
 * widened until the core's neighbours are exact, as a tile's neighbour stage does (loadHalo), a
 * few far rows searched on their own in the whole cloud. Distances round as one piece's (the
 * search is centred on the whole cloud), so each mean is the one piece's, to the bit.
 */
void
TiledRun::outlierMeans(std::size_t ti, std::vector<double>& mean)
{
  const Tile& tile = tiles_[ti];
  const std::size_t core = tile.count;
  const Eigen::Vector3d tlo = grid_.tileLo(tile.cell);
  const Eigen::Vector3d thi = tlo + Eigen::Vector3d::Constant(grid_.size);
  const double reach = tileReach(ti);
  double h = reach > 0 ? 3.0 * reach : grid_.size / 8;
  const double h_cap = 2.0 * grid_.size;
  detail::PointRows rows;
  detail::NeighbourTable table;
  std::vector<std::size_t> inexact;
  for (;;) {
    const Eigen::Vector3d blo = tlo - Eigen::Vector3d::Constant(h);
    const Eigen::Vector3d bhi = thi + Eigen::Vector3d::Constant(h);
    rows.xyz.assign(whole_.xyz.begin() + tile.first, whole_.xyz.begin() + tile.first + core);
    eachNodeAround(tile, h, blo, bhi, [&](std::size_t node, const Tile&) {
      rows.xyz.push_back(whole_.xyz[node]);
    });
    rows.finite.assign(rows.xyz.size(), 1);
    detail::NeighbourQuery query{ static_cast<int>(ask_), 0.0 };
    query.centre = &centre_;
    table = detail::searchNeighbours(rows, query, threads_);
    inexact.clear();
    double worst = 0;
    for (std::size_t r = 0; r < core && rows.size() < usable_; ++r) {
      const double far = farIfCut(table, rows, r, blo, bhi);
      if (far >= 0.0) {
        inexact.push_back(r);
        worst = std::max(worst, far);
      }
    }
    if (inexact.empty() || h >= h_cap || inexact.size() <= few_inexact(core))
      break;
    h = std::min(h_cap, std::max(2.0 * h, std::isfinite(worst) ? 1.01 * worst : h_cap));
  }
  for (std::size_t r = 0; r < core; ++r)
    if (table.count(r) > 0)
      mean[tile.first + r] =
        meanDistance(table.sqr_distances, table.offsets[r], table.offsets[r + 1]);
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 1)
  for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(inexact.size()); ++i) {
    const std::size_t r = inexact[static_cast<std::size_t>(i)];
    const double start =
      table.count(r) > 0 ? std::sqrt(double(table.sqr_distances[table.offsets[r + 1] - 1])) : reach;
    std::vector<float> d;
    for (const auto& [d2, q] : nearestInWhole(tile.first + r, start, ask_))
      d.push_back(d2);
    mean[tile.first + r] =
      d.empty() ? std::numeric_limits<double>::quiet_NaN() : meanDistance(d, 0, d.size());
  }
}

/** The rows of the outlier nodes and of their copies, and the bounds of the points left. */
OutlierRows
TiledRun::outlierRows(const std::vector<std::uint8_t>& outlier) const
{
  OutlierRows o;
  o.row.assign(result_.rows, false);
  SourceBounds& b = o.kept;
  b.rows = result_.rows;
  b.lo.setConstant(std::numeric_limits<double>::infinity());
  b.hi.setConstant(-std::numeric_limits<double>::infinity());
  for (std::size_t node = 0; node < n_; ++node) {
    if (outlier[node]) {
      o.row[static_cast<std::size_t>(row_of_[node])] = true;
      ++o.count;
      continue;
    }
    ++b.usable;
    b.lo = b.lo.cwiseMin(whole_.xyz[node].cast<double>());
    b.hi = b.hi.cwiseMax(whole_.xyz[node].cast<double>());
  }
  for (const auto& [node, row] : copies_) {
    if (outlier[node]) {
      o.row[row] = true;
      ++o.count;
    }
    else
      ++b.usable;
  }
  return o;
}

TiledResult
runWithoutOutliers(PointSource& source, const TiledParams& params, TiledRibbonWriter& writer)
{
  const auto t0 = std::chrono::steady_clock::now();
  // The pass searches the rule's k nearest only, and reads no normals nor directions.
  TiledParams rule = params;
  rule.estimation.k = params.outlier_k > 0 ? params.outlier_k : params.estimation.k;
  rule.estimation.wide_k = 0;
  rule.estimation.radius = 0.0;
  rule.estimation.use_input_normals = false;
  rule.estimation.field = DirectionField::paper;
  NoRows none;
  const OutlierRows out = TiledRun(source, rule, none).findOutliers();
  const double pass = seconds(t0);
  RowsLeftOut filtered(source, out.row);
  TiledParams rest = params;
  rest.bounds = &out.kept;
  TiledResult r = TiledRun(filtered, rest, writer).run();
  r.outliers = out.count;
  r.seconds_estimation += pass; // its time the estimation's, as in one piece
  return r;
}

} // namespace tiles
} // namespace pcl_ribbons
