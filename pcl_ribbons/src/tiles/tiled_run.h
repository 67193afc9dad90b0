// Internal to the tiles: one run of computeTiledRibbons (docs/design.md, "Tiles"). Its steps are
// the run's phases: bounds, bins, nodes and rounds, the cloud's samples, the tiles round after
// round (each running the estimation's stage list over its core and halo), linking over the
// whole cloud, the rows written in row order.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <unordered_map>
#include <utility>
#include <vector>

#include <pcl_ribbons/detail/stage_list.h>
#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/tiled_ribbons.h>

#include "tile_records.h"

namespace pcl_ribbons {
namespace detail {
struct GivenSignCounts;
} // namespace detail
namespace tiles {

/** Inexact core rows a tile searches on their own instead of widening its halo for them. */
inline std::size_t
few_inexact(std::size_t core)
{
  return std::max<std::size_t>(256, core / 32);
}

/** (squared distance, node) of a search in the whole cloud. */
using Found = std::vector<std::pair<float, std::uint32_t>>;

/** What a tile's neighbour stage loaded besides its core. */
struct Halo
{
  std::vector<index_t> nodes;          ///< nodes of the halo, after the core's rows
  std::vector<std::uint8_t> from_done; ///< per halo node: its tile is done (final frame)
  std::uint64_t inexact = 0;           ///< core rows whose neighbours are not certain
  std::size_t widenings = 0;
};

/** What the outlier pass found (TiledParams::remove_outliers). */
struct OutlierRows
{
  std::vector<bool> row; ///< per row: taken out
  std::uint64_t count = 0;
  SourceBounds kept; ///< the rows, and the usable points left and their box
};

/** A tile's share of the outlier rule's sums: its nodes' mean distances, in node order. */
struct TileSums
{
  std::uint64_t tile = 0, counted = 0;
  double sum = 0.0, sum2 = 0.0;
};

/** One tile's records on their way to nodes (TiledRun::makeNodes). */
struct OrderedTile
{
  std::vector<BinRecord> recs;
  std::vector<VectorRecord> vecs; ///< the records' given vectors, where binned
  std::vector<std::uint64_t> key;     ///< the records' Morton keys, sorted
  std::vector<std::uint32_t> record;  ///< beside each key: its record
  std::vector<std::uint32_t> first_of; ///< per position in `key`: its point's first copy
  std::size_t kept = 0;                ///< distinct points: the tile's nodes
  std::vector<std::uint32_t> record_of;                       ///< per node: its record
  std::vector<std::pair<std::uint32_t, std::uint32_t>> copies; ///< (node, row) of later rows
};

class TiledRun
{
public:
  TiledRun(PointSource& source, const TiledParams& params, TiledRibbonWriter& writer);
  TiledResult run();
  /** The outlier pass instead of run(): bounds, bins and nodes, then the rule tile by tile. */
  OutlierRows findOutliers();

private:
  // 0. The outlier pass (tile_outliers.cpp).
  std::vector<std::uint8_t> onePieceOutliers() const;
  std::vector<std::uint8_t> tiledOutliers();
  void outlierMeans(std::size_t ti, std::vector<double>& mean);
  double outlierLimit(const std::vector<TileSums>& every) const;
  OutlierRows outlierRows(const std::vector<std::uint8_t>& outlier) const;
  // 1. Bounds and bins.
  void readBounds();
  void binPoints();
  void everyonesTiles();
  // 2. Tiles, their rounds and their nodes.
  void makeTiles();
  template<typename F>
  void eachNeighbour(const Tile& t, std::int64_t reach, F&& f) const;
  template<typename F>
  void eachNodeAround(const Tile& t,
                      double h,
                      const Eigen::Vector3d& blo,
                      const Eigen::Vector3d& bhi,
                      F&& f) const;
  void assignRounds();
  void makeNodes();
  void gatherBatch(std::size_t b0, std::size_t b1, std::vector<OrderedTile>& ordered) const;
  void orderTile(const Tile& t, OrderedTile& o) const;
  void placeTile(Tile& t, OrderedTile& o);
  Eigen::Vector3f givenNormal(std::size_t node) const;
  void countGivenSigns(std::size_t node,
                       const Found& found,
                       std::size_t h_count,
                       detail::GivenSignCounts& c) const;
  void givenVectors(const Tile& tile,
                    const std::vector<index_t>& halo,
                    detail::StageContext& ctx) const;
  // 3. The tiles round after round.
  void prepareLookups();
  void prepareRounds();
  std::size_t tileOfNode(std::size_t node) const;
  double tileReach(std::size_t t);
  Found nearestInWhole(std::size_t node, double radius, std::size_t ask_n) const;
  void sampleCloud();
  double farIfCut(const detail::NeighbourTable& table,
                  const detail::PointRows& rows,
                  std::size_t r,
                  const Eigen::Vector3d& blo,
                  const Eigen::Vector3d& bhi) const;
  detail::NeighbourTable haloSearch(std::size_t ti, detail::StageContext& ctx, Halo& halo);
  double loadHalo(std::size_t ti,
                  detail::StageContext& ctx,
                  Halo& halo,
                  detail::NeighbourTable& table,
                  std::vector<std::size_t>& inexact_rows);
  void searchOwnRows(std::size_t ti,
                     double h,
                     const std::vector<std::size_t>& inexact_rows,
                     detail::StageContext& ctx,
                     Halo& halo,
                     detail::NeighbourTable& table);
  void searchOnTheirOwn(const Tile& tile,
                        std::size_t core,
                        double reach,
                        const std::vector<std::size_t>& few,
                        detail::PointRows& rows,
                        Halo& halo,
                        detail::NeighbourTable& table);
  void finishedFrames(const Tile& tile, const Halo& halo, detail::StageContext& ctx);
  void computeTile(std::size_t ti, std::vector<char>& bytes);
  void appendRecords(std::size_t ti,
                     const detail::StageContext& ctx,
                     const Halo& halo,
                     const std::vector<Claim>& claims,
                     std::vector<char>& bytes) const;
  std::vector<int> roundOwners(std::size_t first, std::size_t last) const;
  void estimateTiles();
  void applyRound(const std::vector<char>& bytes);
  void applyRecords(std::size_t ti, const TileHeader& head, const char* at);
  void applyClaims(const TileHeader& head, const char* at);
  // 4. Ribbons over the whole cloud; 5. the rows and ribbons written.
  void dropLinksToStrays();
  bool linksVElsewhere() const;
  void linkSets(bool u, bool v);
  void gatherV();
  void linkWhole();
  void writeAll();

