// A tiled run's first phases (docs/design.md, "Tiles"): the bounds, the points binned into tiles
// on disk (each process its own rows), the tiles and their rounds, and the nodes tile by tile.
#include "tiled_run.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <exception>
#include <limits>
#include <map>
#include <numeric>
#include <stdexcept>
#include <utility>

#include "estimation/grid_knn.h"
#include "estimation/radix_sort.h"
#include "estimation/stages.h"
#include <pcl_ribbons/errors.h>

namespace pcl_ribbons {
namespace tiles {

namespace {

[[noreturn]] void
throwTooManyTiles(double tile_size)
{
  detail::throwInvalidInput("computeTiledRibbons: a tile size of " + number(tile_size) +
                            " puts points into more than 65536 tiles; choose larger tiles.");
}

/**
 * The nodes of a cloud that is one tile, as RibbonEstimation orders them (detail::spatialOrder
 * over the records, in row order): positions, their rows, and the (node, row) of each later row
 * of a point.
 */
void
wholeCloudOrder(const std::vector<BinRecord>& recs,
                std::vector<Eigen::Vector3f>& xyz,
                std::vector<index_t>& row_of,
                std::vector<std::pair<std::uint32_t, std::uint32_t>>& copies,
                std::vector<std::uint32_t>& record_of)
{
  detail::PointRows all;
  resizeLarge(all.xyz, recs.size());
  all.finite.assign(recs.size(), 1);
  for (std::size_t i = 0; i < recs.size(); ++i)
    all.xyz[i] = Eigen::Vector3f(recs[i].x, recs[i].y, recs[i].z);
  std::vector<detail::DuplicateRow> duplicates;
  const std::vector<index_t> order = detail::spatialOrder(all, &duplicates, &xyz);
  std::vector<index_t> node_of(recs.size(), -1);
  row_of.resize(order.size());
  record_of.resize(order.size());
  for (std::size_t i = 0; i < order.size(); ++i) {
    record_of[i] = static_cast<std::uint32_t>(order[i]);
    row_of[i] = static_cast<index_t>(recs[static_cast<std::size_t>(order[i])].row);
    node_of[static_cast<std::size_t>(order[i])] = static_cast<index_t>(i);
  }
  for (const auto& [later, first] : duplicates)
    copies.emplace_back(static_cast<std::uint32_t>(node_of[static_cast<std::size_t>(first)]),
                        recs[static_cast<std::size_t>(later)].row);
}

} // namespace

/** 1. The bounds: the caller's pass, or one of our own. */
void
TiledRun::readBounds()
{
  report_("reading the bounds", 0.0);
  if (params_.bounds) { // the caller's pass (the binning below checks the rows again)
    result_.rows = params_.bounds->rows;
    usable_ = params_.bounds->usable;
    lo_ = params_.bounds->lo;
    hi_ = params_.bounds->hi;
  }
  else {
    const SourceBounds b = scanBounds(source_, params_.exchange);
    result_.rows = b.rows;
    usable_ = b.usable;
    lo_ = b.lo;
    hi_ = b.hi;
  }
  if (usable_ == 0)
    detail::throwInvalidInput("computeTiledRibbons: the cloud has no finite point.");
  if (result_.rows > static_cast<std::uint64_t>(std::numeric_limits<index_t>::max()))
    detail::throwInvalidInput("computeTiledRibbons: the cloud has more rows than links can name "
                              "(2^31 - 1).");
  result_.points = usable_;
  grid_.lo = lo_;
  grid_.size = params_.tile_size;
  for (int a = 0; a < 3; ++a) {
    const double cells = std::floor((hi_[a] - lo_[a]) / grid_.size) + 1;
    if (cells > double(1 << 21))
      detail::throwInvalidInput("computeTiledRibbons: a tile size of " + number(params_.tile_size) +
                                " cuts the cloud into more " + "than 2^21 tiles along an axis.");
    grid_.dims[a] = static_cast<std::int64_t>(cells);
  }
}

/**
 * 1. The points binned into tiles on disk, each tile's records in row order: this process's rows
 * (ownRows); with an exchange of several, the tiles are every process's (makeNodes gathers their
 * points).
 */
void
TiledRun::binPoints()
{
  bins_file_ = std::make_unique<ScratchFile>(params_.work_dir);
  bins_ = std::make_unique<Spill<BinRecord>>(*bins_file_, 0, std::size_t{ 16 } << 10);
  const bool vectors = take_normals_ || take_directions_;
  if (vectors) {
    vectors_file_ = std::make_unique<ScratchFile>(params_.work_dir);
    vector_bins_ =
      std::make_unique<Spill<VectorRecord>>(*vectors_file_, 0, std::size_t{ 16 } << 10);
  }
  constexpr std::size_t block = std::size_t{ 1 } << 16;
  std::vector<float> xyz(3 * block), normals, directions;
  if (take_normals_)
    normals.resize(3 * block);
  if (take_directions_)
    directions.resize(3 * block);
  const RowRange own = ownRows(source_, params_.exchange);
  const std::uint64_t expected =
    own.count == std::numeric_limits<std::uint64_t>::max() ? result_.rows : own.count;
  RangeReader rows(source_, own);
  auto row = static_cast<std::uint32_t>(own.first);
  // Where the grid's box has few cells, a point's bin is found in an array over them, not by a
  // hash lookup (slot_of_ still gets every bin, for the later lookups by key).
  const std::int64_t plane = grid_.dims[0] * grid_.dims[1]; // each at most 2^21
  const bool dense_fits = plane <= dense_bin_cells && plane * grid_.dims[2] <= dense_bin_cells;
  std::vector<std::int32_t> dense_slot(dense_fits ? std::size_t(plane * grid_.dims[2]) : 0, -1);
  const auto slotOf = [&](const std::array<std::int64_t, 3>& c) -> std::size_t {
    std::int32_t* dense = nullptr;
    if (!dense_slot.empty()) {
      dense = &dense_slot[std::size_t((c[2] * grid_.dims[1] + c[1]) * grid_.dims[0] + c[0])];
      if (*dense >= 0)
        return std::size_t(*dense);
    }
    const std::uint64_t key = Grid::key(c);
    auto [it, fresh] = slot_of_.emplace(key, slot_key_.size());
    if (fresh) {
      if (slot_key_.size() == max_tiles)
        throwTooManyTiles(params_.tile_size);
      bins_->addKey();
      if (vectors)
        vector_bins_->addKey();
      slot_key_.push_back(key);
      slot_count_.push_back(0);
    }
    if (dense)
      *dense = static_cast<std::int32_t>(it->second);
    return it->second;
  };
  for (std::size_t n; (n = rows.read(xyz.data(),
                                     take_normals_ ? normals.data() : nullptr,
                                     take_directions_ ? directions.data() : nullptr,
                                     block)) > 0;) {
    for (std::size_t i = 0; i < n; ++i, ++row) {
      const float* p = &xyz[3 * i];
      if (!detail::usablePoint(p[0], p[1], p[2]))
        continue;
      const std::size_t slot = slotOf(grid_.coord(p[0], p[1], p[2]));
      ++slot_count_[slot];
      bins_->add(slot, BinRecord{ p[0], p[1], p[2], row });
      if (vectors) {
        const float nan = std::numeric_limits<float>::quiet_NaN();
        VectorRecord v;
        for (int c = 0; c < 3; ++c) {
          v.normal[c] = take_normals_ ? normals[3 * i + c] : nan;
          v.direction[c] = take_directions_ ? directions[3 * i + c] : nan;
        }
        vector_bins_->add(slot, v);
      }
    }
    report_("binning", double(row - own.first) / double(std::max<std::uint64_t>(1, expected)));
  }
  if (row - own.first != expected)
    throw RibbonFileError("the cloud changed between two reads (" + std::to_string(expected) +
                          " rows, then " + std::to_string(row - own.first) + ").");
  bins_->flushAll();
  if (vectors)
    vector_bins_->flushAll();
  if (params_.exchange && params_.exchange->size() > 1)
    everyonesTiles();
}

/**
 * 1. With an exchange of several: the tiles of every process's points, each tile's count theirs
 * added, in the order of the keys (slot_of_ stays this process's bins).
 */
void
TiledRun::everyonesTiles()
{
  std::vector<std::array<std::uint64_t, 2>> mine(slot_key_.size());
  for (std::size_t i = 0; i < slot_key_.size(); ++i)
    mine[i] = { slot_key_[i], slot_count_[i] };
  std::map<std::uint64_t, std::uint64_t> count_of;
  for (const auto& [key, count] : gathered(mine, params_.exchange))
    count_of[key] += count;
  if (count_of.size() > max_tiles)
    throwTooManyTiles(params_.tile_size);
  slot_key_.clear();
  slot_count_.clear();
  for (const auto& [key, count] : count_of) {
    slot_key_.push_back(key);
    slot_count_.push_back(count);
  }
}

/** 2. The tiles in key order; their nodes will come tile after tile. */
void
TiledRun::makeTiles()
{
  std::vector<std::size_t> by_key(slot_key_.size());
  std::iota(by_key.begin(), by_key.end(), 0);
  std::sort(by_key.begin(), by_key.end(), [&](std::size_t a, std::size_t b) {
    return slot_key_[a] < slot_key_[b];
  });
  tiles_.resize(by_key.size());
  std::size_t next = 0;
  for (std::size_t i = 0; i < by_key.size(); ++i) {
    Tile& t = tiles_[i];
    t.cell = slot_key_[by_key[i]];
    t.first = next; // until the duplicates are dropped (makeNodes)
    t.count = slot_count_[by_key[i]];
    next += t.count;
    tile_of_[t.cell] = i;
  }
  n_ = next;
  result_.tiles = tiles_.size();
  one_tile_ = tiles_.size() == 1;
}

/**
 * 2. Rounds: breadth first over touching tiles from the fullest of each group (the depth), and
 * within a depth by the parity of the tile's coordinates (eight colours: tiles of one colour
 * never touch). Each tile but the first of a group starts from the frames of the tiles it touches
 * that are done in earlier rounds, and of two touching tiles one is always done before the other:
 * as if done one after the other, but the tiles of a round at once.
 */
void
TiledRun::assignRounds()
{
  std::vector<std::size_t> order(tiles_.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return tiles_[a].count > tiles_[b].count;
  });
  std::vector<std::uint8_t> reached(tiles_.size(), 0);
  std::vector<std::size_t> queue;
  for (const std::size_t start : order) {
    if (reached[start])
      continue;
    reached[start] = 1;
    tiles_[start].round = 0;
    queue.assign(1, start);
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const std::size_t t = queue[head];
      eachNeighbour(tiles_[t], 1, [&](std::size_t o) {
        if (!reached[o]) {
          reached[o] = 1;
          tiles_[o].round = tiles_[t].round + 1;
          queue.push_back(o);
        }
      });
    }
  }
}

