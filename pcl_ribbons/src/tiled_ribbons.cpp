// The tiled pipeline (docs/design.md, "Tiles"): bounds, bins, tiles with halos in rounds, linking
// of the whole cloud, rows written in row order through buckets on disk.
#include <pcl_ribbons/tiled_ribbons.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <numeric>
#include <sstream>
#include <unordered_map>

#include <pcl_ribbons/detail/estimation_stages.h>
#include <pcl_ribbons/detail/grid_knn.h>
#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_graph.h>

#include "scratch_file.h"

namespace pcl_ribbons {

PointSource::~PointSource() = default;
TiledRibbonWriter::~TiledRibbonWriter() = default;
TileExchange::~TileExchange() = default;

namespace {

using detail::resizeLarge;
using detail::ScratchFile;

/**
 * Records sorted into keys on disk: each key's records wait in a small buffer, and a full buffer
 * is appended to the file as a chunk; read(key) gives a key's records in the order added.
 */
template<class Rec>
class Spill
{
public:
  Spill(ScratchFile& file, std::size_t keys, std::size_t buffer_bytes)
    : file_(file)
    , buffer_records_(std::max<std::size_t>(4, buffer_bytes / sizeof(Rec)))
    , buffers_(keys)
    , chunks_(keys)
  {
  }

  /** A new key, the next number. */
  std::size_t addKey()
  {
    buffers_.emplace_back();
    chunks_.emplace_back();
    // All buffers together stay under 64 MB: new keys get smaller ones.
    constexpr std::size_t cap = std::size_t{ 64 } << 20;
    if (buffers_.size() * buffer_records_ * sizeof(Rec) > cap)
      buffer_records_ = std::max<std::size_t>(4, cap / (buffers_.size() * sizeof(Rec)));
    return buffers_.size() - 1;
  }

  void add(std::size_t key, const Rec& r)
  {
    std::vector<Rec>& b = buffers_[key];
    if (b.capacity() == 0)
      b.reserve(buffer_records_);
    b.push_back(r);
    if (b.size() >= buffer_records_)
      flush(key);
  }

  void flush(std::size_t key)
  {
    std::vector<Rec>& b = buffers_[key];
    if (b.empty())
      return;
    chunks_[key].push_back({ file_.append(b.data(), b.size() * sizeof(Rec)), b.size() });
    b.clear();
  }

  void flushAll()
  {
    for (std::size_t k = 0; k < buffers_.size(); ++k) {
      flush(k);
      std::vector<Rec>().swap(buffers_[k]);
    }
  }

  /** After flushAll(). */
  void read(std::size_t key, std::vector<Rec>& out) const
  {
    std::size_t n = 0;
    for (const Chunk& c : chunks_[key])
      n += c.count;
    resizeLarge(out, n);
    std::size_t at = 0;
    for (const Chunk& c : chunks_[key]) {
      file_.readAt(c.offset, out.data() + at, c.count * sizeof(Rec));
      at += c.count;
    }
  }

private:
  struct Chunk
  {
    std::uint64_t offset;
    std::size_t count;
  };
  ScratchFile& file_;
  std::size_t buffer_records_;
  std::vector<std::vector<Rec>> buffers_;
  std::vector<std::vector<Chunk>> chunks_;
};

struct BinRecord
{
  float x, y, z;
  std::uint32_t row;
};

struct OutRecord
{
  std::uint32_t row, node;
  FrameRow f; ///< links: see the whole cloud's (a later tile may change one)
};

/** A tile's final frames, kept for the tiles after it (their Alg. 1 starts from them). */
struct FrameRecord
{
  float a1[3], a2[3], a3[3];
  index_t link[4]; ///< Right, Left, Up, Down as nodes of the whole cloud
  std::uint8_t valid, oriented;
  std::uint8_t mutual; ///< bit s: link[s] names this point back on the opposite side
};

/** What a tile sends: its rows' frames (with H_p and surface variation) and its claims. */
struct TileRecord
{
  FrameRecord frame;
  float scale, curvature;
};

/** A done tile's free slot `slot` of node p that a later tile's node q took mutually. */
struct Claim
{
  index_t p;
  int slot;
  index_t q;
};

struct TileHeader
{
  std::uint64_t tile, records, claims, inexact, halo, widenings, linear, strays;
  /** detail::twoLayers on the core: rows sampled, and the two-layer ones (their separations). */
  std::uint64_t two_sampled, two_layers;
  /** Core rows whose frames were estimated with their depth steps mended. */
  std::uint64_t depth_mended;
};

/** The cloud's bounds and the tiles' grid over them; a tile is named by its cell's key. */
struct Grid
{
  Eigen::Vector3d lo;
  double size = 0;
  std::array<std::int64_t, 3> dims{ 1, 1, 1 };