  PointSource& source_;
  const TiledParams& params_;
  const EstimationParams& est_;
  TiledRibbonWriter& writer_;
  Reporter report_;
  int threads_ = 1;
  std::size_t ask_ = 0; ///< neighbours a search returns
  TiledResult result_;
  std::chrono::steady_clock::time_point t0_;

  std::uint64_t usable_ = 0;
  Eigen::Vector3d lo_, hi_;
  Grid grid_;
  std::unique_ptr<ScratchFile> bins_file_;
  std::unique_ptr<Spill<BinRecord>> bins_;
  /** Given normals and directions: binned beside bins_, then by node (vectorsOfNodes). */
  bool take_normals_ = false, take_directions_ = false;
  std::unique_ptr<ScratchFile> vectors_file_;
  std::unique_ptr<Spill<VectorRecord>> vector_bins_;
  /** The vectors by node (null: none taken), read by the tiles: a tile's core is one range. */
  std::unique_ptr<ScratchFile> node_vectors_;
  std::unordered_map<std::uint64_t, std::size_t> slot_of_; ///< tile key -> bin, in order met
  std::vector<std::uint64_t> slot_key_, slot_count_;

  std::vector<Tile> tiles_;
  std::unordered_map<std::uint64_t, std::size_t> tile_of_; ///< key -> tile
  /** One tile holds the whole cloud: it runs as RibbonEstimation does, the one piece's bytes. */
  bool one_tile_ = false;
  std::size_t n_ = 0; ///< nodes
  RibbonGraph whole_; ///< positions, links, valid, H_p: what the linking and statistics need
  std::vector<index_t> row_of_;
  /** A point's later rows (the same x, y, z): (node, row), by node. */
  std::vector<std::pair<std::uint32_t, std::uint32_t>> copies_;