/**
 * 2. The nodes: each tile's points sorted along a Morton curve of the tile, the nodes
 * [first, first + count), sub-cells of the tile ranges of them; a point's later rows (one tile
 * holds them all) are not nodes but copies of its first row's node (RibbonGraph's rule).
 */
void
TiledRun::makeNodes()
{
  resizeLarge(whole_.xyz, n_);
  resizeLarge(row_of_, n_);
  if (vector_bins_)
    node_vectors_ = std::make_unique<ScratchFile>(params_.work_dir);
  std::size_t next = 0;
  // Tiles a few at a time, each read and sorted on its own thread, then placed in tile order. A
  // batch holds at most eight tiles' records and keys (about 60 bytes a point), less than one
  // tile's estimation takes with its halo (about 500).
  std::size_t batch = one_tile_ ? 1 : static_cast<std::size_t>(std::clamp(threads_, 1, 8));
  const bool shared = params_.exchange && params_.exchange->size() > 1;
  if (shared) { // a batch is one exchange: every process takes the least of theirs
    const std::vector<std::uint64_t> all =
      gathered(std::vector<std::uint64_t>{ batch }, params_.exchange);
    batch = static_cast<std::size_t>(*std::min_element(all.begin(), all.end()));
  }
  std::vector<OrderedTile> ordered(batch);
  for (std::size_t b0 = 0; b0 < tiles_.size(); b0 += batch) {
    const std::size_t b1 = std::min(tiles_.size(), b0 + batch);
    if (shared)
      gatherBatch(b0, b1, ordered);
    std::vector<std::exception_ptr> failed(b1 - b0);
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 1) if (b1 - b0 > 1)
    for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(b1 - b0); ++i)
      try {
        OrderedTile& o = ordered[static_cast<std::size_t>(i)];
        if (!shared) {
          const std::size_t slot = slot_of_.at(tiles_[b0 + static_cast<std::size_t>(i)].cell);
          bins_->read(slot, o.recs);
          if (vector_bins_) // the binned vectors are in the order of the records
            vector_bins_->read(slot, o.vecs);
        }
        if (!one_tile_)
          orderTile(tiles_[b0 + static_cast<std::size_t>(i)], o);
      } catch (...) {
        failed[static_cast<std::size_t>(i)] = std::current_exception();
      }
    for (const std::exception_ptr& e : failed)
      if (e)
        std::rethrow_exception(e);
    for (std::size_t i = 0; i < b1 - b0; ++i) {
      Tile& t = tiles_[b0 + i];
      OrderedTile& o = ordered[i];
      if (one_tile_) {
        wholeCloudOrder(o.recs, whole_.xyz, row_of_, copies_, o.record_of);
        t.first = 0;
        t.count = whole_.xyz.size();
        t.sub.fill(static_cast<std::uint32_t>(t.count)); // one sub-cell holds every node
        t.sub[0] = 0;
        next = t.count;
      }
      else {
        t.first = next;
        next += o.kept;
      }
    }
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 1) if (b1 - b0 > 1)
    for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(b1 - b0); ++i)
      if (!one_tile_)
        placeTile(tiles_[b0 + static_cast<std::size_t>(i)], ordered[static_cast<std::size_t>(i)]);
    for (std::size_t i = 0; i < b1 - b0; ++i) {
      const Tile& t = tiles_[b0 + i];
      OrderedTile& o = ordered[i];
      copies_.insert(copies_.end(), o.copies.begin(), o.copies.end());
      if (vector_bins_) {
        std::vector<VectorRecord> of_nodes(t.count);
        for (std::size_t j = 0; j < t.count; ++j)
          of_nodes[j] = o.vecs[o.record_of[j]];
        node_vectors_->writeAt(std::uint64_t(t.first) * sizeof(VectorRecord),
                               of_nodes.data(),
                               of_nodes.size() * sizeof(VectorRecord));
      }
    }
  }
  ordered.clear();
  vector_bins_.reset();
  vectors_file_.reset();
  bins_.reset(); // every point is a node now
  bins_file_.reset();
  n_ = next;
  whole_.xyz.resize(n_);
  row_of_.resize(n_);
  usable_ = n_; // the points, each once
  result_.estimation.points = n_;
  std::sort(copies_.begin(), copies_.end());
  result_.duplicates = copies_.size();
}