  std::array<std::int64_t, 3> coord(double x, double y, double z) const
  {
    const double p[3] = { x, y, z };
    std::array<std::int64_t, 3> c;
    for (int a = 0; a < 3; ++a)
      c[a] = static_cast<std::int64_t>(
        std::clamp(std::floor((p[a] - lo[a]) / size), 0.0, double(dims[a] - 1)));
    return c;
  }
  /** z, then y, then x: keys sort as the cells lie. */
  static std::uint64_t key(const std::array<std::int64_t, 3>& c)
  {
    return std::uint64_t(c[2]) << 42 | std::uint64_t(c[1]) << 21 | std::uint64_t(c[0]);
  }
  static std::array<std::int64_t, 3> coordOf(std::uint64_t k)
  {
    const std::uint64_t m = (std::uint64_t{ 1 } << 21) - 1;
    return { std::int64_t(k & m), std::int64_t(k >> 21 & m), std::int64_t(k >> 42) };
  }
  Eigen::Vector3d tileLo(std::uint64_t k) const
  {
    const auto c = coordOf(k);
    return lo + size * Eigen::Vector3d(double(c[0]), double(c[1]), double(c[2]));
  }
};

constexpr int sub_bits = 3; ///< a tile's points are indexed in 8 x 8 x 8 sub-cells
constexpr std::size_t subs = std::size_t{ 1 } << (3 * sub_bits);

/** A tile after the sort: its nodes [first, first + count), in Morton order of the tile. */
struct Tile
{
  std::uint64_t cell; ///< its key
  int round = 0;      ///< the round it is done in (docs/design.md, "Tiles")
  std::size_t first = 0, count = 0;
  std::array<std::uint32_t, subs + 1> sub{}; ///< sub-cell s holds nodes first + [sub[s], sub[s+1])
};

std::array<int, 3>
subCoord(std::size_t s)
{
  std::array<int, 3> c{ 0, 0, 0 };
  for (int l = 0; l < sub_bits; ++l)
    for (int a = 0; a < 3; ++a)
      c[a] |= static_cast<int>((s >> (3 * l + a)) & 1) << l;
  return c;
}

/**
 * Calls f(node) for the nodes of tile `t` (whose cube starts at `olo`, of edge `size`) in the
 * sub-cells that meet the box [blo, bhi].
 */
template<typename F>
void
eachNodeInSubsMeeting(const Tile& t,
                      const Eigen::Vector3d& olo,
                      double size,
                      const Eigen::Vector3d& blo,
                      const Eigen::Vector3d& bhi,
                      F&& f)
{
  const double sub = size / (1 << sub_bits);
  // The sub-cells' range on each axis (one wider each way: the test below decides), then the
  // sub-cells in it in their order (Morton, as the nodes lie).
  int from[3], to[3];
  for (int a = 0; a < 3; ++a) {
    const double l = std::floor((blo[a] - olo[a]) / sub) - 1,
                 h = std::floor((bhi[a] - olo[a]) / sub) + 1;
    from[a] = static_cast<int>(std::clamp(l, 0.0, double((1 << sub_bits) - 1)));
    to[a] = static_cast<int>(std::clamp(h, 0.0, double((1 << sub_bits) - 1)));
  }
  std::array<std::uint16_t, subs> in_range;
  std::size_t count = 0;
  for (int z = from[2]; z <= to[2]; ++z)
    for (int y = from[1]; y <= to[1]; ++y)
      for (int x = from[0]; x <= to[0]; ++x) {
        const int c[3] = { x, y, z };
        std::size_t s = 0;
        for (int l = 0; l < sub_bits; ++l)
          for (int a = 0; a < 3; ++a)
            s |= static_cast<std::size_t>((c[a] >> l) & 1) << (3 * l + a);
        in_range[count++] = static_cast<std::uint16_t>(s);
      }
  std::sort(in_range.begin(), in_range.begin() + static_cast<std::ptrdiff_t>(count));
  for (std::size_t k = 0; k < count; ++k) {
    const std::size_t s = in_range[k];
    if (t.sub[s] == t.sub[s + 1])
      continue;
    const auto sc = subCoord(s);
    bool meets = true;
    for (int a = 0; a < 3; ++a)
      meets = meets && olo[a] + sc[a] * sub <= bhi[a] && olo[a] + (sc[a] + 1) * sub >= blo[a];
    if (!meets)
      continue;
    for (std::size_t i = t.first + t.sub[s]; i < t.first + t.sub[s + 1]; ++i)
      f(i);
  }
}

/** Where a run is, for progress. */
struct Reporter
{
  const TiledParams& p;
  void operator()(const std::string& stage, double done) const
  {
    if (p.progress)
      p.progress(stage, done);
  }
};

/** Reads the source once: the rows, and the bounds and count of the usable points. */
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

std::string
number(double x)
{
  std::ostringstream o;
  o << x;
  return o.str();
}

double
seconds(const std::chrono::steady_clock::time_point& t0)
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

} // namespace

double
automaticTileSize(PointSource& source, double memory_bytes)
{
  SourceBounds bounds;
  return automaticTileSize(source, memory_bytes, bounds);
}

double
automaticTileSize(PointSource& source, double memory_bytes, SourceBounds& bounds)
{
  scanBounds(source, bounds.rows, bounds.usable, bounds.lo, bounds.hi);
  const std::uint64_t usable = bounds.usable;
  const Eigen::Vector3d& lo = bounds.lo;
  const Eigen::Vector3d& hi = bounds.hi;
  if (usable == 0)
    return 0.0;
  // While tiles are estimated the whole cloud keeps positions, rows, links, flags and H_p (37
  // bytes a point); a tile takes about 500 bytes a point of it and its halo, 650 with a margin
  // (docs/design.md, "Tiles"). The linking after the tiles needs about 90 bytes a point whatever
  // the tile size.
  const double whole = 40.0 * double(usable);
  const double per_tile_point = 650.0;
  const double budget_points = (memory_bytes - whole) / per_tile_point;
  const double extent = std::max((hi - lo).maxCoeff(), 1e-30);
  if (budget_points >= double(usable))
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
    if (double(*std::max_element(count.begin(), count.end())) <= std::max(budget_points, 0.0))
      return s * cell;
  }
  return cell; // the densest cell alone is over the budget: the smallest tiles the grid gives
}