  Eigen::Vector3f centre_;
  std::unique_ptr<ScratchFile> frames_file_, out_file_;
  static constexpr std::size_t bucket_rows = std::size_t{ 1 } << 20;
  std::size_t buckets_ = 0;
  std::unique_ptr<Spill<OutRecord>> out_;
  std::vector<std::size_t> schedule_;
  std::vector<std::size_t> firsts_;
  /** Each tile's typical distance to its ask-th nearest, made once (-1: not yet). */
  std::vector<double> reach_of_;
  double cloud_median_ = 0.0;
  detail::DepthSteps depth_steps_;
  Eigen::Vector3f sensor_origin_, sensor_axis_;
  bool keeps_output_ = true; ///< rank 0 (or no exchange): the rows, the u-ribbons, the writing
  /** The whole cloud's links, `valid` and H_p: rank 0, and rank 1 where it links the v-ribbons. */
  bool keeps_graph_ = true;
  std::size_t tiles_done_ = 0;
  std::uint64_t two_sampled_ = 0;
  /** The given normals' signs, judged on the cloud's samples: 0 kept, 1 dropped (TileScope). */
  int given_signs_dropped_ = 0;
  std::vector<float> two_apart_; ///< the tiles' two-layer separations, in tile order
  RibbonSet u_, v_;
  /** The final links, kept for the rows once the graph is gone: Left, Right, Up, Down. */
  std::vector<index_t> final_links_[4];
  std::vector<Eigen::Vector3f> final_xyz_; ///< whole_.xyz, kept for the rows after the linking
};

/** f(tile) for the tiles within `reach` cells of t, t itself not. */
template<typename F>
inline void
TiledRun::eachNeighbour(const Tile& t, std::int64_t reach, F&& f) const
{
  const auto c = Grid::coordOf(t.cell);
  for (std::int64_t z = std::max<std::int64_t>(0, c[2] - reach);
       z <= std::min(grid_.dims[2] - 1, c[2] + reach);
       ++z)
    for (std::int64_t y = std::max<std::int64_t>(0, c[1] - reach);
         y <= std::min(grid_.dims[1] - 1, c[1] + reach);
         ++y)
      for (std::int64_t x = std::max<std::int64_t>(0, c[0] - reach);
           x <= std::min(grid_.dims[0] - 1, c[0] + reach);
           ++x) {
        const auto it = tile_of_.find(Grid::key({ x, y, z }));
        if (it != tile_of_.end() && it->second != static_cast<std::size_t>(&t - tiles_.data()))
          f(it->second);
      }
}

/**
 * f(node, tile) for the nodes of the other tiles within [blo, bhi], the box of t's cube h wider
 * each way: a halo.
 */
template<typename F>
inline void
TiledRun::eachNodeAround(const Tile& t,
                         double h,
                         const Eigen::Vector3d& blo,
                         const Eigen::Vector3d& bhi,
                         F&& f) const
{
  const auto tiles_out = static_cast<std::int64_t>(std::ceil(h / grid_.size));
  eachNeighbour(t, tiles_out, [&](std::size_t o) {
    const Tile& other = tiles_[o];
    eachNodeInSubsMeeting(
      other, grid_.tileLo(other.cell), grid_.size, blo, bhi, [&](std::size_t node) {
        const Eigen::Vector3f& p = whole_.xyz[node];
        if (p.x() >= blo.x() && p.x() <= bhi.x() && p.y() >= blo.y() && p.y() <= bhi.y() &&
            p.z() >= blo.z() && p.z() <= bhi.z())
          f(node, other);
      });
  });
}

/**
 * computeTiledRibbons with TiledParams::remove_outliers: the outlier pass, then the run on the
 * source with the outliers' rows not finite (tile_outliers.cpp).
 */
TiledResult runWithoutOutliers(PointSource& source,
                               const TiledParams& params,
                               TiledRibbonWriter& writer);

} // namespace tiles
} // namespace pcl_ribbons