/**
 * With an exchange of several (makeNodes): the records of tiles [b0, b1) from every process,
 * and their vectors where binned. The processes' rows follow each other in rank order
 * (rowsOfRank), so each tile's records come in row order, as one process bins them.
 */
void
TiledRun::gatherBatch(std::size_t b0, std::size_t b1, std::vector<OrderedTile>& ordered) const
{
  const bool vectors = vector_bins_ != nullptr;
  const std::size_t per_record = sizeof(BinRecord) + (vectors ? sizeof(VectorRecord) : 0);
  std::vector<char> mine;
  std::vector<BinRecord> recs;
  std::vector<VectorRecord> vecs;
  for (std::size_t t = b0; t < b1; ++t) {
    recs.clear();
    vecs.clear();
    const auto it = slot_of_.find(tiles_[t].cell);
    if (it != slot_of_.end()) {
      bins_->read(it->second, recs);
      if (vectors)
        vector_bins_->read(it->second, vecs);
    }
    const std::uint64_t n = recs.size();
    const std::size_t at = mine.size();
    mine.resize(at + sizeof n + n * per_record);
    detail::copyBytes(mine.data() + at, &n, sizeof n);
    detail::copyBytes(mine.data() + at + sizeof n, recs.data(), n * sizeof(BinRecord));
    if (vectors)
      detail::copyBytes(
        mine.data() + at + sizeof n + n * sizeof(BinRecord), vecs.data(), n * sizeof(VectorRecord));
  }
  mine = params_.exchange->allGather(mine); // every process's, in rank order
  for (std::size_t t = b0; t < b1; ++t) {
    ordered[t - b0].recs.clear();
    ordered[t - b0].vecs.clear();
  }
  for (const char* at = mine.data(); at < mine.data() + mine.size();) // rank after rank
    for (std::size_t t = b0; t < b1; ++t) {
      OrderedTile& o = ordered[t - b0];
      std::uint64_t n = 0;
      detail::copyBytes(&n, at, sizeof n);
      at += sizeof n;
      const std::size_t had = o.recs.size();
      o.recs.resize(had + n);
      detail::copyBytes(o.recs.data() + had, at, n * sizeof(BinRecord));
      at += n * sizeof(BinRecord);
      if (vectors) {
        o.vecs.resize(had + n);
        detail::copyBytes(o.vecs.data() + had, at, n * sizeof(VectorRecord));
        at += n * sizeof(VectorRecord);
      }
    }
  for (std::size_t t = b0; t < b1; ++t)
    if (ordered[t - b0].recs.size() != tiles_[t].count)
      throw std::logic_error("computeTiledRibbons: the processes sent a tile's points other than "
                             "its count.");
}