TiledResult
computeTiledRibbons(PointSource& source, const TiledParams& params, TiledRibbonWriter& writer)
{
  if (!(params.tile_size > 0.0) || !std::isfinite(params.tile_size))
    detail::throwInvalidInput("computeTiledRibbons: the tile size must be a positive number.");
  if (params.k < 1 || params.wide_k < 0)
    detail::throwInvalidInput("computeTiledRibbons: k must be at least 1 and wide_k at least 0.");
  if (!params.want_u && !params.want_v)
    detail::throwInvalidInput("computeTiledRibbons: neither u- nor v-ribbons are asked for.");
  const Reporter report{ params };
  const int threads = detail::resolveThreadCount(params.threads);
  const std::size_t ask = static_cast<std::size_t>(std::max(params.k, params.wide_k));
  TiledResult result;
  auto t0 = std::chrono::steady_clock::now();

  // 1. Bounds, then the points binned into tiles on disk.
  report("reading the bounds", 0.0);
  std::uint64_t usable;
  Eigen::Vector3d lo, hi;
  if (params.bounds) { // the caller's pass (the binning below checks the rows again)
    result.rows = params.bounds->rows;
    usable = params.bounds->usable;
    lo = params.bounds->lo;
    hi = params.bounds->hi;
  }
  else
    scanBounds(source, result.rows, usable, lo, hi);
  if (usable == 0)
    detail::throwInvalidInput("computeTiledRibbons: the cloud has no finite point.");
  if (result.rows > static_cast<std::uint64_t>(std::numeric_limits<index_t>::max()))
    detail::throwInvalidInput("computeTiledRibbons: the cloud has more rows than links can name "
                              "(2^31 - 1).");
  result.points = usable;
  Grid grid;
  grid.lo = lo;
  grid.size = params.tile_size;
  for (int a = 0; a < 3; ++a) {
    const double cells = std::floor((hi[a] - lo[a]) / grid.size) + 1;
    if (cells > double(1 << 21))
      detail::throwInvalidInput("computeTiledRibbons: a tile size of " + number(params.tile_size) +
                                " cuts the cloud into more " + "than 2^21 tiles along an axis.");
    grid.dims[a] = static_cast<std::int64_t>(cells);
  }
  constexpr std::size_t max_tiles = std::size_t{ 1 } << 16; // 2 KB each for its sub-cells
  ScratchFile bins_file(params.work_dir);
  std::unordered_map<std::uint64_t, std::size_t> slot_of; // tile key -> bin, in order first met
  std::vector<std::uint64_t> slot_key, slot_count;
  {
    Spill<BinRecord> bins(bins_file, 0, std::size_t{ 16 } << 10);
    constexpr std::size_t block = std::size_t{ 1 } << 16;
    std::vector<float> xyz(3 * block);
    source.rewind();
    std::uint32_t row = 0;
    for (std::size_t n; (n = source.read(xyz.data(), block)) > 0;) {
      for (std::size_t i = 0; i < n; ++i, ++row) {
        const float* p = &xyz[3 * i];
        if (!detail::usablePoint(p[0], p[1], p[2]))
          continue;
        const std::uint64_t key = Grid::key(grid.coord(p[0], p[1], p[2]));
        auto [it, fresh] = slot_of.emplace(key, slot_key.size());
        if (fresh) {
          if (slot_key.size() == max_tiles)
            detail::throwInvalidInput(
              "computeTiledRibbons: a tile size of " + number(params.tile_size) +
              " puts points into more than 65536 tiles; choose larger tiles.");
          bins.addKey();
          slot_key.push_back(key);
          slot_count.push_back(0);
        }
        ++slot_count[it->second];
        bins.add(it->second, BinRecord{ p[0], p[1], p[2], row });
      }
      report("binning", double(row) / double(std::max<std::uint64_t>(1, result.rows)));
    }
    if (row != result.rows)
      throw RibbonFileError("the cloud changed between two reads (" + std::to_string(result.rows) +
                            " rows, then " + std::to_string(row) + ").");
    bins.flushAll();

    // 2. Each tile's points sorted along a Morton curve of the tile: they become the nodes
    // [first, first + count), and sub-cells of the tile are ranges of them.
    // Tiles in key order; nodes tile after tile.
    std::vector<std::size_t> by_key(slot_key.size());
    std::iota(by_key.begin(), by_key.end(), 0);
    std::sort(by_key.begin(), by_key.end(), [&](std::size_t a, std::size_t b) {
      return slot_key[a] < slot_key[b];
    });
    std::vector<Tile> tiles(by_key.size());
    std::unordered_map<std::uint64_t, std::size_t> tile_of; // key -> tile
    std::size_t next = 0;
    for (std::size_t i = 0; i < by_key.size(); ++i) {
      Tile& t = tiles[i];
      t.cell = slot_key[by_key[i]];
      t.first = next; // until the duplicates are dropped, below
      t.count = slot_count[by_key[i]];
      next += t.count;
      tile_of[t.cell] = i;
    }
    auto eachNeighbour = [&](const Tile& t, std::int64_t reach, auto&& f) {
      const auto c = Grid::coordOf(t.cell);
      for (std::int64_t z = std::max<std::int64_t>(0, c[2] - reach);
           z <= std::min(grid.dims[2] - 1, c[2] + reach);
           ++z)
        for (std::int64_t y = std::max<std::int64_t>(0, c[1] - reach);
             y <= std::min(grid.dims[1] - 1, c[1] + reach);
             ++y)
          for (std::int64_t x = std::max<std::int64_t>(0, c[0] - reach);
               x <= std::min(grid.dims[0] - 1, c[0] + reach);
               ++x) {
            const auto it = tile_of.find(Grid::key({ x, y, z }));
            if (it != tile_of.end() && it->second != static_cast<std::size_t>(&t - tiles.data()))
              f(it->second);
          }
    };
    // Rounds: breadth first over touching tiles from the fullest of each group (the depth), and
    // within a depth by the parity of the tile's coordinates (eight colours: tiles of one colour
    // never touch). Each tile but the first of a group starts from the frames of the tiles it
    // touches that are done in earlier rounds, and of two touching tiles one is always done
    // before the other: as if done one after the other, but the tiles of a round at once.
    {
      std::vector<std::size_t> order(tiles.size());
      std::iota(order.begin(), order.end(), 0);
      std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
        return tiles[a].count > tiles[b].count;
      });
      std::vector<std::uint8_t> reached(tiles.size(), 0);
      std::vector<std::size_t> queue;
      for (const std::size_t start : order) {
        if (reached[start])
          continue;
        reached[start] = 1;
        tiles[start].round = 0;
        queue.assign(1, start);
        for (std::size_t head = 0; head < queue.size(); ++head) {
          const std::size_t t = queue[head];
          eachNeighbour(tiles[t], 1, [&](std::size_t o) {
            if (!reached[o]) {
              reached[o] = 1;
              tiles[o].round = tiles[t].round + 1;
              queue.push_back(o);
            }
          });
        }
      }
    }
    result.tiles = tiles.size();
    std::size_t n = next;
    RibbonGraph whole; // positions, links, valid, H_p: what the linking and statistics need
    std::vector<index_t> row_of;
    resizeLarge(whole.xyz, n);
    resizeLarge(row_of, n);
    // A point's later rows (the same x, y, z; one tile holds them all): not nodes, but copies of
    // its first row's node when the rows are written (RibbonEstimation's rule, RibbonGraph).
    std::vector<std::pair<std::uint32_t, std::uint32_t>> copies; // (node, row), by node
    {
      std::vector<BinRecord> recs;
      std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed;
      std::vector<std::uint32_t> first_of; // per record in key order: its point's first copy
      next = 0;
      for (Tile& t : tiles) {
        bins.read(slot_of.at(t.cell), recs);
        const Eigen::Vector3d tlo = grid.tileLo(t.cell);
        const double scale = double(1 << 21) / grid.size;
        keyed.resize(recs.size());
        for (std::size_t i = 0; i < recs.size(); ++i) {
          std::uint64_t key = 0;
          const double p[3] = { recs[i].x, recs[i].y, recs[i].z };
          for (int a = 0; a < 3; ++a) {
            const auto q = static_cast<std::uint64_t>(
              std::clamp((p[a] - tlo[a]) * scale, 0.0, double((1 << 21) - 1)));
            key |= detail::spreadBits(q) << a;
          }
          keyed[i] = { key, static_cast<std::uint32_t>(i) };
        }
        std::sort(keyed.begin(), keyed.end());
        // Equal points have equal keys, and within equal keys the records come in row order:
        // each later row of a point is marked with the position of its first.
        detail::firstCopies(
          keyed.size(),
          [&](std::size_t i, std::size_t j) { return keyed[i].first == keyed[j].first; },
          [&](std::size_t i) {
            const BinRecord& r = recs[keyed[i].second];
            return Eigen::Vector3f(r.x, r.y, r.z);
          },
          first_of);
        t.first = next;
        t.sub.fill(0);
        std::vector<std::size_t> node_at(keyed.size());
        std::size_t kept = 0;
        for (std::size_t i = 0; i < keyed.size(); ++i) {
          const BinRecord& r = recs[keyed[i].second];
          if (first_of[i] != i) {
            copies.emplace_back(static_cast<std::uint32_t>(node_at[first_of[i]]), r.row);
            continue;
          }
          node_at[i] = t.first + kept;
          whole.xyz[t.first + kept] = Eigen::Vector3f(r.x, r.y, r.z);
          row_of[t.first + kept] = static_cast<index_t>(r.row);
          ++kept;
          ++t.sub[(keyed[i].first >> (63 - 3 * sub_bits)) + 1];
        }
        t.count = kept;
        next += kept;
        for (std::size_t s = 0; s < subs; ++s)
          t.sub[s + 1] += t.sub[s];
      }
    }
    n = next;
    whole.xyz.resize(n);
    row_of.resize(n);
    usable = n; // the points, each once
    std::sort(copies.begin(), copies.end());
    result.duplicates = copies.size();
    result.seconds_binning = seconds(t0);

    // 3. Tiles round after round, each with its halo.
    const Eigen::Vector3f centre = 0.5f * (lo.cast<float>() + hi.cast<float>());
    t0 = std::chrono::steady_clock::now();
    ScratchFile frames_file(params.work_dir), out_file(params.work_dir);
    constexpr std::size_t bucket_rows = std::size_t{ 1 } << 20;
    const std::size_t buckets = (result.rows + bucket_rows - 1) / bucket_rows;
    Spill<OutRecord> out(
      out_file, buckets, std::clamp<std::size_t>((64u << 20) / buckets, 8192, 1u << 20));

    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::vector<std::size_t> schedule(tiles.size());
    std::iota(schedule.begin(), schedule.end(), 0);
    for (Tile& t : tiles) {
      const auto c = Grid::coordOf(t.cell);
      t.round = 8 * t.round + static_cast<int>((c[0] & 1) | (c[1] & 1) << 1 | (c[2] & 1) << 2);
    }
    std::stable_sort(schedule.begin(), schedule.end(), [&](std::size_t a, std::size_t b) {
      return tiles[a].round < tiles[b].round;
    });
    // Levels of searchOnTheirOwn: the rows, then the nodes among each level's k nearest. Four
    // gave the one piece's strays row for row in the test (60,600 points: 0 of 517 differ; the
    // 101k dust cloud 890 of 891); three left 7 and 879.
    constexpr int own_search_depth = 4;
    // Inexact core rows a tile searches on their own instead of widening its halo for them.
    const auto few_inexact = [](std::size_t core) { return std::max<std::size_t>(256, core / 32); };
    std::vector<std::size_t> firsts(tiles.size());
    for (std::size_t t = 0; t < tiles.size(); ++t)
      firsts[t] = tiles[t].first;
    const auto tileOfNode = [&](std::size_t node) {
      return static_cast<std::size_t>(std::upper_bound(firsts.begin(), firsts.end(), node) -
                                      firsts.begin() - 1);
    };
    // Each tile's typical distance to its ask-th nearest (its halo's start, and the start of the
    // searches on their own from its points), made once: the cloud's median H_p wants every
    // tile's before the tiles run. Filled serially.
    std::vector<double> reach_of(tiles.size(), -1.0);
    const auto tileReach = [&](std::size_t t) {
      if (reach_of[t] < 0.0)
        reach_of[t] = detail::typicalReach(whole.xyz[tiles[t].first].data(), tiles[t].count, ask);
      return reach_of[t];
    };
    // The `ask` nearest other nodes of `node` in the whole cloud, nearest first (ties to the lower
    // node), as (squared distance, node): every node within a ball that grows from `radius`
    // until it holds them; distances as the search rounds them (centred, summed alike).
    const auto nearestInWhole = [&](std::size_t node, double radius, std::size_t ask_n) {
      const Eigen::Vector3f q = whole.xyz[node] - centre;
      std::vector<std::pair<float, std::uint32_t>> found;
      const double extent = (hi - lo).norm();
      double r = radius > 0.0 && std::isfinite(radius) ? radius : grid.size / 8;
      for (;;) {
        found.clear();
        const Eigen::Vector3f& p = whole.xyz[node];
        const auto c0 = grid.coord(p.x() - r, p.y() - r, p.z() - r);
        const auto c1 = grid.coord(p.x() + r, p.y() + r, p.z() + r);
        const float r2 = static_cast<float>(r * r);
        const Eigen::Vector3d blo = p.cast<double>() - Eigen::Vector3d::Constant(r);
        const Eigen::Vector3d bhi = p.cast<double>() + Eigen::Vector3d::Constant(r);
        const auto scan = [&](const Tile& t) {
          eachNodeInSubsMeeting(t, grid.tileLo(t.cell), grid.size, blo, bhi, [&](std::size_t i) {
            if (i == node)
              return;
            const Eigen::Vector3f x_c = whole.xyz[i] - centre;
            const float dx = q[0] - x_c[0], dy = q[1] - x_c[1], dz = q[2] - x_c[2];
            const float d = dx * dx + dy * dy + dz * dz;
            if (d <= r2)
              found.emplace_back(d, static_cast<std::uint32_t>(i));
          });
        };
        // Cell by cell where the ball's box holds fewer cells than there are tiles (a ball as wide
        // as a far outlier's would hold billions), else tile by tile.
        double cells = 1.0;
        for (int a = 0; a < 3; ++a)
          cells *= double(c1[a] - c0[a] + 1);
        if (cells <= double(tiles.size()))
          for (std::int64_t z = c0[2]; z <= c1[2]; ++z)
            for (std::int64_t y = c0[1]; y <= c1[1]; ++y)
              for (std::int64_t x = c0[0]; x <= c1[0]; ++x) {
                const auto it = tile_of.find(Grid::key({ x, y, z }));
                if (it != tile_of.end())
                  scan(tiles[it->second]);
              }
        else
          for (const Tile& t : tiles) {
            const auto c = Grid::coordOf(t.cell);
            if (c[0] >= c0[0] && c[0] <= c1[0] && c[1] >= c0[1] && c[1] <= c1[1] && c[2] >= c0[2] &&
                c[2] <= c1[2])
              scan(t);
          }
        if (found.size() >= ask_n || r >= extent)
          break;
        r *= 2.0;
      }
      const std::size_t keep = std::min(ask_n, found.size());
      std::partial_sort(found.begin(), found.begin() + keep, found.end());
      found.resize(keep);
      return found;
    };
    // Rows `few` of a tile (rows whose neighbours may lie outside its box) get their exact
    // neighbours from the whole cloud. The nodes they name that are not rows yet join the halo;
    // those among a row's k nearest get exact neighbours of their own (their H_p and frames are
    // the one piece's), level after level for own_search_depth levels, as a stray's decision
    // reads its k nearest' H_p and, in its second round, whether they were strays, which reads
    // theirs. The others join without neighbours (no frame: positions for the PCA).
    const auto searchOnTheirOwn = [&](const Tile& tile,
                                      std::size_t core,
                                      double reach,
                                      const std::vector<std::size_t>& few,
                                      detail::PointRows& rows,
                                      std::vector<index_t>& halo,
                                      std::vector<std::uint8_t>& from_done,
                                      detail::NeighbourTable& table) {
      std::unordered_map<std::uint32_t, index_t> row_of_node;
      for (std::size_t i = 0; i < halo.size(); ++i)
        row_of_node.emplace(static_cast<std::uint32_t>(halo[i]), static_cast<index_t>(core + i));
      const auto rowOf = [&](std::uint32_t node) {
        if (node >= tile.first && node < tile.first + core)
          return static_cast<index_t>(node - tile.first);
        const auto it = row_of_node.find(node);
        if (it != row_of_node.end())
          return it->second;
        const auto r = static_cast<index_t>(rows.xyz.size());
        rows.xyz.push_back(whole.xyz[node]);
        rows.finite.push_back(1);
        halo.push_back(static_cast<index_t>(node));
        from_done.push_back(tiles[tileOfNode(node)].round < tile.round);
        row_of_node.emplace(node, r);
        return r;
      };
      std::map<std::size_t, std::vector<std::pair<float, index_t>>> answers; // row -> neighbours
      std::vector<std::size_t> level = few;
      const std::size_t first_added = rows.xyz.size();
      std::vector<std::uint8_t> queued; // per row added: searched, or to be
      for (int depth = 0; depth < own_search_depth && !level.empty(); ++depth) {
        // The level's searches in parallel, then their nodes made rows in order.
        std::vector<std::vector<std::pair<float, std::uint32_t>>> found(level.size());
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1)
        for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(level.size()); ++i) {
          const std::size_t r = level[static_cast<std::size_t>(i)];
          const std::size_t node = r < core ? tile.first + r : halo[r - core];
          // From the row's farthest so far (its ask nearest then lie within), else the tile's
          // typical reach.
          const double start = r < table.rows() && table.count(r) > 0
                                 ? std::sqrt(double(table.sqr_distances[table.offsets[r + 1] - 1]))
                                 : reach;
          found[static_cast<std::size_t>(i)] = nearestInWhole(node, start, ask);
        }
        std::vector<std::size_t> next;
        for (std::size_t i = 0; i < level.size(); ++i) {
          auto& mine = answers[level[i]];
          for (std::size_t j = 0; j < found[i].size(); ++j) {
            const auto [d, q] = found[i][j];
            const auto qr = static_cast<std::size_t>(rowOf(q));
            mine.emplace_back(d, static_cast<index_t>(qr));
            // A row added here among the H_p's nearest: its own neighbours at the next level
            // (the stray rule reads only those; the rest are positions for the PCA).
            queued.resize(rows.xyz.size(), 0);
            if (depth + 1 < own_search_depth && qr >= first_added && !queued[qr] &&
                j < static_cast<std::size_t>(params.k)) {
              queued[qr] = 1;
              next.push_back(qr);
            }
          }
        }
        level = std::move(next);
      }
      // The table again, with the answers in place of the old rows and the new rows after.
      detail::NeighbourTable t;
      t.offsets.assign(rows.xyz.size() + 1, 0);
      for (std::size_t r = 0; r < rows.xyz.size(); ++r) {
        const auto it = answers.find(r);
        if (it != answers.end())
          for (const auto& [d, q] : it->second) {
            t.indices.push_back(q);
            t.sqr_distances.push_back(d);
          }
        else if (r < table.rows())
          for (std::size_t j = table.offsets[r]; j < table.offsets[r + 1]; ++j) {
            t.indices.push_back(table.indices[j]);
            t.sqr_distances.push_back(table.sqr_distances[j]);
          }
        t.offsets[r + 1] = t.indices.size();
      }
      table = std::move(t);
    };
    // The cloud's median H_p, which the stray rule compares with (a tile's own rows, dust and
    // all, are not the cloud's), and its share of terraced neighbourhoods (depth steps, which the
    // tiles then mend or not alike): over about 16,384 points spread evenly over the nodes, each
    // with its exact nearest in the whole cloud. In one piece the median is of every framed
    // point's, the share of every 16th row's.
    double cloud_median = 0.0;
    detail::DepthSteps depth_steps;
    const Eigen::Vector3f sensor_origin = source.sensorOrigin();
    const Eigen::Vector3f sensor_axis = source.sensorAxis().normalized();
    if (n > 0) {
      const std::size_t stride = std::max<std::size_t>(1, n / 16384);
      const std::size_t samples = (n + stride - 1) / stride;
      for (std::size_t t = 0; t < tiles.size(); ++t) // before the parallel loop reads them
        tileReach(t);
      std::vector<float> h_p(samples, std::numeric_limits<float>::quiet_NaN());
      // Each sample's terrace test (DepthTerrace; `looked` 0 where it had too few neighbours).
      std::vector<detail::DepthTerrace> terrace_of(samples);
      std::vector<std::uint8_t> looked(samples, 0);
      const auto k_h = static_cast<std::size_t>(params.k);
      const std::size_t k_ask = std::max(ask, k_h);
      const Eigen::Vector3d o = sensor_origin.cast<double>(), a = sensor_axis.cast<double>();
#pragma omp parallel num_threads(threads)
      {
        std::vector<Eigen::Vector3d> offsets;
        std::vector<double> depth;
#pragma omp for schedule(dynamic, 64)
        for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(samples); ++i) {
          const std::size_t node = static_cast<std::size_t>(i) * stride;
          const auto found = nearestInWhole(node, reach_of[tileOfNode(node)], k_ask);
          if (found.size() < 2)
            continue;
          const std::size_t h_count = std::min(k_h, found.size());
          double sum = 0.0;
          for (std::size_t j = 0; j < h_count; ++j)
            sum += std::sqrt(static_cast<double>(found[j].first));
          const double h = sum / double(h_count);
          h_p[static_cast<std::size_t>(i)] = static_cast<float>(h);
          if (found.size() >= 8) {
            const Eigen::Vector3d p = whole.xyz[node].cast<double>();
            offsets.clear();
            for (const auto& [d, q] : found)
              offsets.push_back(whole.xyz[q].cast<double>() - p);
            terrace_of[static_cast<std::size_t>(i)] = detail::terraceOf(
              offsets, a, h, detail::depth_step_tolerance * (p - o).norm(), depth);
            looked[static_cast<std::size_t>(i)] = 1;
          }
        }
      }
      std::size_t step_sampled = 0;
      std::vector<double> steps, roughness;
      for (std::size_t i = 0; i < samples; ++i)
        if (looked[i]) {
          ++step_sampled;
          if (terrace_of[i].terraced) {
            steps.push_back(terrace_of[i].step / terrace_of[i].h);
            roughness.push_back(terrace_of[i].roughness);
          }
        }
      depth_steps = detail::depthStepsOf(std::move(steps), std::move(roughness), step_sampled);
      h_p.erase(std::remove_if(h_p.begin(), h_p.end(), [](float x) { return !(x > 0.f); }),
                h_p.end());
      cloud_median = detail::medianOf(h_p);
    }
    result.depth_step_share = depth_steps.share;
    result.depth_step = depth_steps.step;
    result.depth_step_roughness = depth_steps.roughness;
    const bool mend_depth_steps = params.mend_depth_steps && depth_steps.mend();
    // The farthest of row r's neighbours where a point outside the loaded box [blo, bhi] could be
    // nearer (its neighbours are then not certain to be exact), else -1.
    const auto farIfCut = [&](const detail::NeighbourTable& table,
                              const detail::PointRows& rows,
                              std::size_t r,
                              const Eigen::Vector3d& blo,
                              const Eigen::Vector3d& bhi) {
      const double far = table.count(r) < ask
                           ? std::numeric_limits<double>::infinity()
                           : std::sqrt(double(table.sqr_distances[table.offsets[r + 1] - 1]));
      double margin = std::numeric_limits<double>::infinity();
      for (int a = 0; a < 3; ++a)
        margin = std::min({ margin, rows.xyz[r][a] - blo[a], bhi[a] - rows.xyz[r][a] });
      return far >= margin * (1.0 - 1e-6) ? far : -1.0;
    };
    // One tile's work: its rows' records and its claims on done tiles' slots, as bytes (what a
    // process sends the others under MPI).
    auto computeTile = [&](std::size_t ti, std::vector<char>& bytes) {
      Tile& tile = tiles[ti];
      const std::size_t core = tile.count;
      const Eigen::Vector3d tlo = grid.tileLo(tile.cell);
      const Eigen::Vector3d thi = tlo + Eigen::Vector3d::Constant(grid.size);
      const double reach = tileReach(ti);
      double h = reach > 0 ? 3.0 * reach : grid.size / 8;
      const double h_cap = 2.0 * grid.size;
      detail::PointRows rows;
      detail::NeighbourTable table;
      std::vector<index_t> halo;           // nodes of the halo, after the core's rows
      std::vector<std::uint8_t> from_done; // per halo node: its tile is done (final frame)
      std::uint64_t inexact = 0;
      std::size_t widenings = 0;
      std::vector<std::size_t> inexact_rows; // core rows whose neighbours may lie outside
      for (;;) {
        halo.clear();
        from_done.clear();
        const Eigen::Vector3d blo = tlo - Eigen::Vector3d::Constant(h);
        const Eigen::Vector3d bhi = thi + Eigen::Vector3d::Constant(h);
        const auto tiles_out = static_cast<std::int64_t>(std::ceil(h / grid.size));
        eachNeighbour(tile, tiles_out, [&](std::size_t o) {
          const Tile& other = tiles[o];
          eachNodeInSubsMeeting(
            other, grid.tileLo(other.cell), grid.size, blo, bhi, [&](std::size_t node) {
              const Eigen::Vector3f& p = whole.xyz[node];
              if (p.x() >= blo.x() && p.x() <= bhi.x() && p.y() >= blo.y() && p.y() <= bhi.y() &&
                  p.z() >= blo.z() && p.z() <= bhi.z()) {
                halo.push_back(static_cast<index_t>(node));
                from_done.push_back(other.round < tile.round);
              }
            });
        });
        rows.xyz.assign(whole.xyz.begin() + tile.first, whole.xyz.begin() + tile.first + core);
        for (const index_t q : halo)
          rows.xyz.push_back(whole.xyz[q]);
        rows.finite.assign(rows.xyz.size(), 1);
        detail::NeighbourQuery query{ static_cast<int>(ask), 0.0 };
        query.centre = &centre;
        table = detail::searchNeighbours(rows, query, threads);
        // Exact where the farthest of a core point's neighbours is nearer than anything
        // outside the loaded box can be.
        const bool everything = rows.size() == usable;
        double worst = 0;
        inexact = 0;
        inexact_rows.clear();
        for (std::size_t r = 0; r < core && !everything; ++r) {
          const double far = farIfCut(table, rows, r, blo, bhi);
          if (far >= 0.0) {
            ++inexact;
            worst = std::max(worst, far);
            inexact_rows.push_back(r);
          }
        }
        // A few points far from the rest (strays: dust, a far outlier) are searched on their own
        // (below): widening the halo for them loaded up to 125 tiles' points for one stray.
        if (inexact == 0 || h >= h_cap || inexact <= few_inexact(core))
          break;
        ++widenings;
        h = std::min(h_cap, std::max(2.0 * h, std::isfinite(worst) ? 1.01 * worst : h_cap));
      }

      {
        // The few core rows left inexact, and the halo points among any core row's H_p nearest
        // whose own neighbours may lie outside the box (the stray rule compares a point's H_p
        // with theirs), are searched on their own.
        const bool few = inexact_rows.size() <= few_inexact(core);
        const Eigen::Vector3d blo = tlo - Eigen::Vector3d::Constant(h);
        const Eigen::Vector3d bhi = thi + Eigen::Vector3d::Constant(h);
        std::vector<std::uint8_t> listed(rows.size(), 0);
        std::vector<std::size_t> own;
        if (few)
          for (const std::size_t r : inexact_rows) {
            listed[r] = 1;
            own.push_back(r);
          }
        for (std::size_t r = 0; r < core && rows.size() < usable; ++r)
          for (std::size_t j = table.offsets[r];
               j < std::min(table.offsets[r + 1], table.offsets[r] + std::size_t(params.k));
               ++j) {
            const auto q = static_cast<std::size_t>(table.indices[j]);
            if (q < core || listed[q])
              continue;
            if (farIfCut(table, rows, q, blo, bhi) >= 0.0) {
              listed[q] = 1;
              own.push_back(q);
            }
          }
        if (!own.empty()) {
          searchOnTheirOwn(tile, core, reach, own, rows, halo, from_done, table);
          if (few)
            inexact = 0;
        }
      }
      const detail::FrameScale frame_scale{ static_cast<std::size_t>(params.k) };
      // Depth steps mended as in one piece: the frames see the terraced rows moved.
      detail::DepthSteps tile_steps;
      detail::PointRows moved;
      if (mend_depth_steps)
        moved = detail::mendDepthSteps(
          rows, table, frame_scale, sensor_origin, sensor_axis, threads, tile_steps, core);
      const detail::PointRows& framed_rows = mend_depth_steps ? moved : rows;
      detail::LocalFrames frames =
        detail::estimateLocalFrames(framed_rows, table, nullptr, threads, frame_scale);
      // The records of the halo points of tiles done before (their final frames and links).
      std::vector<FrameRecord> done_rec(halo.size());
      for (std::size_t i = 0; i < halo.size();) {
        if (!from_done[i]) {
          ++i;
          continue;
        }
        std::size_t j = i + 1; // a run of consecutive nodes, read at once
        while (j < halo.size() && from_done[j] && halo[j] == halo[j - 1] + 1)
          ++j;
        frames_file.readAt(std::uint64_t(halo[i]) * sizeof(FrameRecord),
                           done_rec.data() + i,
                           (j - i) * sizeof(FrameRecord));
        i = j;
      }
      // Strays (detail::rejectStrays) among the core and the halo points not done yet, against
      // the cloud's median H_p (cloud_median); a done point keeps its tile's decision (without
      // a frame there, none here). A halo point judged here and otherwise in its own tile may be
      // named by a link: such links are taken out once every tile is done.
      std::uint64_t strays = 0;
      if (params.reject_strays) {
        std::vector<std::uint8_t> judged(rows.size(), 1);
        for (std::size_t i = 0; i < halo.size(); ++i)
          if (from_done[i]) {
            judged[core + i] = 0;
            frames.valid[core + i] = frames.valid[core + i] && done_rec[i].valid;
          }
        detail::rejectStrays(table, frame_scale, threads, frames, &judged, cloud_median);
        for (std::size_t r = 0; r < core; ++r)
          strays += frames.stray[r];
      }
      // Halo points of tiles done before keep those tiles' frames, and Alg. 1 starts there.
      std::vector<index_t> preset;
      std::vector<detail::FixedLink> fixed;
      std::vector<std::uint8_t> preset_mutual; // per preset row: its record's mutual bits
      for (std::size_t m = 0; m < halo.size(); ++m) {
        if (!from_done[m])
          continue;
        const FrameRecord& f = done_rec[m];
        const std::size_t r = core + m;
        if (!f.valid || !frames.valid[r]) {
          frames.valid[r] = frames.valid[r] && f.valid;
          continue;
        }
        frames.alpha1[r] = Eigen::Vector3f(f.a1[0], f.a1[1], f.a1[2]);
        frames.alpha2[r] = Eigen::Vector3f(f.a2[0], f.a2[1], f.a2[2]);
        frames.alpha3[r] = Eigen::Vector3f(f.a3[0], f.a3[1], f.a3[2]);
        frames.oriented[r] = f.oriented;
        preset.push_back(static_cast<index_t>(r));
        preset_mutual.push_back(f.mutual);
        // Its mutual links stay as they were made: into this tile, matched first; elsewhere,
        // the slot is taken. Its other slots may still find a mate here, as in one piece.
        // A mate here that this tile found a stray is no mate (the link goes at the end).
        for (int sl = 0; sl < 4; ++sl) {
          const auto g = static_cast<std::size_t>(f.link[sl]);
          const bool here = g >= tile.first && g < tile.first + core;
          if ((f.mutual >> sl & 1) && (!here || frames.valid[g - tile.first]))
            fixed.push_back({ static_cast<index_t>(r),
                              sl,
                              here ? static_cast<index_t>(g - tile.first) : index_t{ -1 } });
        }
      }
      detail::Links links =
        detail::alignFramesAndLink(rows, table, frames, params.links, threads, preset, fixed);
      // A done point's free slot that found a mate here: its link becomes that mate once the
      // round is done (applyRound: in the whole cloud's links and in its record, so that no
      // later tile takes the slot again).
      std::vector<Claim> claims;
      {
        const std::vector<index_t>* slot[4] = { &links.right, &links.left, &links.up, &links.down };
        const int opposite[4] = { 1, 0, 3, 2 };
        for (std::size_t i = 0; i < preset.size(); ++i) {
          const auto r = static_cast<std::size_t>(preset[i]);
          for (int sl = 0; sl < 4; ++sl) {
            const index_t q = (*slot[sl])[r];
            if ((preset_mutual[i] >> sl & 1) || static_cast<std::size_t>(q) >= core ||
                (*slot[opposite[sl]])[static_cast<std::size_t>(q)] != static_cast<index_t>(r))
              continue;
            claims.push_back({ halo[r - core],
                               sl,
                               static_cast<index_t>(tile.first + static_cast<std::size_t>(q)) });
          }
        }
      }
      if (params.orient)
        detail::orientTowardsViewpoint(
          rows, params.sensor_viewpoint ? source.sensorOrigin() : params.viewpoint, frames, links);
      // Two layers (overlapping scans not registered) on the core, as in one piece.
      const detail::TwoLayers layers = detail::twoLayers(framed_rows, table, frames, core);
      table = detail::NeighbourTable{};

      // The core's records.
      auto nodeOf = [&](index_t r) {
        return static_cast<std::size_t>(r) < core ? static_cast<index_t>(tile.first + r)
                                                  : halo[static_cast<std::size_t>(r) - core];
      };
      TileHeader head;
      head.tile = ti;
      head.records = core;
      head.claims = claims.size();
      head.inexact = inexact;
      head.halo = halo.size();
      head.widenings = widenings;
      head.linear = 0;
      head.strays = strays;
      for (std::size_t r = 0; r < core; ++r)
        head.linear += frames.valid[r] && frames.linear[r];
      head.two_sampled = layers.sampled;
      head.two_layers = layers.apart.size();
      head.depth_mended = tile_steps.mended;
      const std::size_t at = bytes.size();
      bytes.resize(at + sizeof head + core * sizeof(TileRecord) + claims.size() * sizeof(Claim) +
                   layers.apart.size() * sizeof(float));
      std::memcpy(bytes.data() + at, &head, sizeof head);
      auto* rec = reinterpret_cast<TileRecord*>(bytes.data() + at + sizeof head);
      const std::vector<index_t>* slot[4] = { &links.right, &links.left, &links.up, &links.down };
      const int opposite[4] = { 1, 0, 3, 2 };
      for (std::size_t r = 0; r < core; ++r) {
        TileRecord t{};
        FrameRecord& fr = t.frame;
        const bool valid = frames.valid[r] != 0;
        for (int c = 0; c < 3; ++c) {
          fr.a1[c] = valid ? frames.alpha1[r][c] : nan;
          fr.a2[c] = valid ? frames.alpha2[r][c] : nan;
          fr.a3[c] = valid ? frames.alpha3[r][c] : nan;
        }
        t.scale = valid ? frames.scale[r] : nan;
        t.curvature = valid ? frames.curvature[r] : nan;
        fr.valid = valid;
        fr.oriented = valid ? frames.oriented[r] : 0;
        fr.mutual = 0;
        for (int sl = 0; sl < 4; ++sl) {
          const index_t q = (*slot[sl])[r];
          fr.link[sl] = valid ? nodeOf(q) : static_cast<index_t>(tile.first + r);
          if (valid && q != static_cast<index_t>(r) &&
              (*slot[opposite[sl]])[static_cast<std::size_t>(q)] == static_cast<index_t>(r))
            fr.mutual |= static_cast<std::uint8_t>(1 << sl);
        }
        std::memcpy(rec + r, &t, sizeof t);
      }
      std::memcpy(bytes.data() + at + sizeof head + core * sizeof(TileRecord),
                  claims.data(),
                  claims.size() * sizeof(Claim));
      std::memcpy(bytes.data() + at + sizeof head + core * sizeof(TileRecord) +
                    claims.size() * sizeof(Claim),
                  layers.apart.data(),
                  layers.apart.size() * sizeof(float));
    };

    // The records of a round's tiles, all of them, in tile order: the frames file, the whole
    // cloud's arrays and the output's buckets; then the claims, in tile order (the first claim
    // of a slot wins). The same whether the tiles were done here or spread over processes.
    const bool keeps_output = !params.exchange || params.exchange->rank() == 0;
    if (keeps_output) {
      for (std::vector<index_t>* l : { &whole.left, &whole.right, &whole.up, &whole.down })
        resizeLarge(*l, n);
      resizeLarge(whole.valid, n);
      resizeLarge(whole.scale, n);
    }
    std::size_t tiles_done = 0;
    std::uint64_t two_sampled = 0;
    std::vector<float> two_apart; // the tiles' two-layer separations, in tile order
    auto applyRound = [&](const std::vector<char>& bytes) {
      std::vector<std::pair<std::size_t, std::size_t>> parts; // tile, offset of its header
      for (std::size_t at = 0; at < bytes.size();) {
        TileHeader head;
        std::memcpy(&head, bytes.data() + at, sizeof head);
        parts.emplace_back(head.tile, at);
        at += sizeof head + head.records * sizeof(TileRecord) + head.claims * sizeof(Claim) +
              head.two_layers * sizeof(float);
      }
      std::sort(parts.begin(), parts.end());
      std::vector<TileRecord> recs;
      std::vector<FrameRecord> frec;
      for (const auto& [ti, at] : parts) {
        TileHeader head;
        std::memcpy(&head, bytes.data() + at, sizeof head);
        const Tile& tile = tiles[ti];
        result.inexact_points += head.inexact;
        result.halo_points += head.halo;
        result.halo_widenings += head.widenings;
        result.linear_points += head.linear;
        result.strays += head.strays;
        result.depth_steps_mended += head.depth_mended;
        two_sampled += head.two_sampled;
        const std::size_t apart_at =
          at + sizeof head + head.records * sizeof(TileRecord) + head.claims * sizeof(Claim);
        const std::size_t before = two_apart.size();
        two_apart.resize(before + head.two_layers);
        std::memcpy(
          two_apart.data() + before, bytes.data() + apart_at, head.two_layers * sizeof(float));
        recs.resize(head.records);
        std::memcpy(
          recs.data(), bytes.data() + at + sizeof head, head.records * sizeof(TileRecord));
        frec.resize(head.records);
        for (std::size_t r = 0; r < head.records; ++r) {
          const TileRecord& t = recs[r];
          const FrameRecord& fr = t.frame;
          frec[r] = fr;
          const std::size_t node = tile.first + r;
          // The node's copies: rows that repeat its point.
          const auto copy_begin = std::lower_bound(
            copies.begin(), copies.end(), std::make_pair(static_cast<std::uint32_t>(node), 0u));
          auto copy_end = copy_begin;
          while (copy_end != copies.end() && copy_end->first == node)
            ++copy_end;
          result.valid += fr.valid * (1 + static_cast<std::uint64_t>(copy_end - copy_begin));
          if (!keeps_output)
            continue;
          whole.right[node] = fr.link[0];
          whole.left[node] = fr.link[1];
          whole.up[node] = fr.link[2];
          whole.down[node] = fr.link[3];
          whole.valid[node] = fr.valid;
          whole.scale[node] = t.scale;
          OutRecord o{};
          o.row = static_cast<std::uint32_t>(row_of[node]);
          o.node = static_cast<std::uint32_t>(node);
          FrameRow& f = o.f;
          f.x = whole.xyz[node].x();
          f.y = whole.xyz[node].y();
          f.z = whole.xyz[node].z();
          for (int c = 0; c < 3; ++c) {
            f.normal[c] = fr.a3[c];
            f.u[c] = fr.a1[c];
            f.v[c] = fr.a2[c];
          }
          f.scale = t.scale;
          f.curvature = t.curvature;
          f.left = f.right = f.up = f.down = 0; // the whole cloud's links, when written
          f.valid = fr.valid;
          f.oriented = fr.oriented;
          out.add(o.row / bucket_rows, o);
          for (auto c = copy_begin; c != copy_end; ++c) {
            OutRecord copy = o;
            copy.row = c->second;
            out.add(copy.row / bucket_rows, copy);
          }
        }
        frames_file.writeAt(std::uint64_t(tile.first) * sizeof(FrameRecord),
                            frec.data(),
                            frec.size() * sizeof(FrameRecord));
        report("estimating tiles", double(++tiles_done) / double(tiles.size()));
      }
      std::vector<index_t>* whole_slot[4] = { &whole.right, &whole.left, &whole.up, &whole.down };
      for (const auto& [ti, at] : parts) {
        TileHeader head;
        std::memcpy(&head, bytes.data() + at, sizeof head);
        std::vector<Claim> claims(head.claims);
        std::memcpy(claims.data(),
                    bytes.data() + at + sizeof head + head.records * sizeof(TileRecord),
                    head.claims * sizeof(Claim));
        for (const Claim& c : claims) {
          const std::uint64_t pos = std::uint64_t(c.p) * sizeof(FrameRecord);
          FrameRecord f;
          frames_file.readAt(pos, &f, sizeof f);
          if (f.mutual >> c.slot & 1)
            continue; // claimed in this round by a tile before
          f.link[c.slot] = c.q;
          f.mutual |= static_cast<std::uint8_t>(1 << c.slot);
          frames_file.writeAt(pos, &f, sizeof f);
          if (keeps_output)
            (*whole_slot[c.slot])[static_cast<std::size_t>(c.p)] = c.q;
          ++result.claimed_links;
        }
      }
    };

    for (std::size_t first = 0; first < schedule.size();) {
      std::size_t last = first;
      while (last < schedule.size() && tiles[schedule[last]].round == tiles[schedule[first]].round)
        ++last;
      std::vector<char> mine;
      const int ranks = params.exchange ? params.exchange->size() : 1;
      const int rank = params.exchange ? params.exchange->rank() : 0;
      for (std::size_t j = first; j < last; ++j)
        if (static_cast<int>((j - first) % static_cast<std::size_t>(ranks)) == rank)
          computeTile(schedule[j], mine);
      applyRound(params.exchange ? params.exchange->allGather(mine) : mine);
      first = last;
    }

    out.flushAll();
    {
      const detail::TwoLayers layers =
        detail::twoLayersOf(std::move(two_apart), static_cast<std::size_t>(two_sampled));
      result.two_layer_share = layers.share;
      result.two_layer_separation = layers.separation;
    }
    result.seconds_estimation = seconds(t0);
    if (!keeps_output)
      return result; // rank 0 links and writes

    // A link to a point without a frame: a halo point that one tile framed and its own tile
    // found a stray (or the other way round). In one piece no link names such a point.
    for (std::size_t node = 0; node < n; ++node)
      for (std::vector<index_t>* l : { &whole.left, &whole.right, &whole.up, &whole.down }) {
        index_t& q = (*l)[node];
        if (whole.valid[node] && !whole.valid[static_cast<std::size_t>(q)]) {
          q = static_cast<index_t>(node);
          ++result.links_to_strays;
        }
      }

    // 4. Ribbons over the whole cloud.
    t0 = std::chrono::steady_clock::now();
    report("linking ribbons", 0.0);
    RibbonSet u, v;
    result.has_u = params.want_u;
    result.has_v = params.want_v;
    if (params.want_u) {
      u = detail::linkRibbonsOnLinks(whole, RibbonDirection::u, params.linker);
      result.u = computeRibbonStatistics(u, whole);
    }
    if (params.want_v) {
      v = detail::linkRibbonsOnLinks(whole, RibbonDirection::v, params.linker);
      result.v = computeRibbonStatistics(v, whole);
    }
    if (params.want_u && params.want_v)
      result.uv_abs_cos = meanUVAbsCos(u, v, whole);
    result.float_step_over_spacing = floatStepOverSpacing(whole);
    // The links stay for the rows (a later tile may have changed a done tile's): 16 bytes a point.
    std::vector<index_t> final_links[4] = {
      std::move(whole.left), std::move(whole.right), std::move(whole.up), std::move(whole.down)
    };
    whole = RibbonGraph{};
    for (std::size_t node = 0; node < n; ++node) {
      const auto own = tileOfNode(node);
      for (const auto& l : final_links) {
        const auto q = static_cast<std::size_t>(l[node]);
        result.cross_tile_links += q != node && tileOfNode(q) != own;
      }
    }
    for (RibbonSet* s : { &u, &v }) {
      std::vector<index_t>().swap(s->ribbon_of);
      std::vector<index_t>().swap(s->position_of);
    }
    result.seconds_linking = seconds(t0);

    // 5. The rows in row order, bucket after bucket; then the ribbons.
    t0 = std::chrono::steady_clock::now();
    report("writing", 0.0);
    writer.begin(result.rows, u.size() + v.size());
    std::vector<OutRecord> recs;
    std::vector<FrameRow> out_rows;
    for (std::size_t b = 0; b < buckets; ++b) {
      const std::size_t first = b * bucket_rows;
      const std::size_t count = std::min<std::size_t>(bucket_rows, result.rows - first);
      out_rows.resize(count);
      for (std::size_t i = 0; i < count; ++i) {
        // A row without a node (not finite), as RibbonEstimation writes it.
        FrameRow& f = out_rows[i];
        f.x = f.y = f.z = nan;
        for (int c = 0; c < 3; ++c)
          f.normal[c] = f.u[c] = f.v[c] = nan;
        f.scale = f.curvature = nan;
        f.left = f.right = f.up = f.down = static_cast<index_t>(first + i);
        f.valid = f.oriented = 0;
      }
      out.read(b, recs);
      for (const OutRecord& o : recs) {
        FrameRow f = o.f;
        f.left = row_of[final_links[0][o.node]];
        f.right = row_of[final_links[1][o.node]];
        f.up = row_of[final_links[2][o.node]];
        f.down = row_of[final_links[3][o.node]];
        if (!f.valid) // without a frame, a point's later row links to itself, as the first does
          f.left = f.right = f.up = f.down = static_cast<index_t>(o.row);
        out_rows[o.row - first] = f;
      }
      writer.frames(out_rows.data(), count);
      report("writing", double(b + 1) / double(buckets + 1));
    }
    std::vector<index_t> ribbon_rows;
    for (const RibbonSet* s : { &u, &v })
      for (std::size_t r = 0; r < s->size(); ++r) {
        const RibbonView rib = (*s)[r];
        ribbon_rows.resize(rib.size());
        for (std::size_t i = 0; i < rib.size(); ++i)
          ribbon_rows[i] = row_of[rib[i]];
        writer.ribbon(s->direction, ribbon_rows.data(), ribbon_rows.size());
      }
    writer.commit();
    result.seconds_writing = seconds(t0);
    report("writing", 1.0);
  }
  return result;
}

} // namespace pcl_ribbons
