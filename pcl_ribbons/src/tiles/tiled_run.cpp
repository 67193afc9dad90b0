// A tiled run's phases around the tiles (docs/design.md, "Tiles"): bounds, bins, nodes and
// rounds; linking of the whole cloud; the rows written in row order through buckets on disk.
#include "tiled_run.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <map>
#include <numeric>
#include <stdexcept>
#include <utility>

#include "estimation/stages.h"
#include "estimation/grid_knn.h"
#include "heap_reuse.h"
#include <pcl_ribbons/errors.h>

namespace pcl_ribbons {
namespace tiles {

namespace {

/** Tiles a run may have: 2 KB each for its sub-cells. */
constexpr std::size_t max_tiles = std::size_t{ 1 } << 16;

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

/**
 * (key, record) pairs, given in record order, sorted as std::sort sorts them (by key, then
 * record): a stable least-significant-digit radix sort of the 63-bit keys, 11 bits a pass, a pass
 * skipped where every key has the same digit.
 */
void
sortByKey(std::vector<std::pair<std::uint64_t, std::uint32_t>>& keyed)
{
  constexpr int digit_bits = 11;
  constexpr std::size_t digits = std::size_t{ 1 } << digit_bits;
  std::vector<std::pair<std::uint64_t, std::uint32_t>> other(keyed.size());
  std::vector<std::size_t> count(digits + 1);
  for (int shift = 0; shift < 64; shift += digit_bits) {
    std::fill(count.begin(), count.end(), 0);
    for (const auto& k : keyed)
      ++count[((k.first >> shift) & (digits - 1)) + 1];
    if (std::find(count.begin(), count.end(), keyed.size()) != count.end())
      continue; // one digit for all: the order stays
    for (std::size_t d = 0; d < digits; ++d)
      count[d + 1] += count[d];
    for (const auto& k : keyed)
      other[count[(k.first >> shift) & (digits - 1)]++] = k;
    keyed.swap(other);
  }
}

} // namespace

TiledRun::TiledRun(PointSource& source, const TiledParams& params, TiledRibbonWriter& writer)
  : source_(source)
  , params_(params)
  , est_(params.estimation)
  , writer_(writer)
  , report_{ params }
{
  if (!(params.tile_size > 0.0) || !std::isfinite(params.tile_size))
    detail::throwInvalidInput("computeTiledRibbons: the tile size must be a positive number.");
  if (est_.radius > 0.0 ? !std::isfinite(est_.radius) || est_.k != 0
                        : est_.k < 1 || est_.wide_k < 0)
    detail::throwInvalidInput("computeTiledRibbons: k must be at least 1 and wide_k at least 0 "
                              "(or k 0 with a finite radius).");
  if (est_.field == DirectionField::input && !source.hasDirections())
    detail::throwInvalidInput("computeTiledRibbons: the source gives no direction field to "
                              "follow (DirectionField::input needs dir_x, dir_y, dir_z).");
  take_normals_ = est_.use_input_normals && source.hasNormals();
  take_directions_ = est_.field == DirectionField::input;
  if (!params.want_u && !params.want_v)
    detail::throwInvalidInput("computeTiledRibbons: neither u- nor v-ribbons are asked for.");
  threads_ = detail::resolveThreadCount(est_.threads);
  ask_ = static_cast<std::size_t>(est_.searchedNeighbours());
  result_.estimation.threads_used = threads_;
  result_.estimation.searched = ask_;
}

TiledResult
TiledRun::run()
{
  t0_ = std::chrono::steady_clock::now();
  readBounds();
  binPoints();
  makeTiles();
  assignRounds();
  makeNodes();
  result_.seconds_binning = seconds(t0_);

  t0_ = std::chrono::steady_clock::now();
  {
    const HeapReuse reuse(params_.reuse_tile_pages);
    prepareRounds();
    sampleCloud();
    estimateTiles();
  }
  result_.seconds_estimation = seconds(t0_);
  if (keeps_graph_)
    dropLinksToStrays();
  linkWhole();
  if (!keeps_output_)
    return result_; // rank 0 writes
  writeAll();
  return result_;
}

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
  for (std::size_t n; (n = rows.read(xyz.data(),
                                     take_normals_ ? normals.data() : nullptr,
                                     take_directions_ ? directions.data() : nullptr,
                                     block)) > 0;) {
    for (std::size_t i = 0; i < n; ++i, ++row) {
      const float* p = &xyz[3 * i];
      if (!detail::usablePoint(p[0], p[1], p[2]))
        continue;
      const std::uint64_t key = Grid::key(grid_.coord(p[0], p[1], p[2]));
      auto [it, fresh] = slot_of_.emplace(key, slot_key_.size());
      if (fresh) {
        if (slot_key_.size() == max_tiles)
          detail::throwInvalidInput(
            "computeTiledRibbons: a tile size of " + number(params_.tile_size) +
            " puts points into more than 65536 tiles; choose larger tiles.");
        bins_->addKey();
        if (vectors)
          vector_bins_->addKey();
        slot_key_.push_back(key);
        slot_count_.push_back(0);
      }
      ++slot_count_[it->second];
      bins_->add(it->second, BinRecord{ p[0], p[1], p[2], row });
      if (vectors) {
        const float nan = std::numeric_limits<float>::quiet_NaN();
        VectorRecord v;
        for (int c = 0; c < 3; ++c) {
          v.normal[c] = take_normals_ ? normals[3 * i + c] : nan;
          v.direction[c] = take_directions_ ? directions[3 * i + c] : nan;
        }
        vector_bins_->add(it->second, v);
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
    detail::throwInvalidInput("computeTiledRibbons: a tile size of " + number(params_.tile_size) +
                              " puts points into more than 65536 tiles; choose larger tiles.");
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
  const std::size_t batch = one_tile_ ? 1 : static_cast<std::size_t>(std::clamp(threads_, 1, 8));
  std::vector<OrderedTile> ordered(batch);
  const bool shared = params_.exchange && params_.exchange->size() > 1;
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
      detail::copyBytes(mine.data() + at + sizeof n + n * sizeof(BinRecord),
                        vecs.data(),
                        n * sizeof(VectorRecord));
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
  o.keyed.resize(recs.size());
  for (std::size_t i = 0; i < recs.size(); ++i) {
    std::uint64_t key = 0;
    const double p[3] = { recs[i].x, recs[i].y, recs[i].z };
    for (int a = 0; a < 3; ++a) {
      const auto q =
        static_cast<std::uint64_t>(std::clamp((p[a] - tlo[a]) * scale, 0.0, double((1 << 21) - 1)));
      key |= detail::spreadBits(q) << a;
    }
    o.keyed[i] = { key, static_cast<std::uint32_t>(i) };
  }
  sortByKey(o.keyed);
  // Equal points have equal keys, and within equal keys the records come in row order: each
  // later row of a point is marked with the position of its first.
  detail::firstCopies(
    o.keyed.size(),
    [&](std::size_t i, std::size_t j) { return o.keyed[i].first == o.keyed[j].first; },
    [&](std::size_t i) {
      const BinRecord& r = recs[o.keyed[i].second];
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
  std::vector<std::size_t> node_at(o.keyed.size());
  o.record_of.clear();
  o.copies.clear();
  std::size_t kept = 0;
  for (std::size_t i = 0; i < o.keyed.size(); ++i) {
    const BinRecord& r = o.recs[o.keyed[i].second];
    if (o.first_of[i] != i) {
      o.copies.emplace_back(static_cast<std::uint32_t>(node_at[o.first_of[i]]), r.row);
      continue;
    }
    node_at[i] = t.first + kept;
    o.record_of.push_back(o.keyed[i].second);
    whole_.xyz[t.first + kept] = Eigen::Vector3f(r.x, r.y, r.z);
    row_of_[t.first + kept] = static_cast<index_t>(r.row);
    ++kept;
    ++t.sub[(o.keyed[i].first >> (63 - 3 * sub_bits)) + 1];
  }
  t.count = kept;
  for (std::size_t s = 0; s < subs; ++s)
    t.sub[s + 1] += t.sub[s];
}

/**
 * 4. A link to a point without a frame: a halo point that one tile framed and its own tile found
 * a stray (or the other way round). In one piece no link names such a point.
 */
void
TiledRun::dropLinksToStrays()
{
  for (std::size_t node = 0; node < n_; ++node)
    for (std::vector<index_t>* l : { &whole_.left, &whole_.right, &whole_.up, &whole_.down }) {
      index_t& q = (*l)[node];
      if (whole_.valid[node] && !whole_.valid[static_cast<std::size_t>(q)]) {
        q = static_cast<index_t>(node);
        ++result_.links_to_strays;
      }
    }
}

namespace {

/** A ribbon set's ribbons and statistics as bytes (what rank 1 sends rank 0). */
std::vector<char>
setBytes(const RibbonSet& set, const RibbonStatistics& stats)
{
  const std::uint64_t counts[2] = { set.size(), set.points.size() };
  std::vector<char> bytes(sizeof stats + sizeof counts + set.offsets.size() * sizeof(std::size_t) +
                          set.points.size() * sizeof(index_t));
  char* at = bytes.data();
  for (const auto& [from, n] : { std::pair<const void*, std::size_t>{ &stats, sizeof stats },
                                 { counts, sizeof counts },
                                 { set.offsets.data(), set.offsets.size() * sizeof(std::size_t) },
                                 { set.points.data(), set.points.size() * sizeof(index_t) } }) {
    detail::copyBytes(at, from, n);
    at += n;
  }
  return bytes;
}

/** setBytes' set back, indexed over `nodes` nodes. */
void
setFromBytes(const std::vector<char>& bytes,
             std::size_t nodes,
             RibbonSet& set,
             RibbonStatistics& stats)
{
  std::uint64_t counts[2];
  if (bytes.size() < sizeof stats + sizeof counts)
    throw std::logic_error("computeTiledRibbons: rank 1 sent no v-ribbons.");
  const char* at = bytes.data();
  std::memcpy(&stats, at, sizeof stats);
  std::memcpy(counts, at + sizeof stats, sizeof counts);
  at += sizeof stats + sizeof counts;
  // The sizes must be what setBytes wrote: a short or long message is a broken exchange.
  const std::uint64_t body = bytes.size() - sizeof stats - sizeof counts;
  if (counts[0] >= body / sizeof(std::size_t) || counts[1] > body / sizeof(index_t) ||
      body != (counts[0] + 1) * sizeof(std::size_t) + counts[1] * sizeof(index_t))
    throw std::logic_error("computeTiledRibbons: rank 1's v-ribbons came with the wrong size.");
  set.offsets.resize(static_cast<std::size_t>(counts[0]) + 1);
  set.points.resize(static_cast<std::size_t>(counts[1]));
  detail::copyBytes(set.offsets.data(), at, set.offsets.size() * sizeof(std::size_t));
  at += set.offsets.size() * sizeof(std::size_t);
  detail::copyBytes(set.points.data(), at, set.points.size() * sizeof(index_t));
  set.direction = RibbonDirection::v;
  set.indexPoints(nodes);
}

} // namespace

/**
 * 4. Whether rank 1 links the v-ribbons while rank 0 links the u-ribbons: with both sets asked
 * for and two processes or more, so that neither set waits for the other on one thread.
 */
bool
TiledRun::linksVElsewhere() const
{
  return params_.exchange && params_.exchange->size() > 1 && params_.want_u && params_.want_v;
}

/**
 * 4. The sets asked for here, and their statistics. The two are independent
 * (RibbonLinker::compute(u, v)): on two threads at once, each section's exception (a bad graph,
 * memory) kept and thrown after them.
 */
void
TiledRun::linkSets(bool u, bool v)
{
  std::exception_ptr failed[2];
  thread_count share[2] = { static_cast<thread_count>(threads_), 0 };
  if (u && v)
    detail::shareThreads(static_cast<thread_count>(threads_), share[0], share[1]);
  else
    share[1] = share[0];
  const auto linkOne = [&](int which) {
    try {
      const RibbonDirection dir = which == 0 ? RibbonDirection::u : RibbonDirection::v;
      RibbonSet& set = which == 0 ? u_ : v_;
      set = detail::linkRibbonsOnLinks(whole_, dir, params_.linker, share[which]);
    } catch (...) {
      failed[which] = std::current_exception();
    }
  };
  const bool both = u && v;
#pragma omp parallel sections num_threads(both ? std::min(threads_, 2) : 1)
  {
#pragma omp section
    if (u)
      linkOne(0);
#pragma omp section
    if (v)
      linkOne(1);
  }
  for (const std::exception_ptr& e : failed)
    if (e)
      std::rethrow_exception(e);
  // The statistics once both sets are linked, each on every thread: the thread that linked the
  // quicker set does not wait for the other.
  if (u)
    result_.u = computeRibbonStatistics(u_, whole_, static_cast<thread_count>(threads_));
  if (v)
    result_.v = computeRibbonStatistics(v_, whole_, static_cast<thread_count>(threads_));
}

/** 4. Rank 1's v-ribbons and their statistics to rank 0 (collective: every rank calls it). */
void
TiledRun::gatherV()
{
  const bool sends = params_.exchange->rank() == 1;
  const std::vector<char> got =
    params_.exchange->gatherOnFirst(sends ? setBytes(v_, result_.v) : std::vector<char>{});
  if (sends)
    v_ = RibbonSet{};
  if (keeps_output_)
    setFromBytes(got, n_, v_, result_.v);
}

/**
 * 4. Ribbons over the whole cloud (Alg. 2, §3.2.2) and their statistics: both sets here, or u on
 * rank 0 and v on rank 1 (linksVElsewhere), rank 1's then sent to rank 0.
 */
void
TiledRun::linkWhole()
{
  t0_ = std::chrono::steady_clock::now();
  report_("linking ribbons", 0.0);
  result_.has_u = params_.want_u;
  result_.has_v = params_.want_v;
  if (!linksVElsewhere()) {
    if (keeps_output_)
      linkSets(params_.want_u, params_.want_v);
  }
  else {
    const int rank = params_.exchange->rank();
    linkSets(rank == 0, rank == 1);
    gatherV();
  }
  if (!keeps_output_) {
    whole_ = RibbonGraph{};
    result_.seconds_linking = seconds(t0_);
    return;
  }
  if (params_.want_u && params_.want_v)
    result_.uv_abs_cos = meanUVAbsCos(u_, v_, whole_, static_cast<thread_count>(threads_));
  result_.estimation.float_step = floatStepOverSpacing(whole_);
  // The links stay for the rows (a later tile may have changed a done tile's): 16 bytes a point.
  final_links_[0] = std::move(whole_.left);
  final_links_[1] = std::move(whole_.right);
  final_links_[2] = std::move(whole_.up);
  final_links_[3] = std::move(whole_.down);
  final_xyz_ = std::move(whole_.xyz); // the rows' positions, 12 bytes a point
  whole_ = RibbonGraph{};
  std::uint64_t cross = 0;
#pragma omp parallel for num_threads(threads_) schedule(static, 65536) reduction(+ : cross)
  for (std::ptrdiff_t at = 0; at < static_cast<std::ptrdiff_t>(n_); ++at) {
    const auto node = static_cast<std::size_t>(at);
    const auto own = tileOfNode(node);
    for (const auto& l : final_links_) {
      const auto q = static_cast<std::size_t>(l[node]);
      cross += q != node && tileOfNode(q) != own;
    }
  }
  result_.cross_tile_links += cross;
  for (RibbonSet* s : { &u_, &v_ }) {
    std::vector<index_t>().swap(s->ribbon_of);
    std::vector<index_t>().swap(s->position_of);
  }
  result_.seconds_linking = seconds(t0_);
}

/** 5. The rows in row order, bucket after bucket; then the ribbons. */
void
TiledRun::writeAll()
{
  t0_ = std::chrono::steady_clock::now();
  report_("writing", 0.0);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  writer_.begin(result_.rows, u_.size() + v_.size());
  std::vector<OutRecord> recs;
  std::vector<FrameRow> out_rows;
  for (std::size_t b = 0; b < buckets_; ++b) {
    const std::size_t first = b * bucket_rows;
    const std::size_t count = std::min<std::size_t>(bucket_rows, result_.rows - first);
    out_rows.resize(count);
#pragma omp parallel for num_threads(threads_) schedule(static, 16384)
    for (std::ptrdiff_t at = 0; at < static_cast<std::ptrdiff_t>(count); ++at) {
      // A row without a node (not finite), as RibbonEstimation writes it.
      const auto i = static_cast<std::size_t>(at);
      FrameRow& f = out_rows[i];
      f.x = f.y = f.z = nan;
      for (int c = 0; c < 3; ++c)
        f.normal[c] = f.u[c] = f.v[c] = nan;
      f.scale = f.curvature = nan;
      f.left = f.right = f.up = f.down = static_cast<index_t>(first + i);
      f.valid = f.oriented = f.repeats = 0;
    }
    out_->readOnce(b, recs);
    // Each record fills its own row (a row has one record), scattered reads of the node arrays.
#pragma omp parallel for num_threads(threads_) schedule(static, 4096)
    for (std::ptrdiff_t at = 0; at < static_cast<std::ptrdiff_t>(recs.size()); ++at) {
      const OutRecord& o = recs[static_cast<std::size_t>(at)];
      FrameRow f{};
      const Eigen::Vector3f& p = final_xyz_[o.node];
      f.x = p.x();
      f.y = p.y();
      f.z = p.z();
      for (int c = 0; c < 3; ++c) {
        f.normal[c] = o.normal[c];
        f.u[c] = o.u[c];
        f.v[c] = o.v[c];
      }
      f.scale = o.scale;
      f.curvature = o.curvature;
      f.valid = o.valid;
      f.oriented = o.oriented;
      f.left = row_of_[final_links_[0][o.node]];
      f.right = row_of_[final_links_[1][o.node]];
      f.up = row_of_[final_links_[2][o.node]];
      f.down = row_of_[final_links_[3][o.node]];
      if (!f.valid) // without a frame, a point's later row links to itself, as the first does
        f.left = f.right = f.up = f.down = static_cast<index_t>(o.row);
      f.repeats = static_cast<std::uint8_t>(row_of_[o.node] != static_cast<index_t>(o.row));
      out_rows[o.row - first] = f;
    }
    writer_.frames(out_rows.data(), count);
    report_("writing", double(b + 1) / double(buckets_ + 1));
  }
  std::vector<index_t> ribbon_rows;
  for (const RibbonSet* s : { &u_, &v_ })
    for (std::size_t r = 0; r < s->size(); ++r) {
      const RibbonView rib = (*s)[r];
      ribbon_rows.resize(rib.size());
      for (std::size_t i = 0; i < rib.size(); ++i)
        ribbon_rows[i] = row_of_[rib[i]];
      writer_.ribbon(s->direction, ribbon_rows.data(), ribbon_rows.size());
    }
  writer_.commit();
  result_.seconds_writing = seconds(t0_);
  report_("writing", 1.0);
}

} // namespace tiles
} // namespace pcl_ribbons