/**
 * One tile's records in node order (makeNodes): sorted along the tile's Morton curve, each later
 * row of a point marked with its first; reads only the tile and the grid.
 */
void
TiledRun::orderTile(const Tile& t, OrderedTile& o) const
{
  const std::vector<BinRecord>& recs = o.recs;
  const Eigen::Vector3d tlo = grid_.tileLo(t.cell);
  const double scale = double(1 << 21) / grid_.size;
  o.key.resize(recs.size());
  o.record.resize(recs.size());
  for (std::size_t i = 0; i < recs.size(); ++i) {
    std::uint64_t key = 0;
    const double p[3] = { recs[i].x, recs[i].y, recs[i].z };
    for (int a = 0; a < 3; ++a) {
      const auto q =
        static_cast<std::uint64_t>(std::clamp((p[a] - tlo[a]) * scale, 0.0, double((1 << 21) - 1)));
      key |= detail::spreadBits(q) << a;
    }
    o.key[i] = key;
    o.record[i] = static_cast<std::uint32_t>(i);
  }
  detail::stableRadixSort(o.key, o.record, 63, 11);
  // Equal points have equal keys, and within equal keys the records come in row order: each
  // later row of a point is marked with the position of its first.
  detail::firstCopies(
    o.key.size(),
    [&](std::size_t i, std::size_t j) { return o.key[i] == o.key[j]; },
    [&](std::size_t i) {
      const BinRecord& r = recs[o.record[i]];
      return Eigen::Vector3f(r.x, r.y, r.z);
    },
    o.first_of);
  o.kept = 0;
  for (std::size_t i = 0; i < o.first_of.size(); ++i)
    o.kept += o.first_of[i] == i;
}

/** One ordered tile's nodes [t.first, t.first + kept): positions, rows, sub-cells, copies. */
void
TiledRun::placeTile(Tile& t, OrderedTile& o)
{
  t.sub.fill(0);
  std::vector<std::size_t> node_at(o.key.size());
  o.record_of.clear();
  o.copies.clear();
  std::size_t kept = 0;
  for (std::size_t i = 0; i < o.key.size(); ++i) {
    const BinRecord& r = o.recs[o.record[i]];
    if (o.first_of[i] != i) {
      o.copies.emplace_back(static_cast<std::uint32_t>(node_at[o.first_of[i]]), r.row);
      continue;
    }
    node_at[i] = t.first + kept;
    o.record_of.push_back(o.record[i]);
    whole_.xyz[t.first + kept] = Eigen::Vector3f(r.x, r.y, r.z);
    row_of_[t.first + kept] = static_cast<index_t>(r.row);
    ++kept;
    ++t.sub[(o.key[i] >> (63 - 3 * sub_bits)) + 1];
  }
  t.count = kept;
  for (std::size_t s = 0; s < subs; ++s)
    t.sub[s + 1] += t.sub[s];
}
} // namespace tiles
} // namespace pcl_ribbons
