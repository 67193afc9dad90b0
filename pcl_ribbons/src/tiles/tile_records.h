// Internal to the tiles (docs/design.md, "Tiles"): records on disk, the tiles' grid, a tile's
// sub-cells.
#pragma once

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/tiled_ribbons.h>

#include "scratch_file.h"

namespace pcl_ribbons {
namespace tiles {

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

  /** read(), then the key's chunks given back to the file system (never read again). */
  void readOnce(std::size_t key, std::vector<Rec>& out)
  {
    read(key, out);
    for (const Chunk& c : chunks_[key])
      file_.release(c.offset, c.count * sizeof(Rec));
    std::vector<Chunk>().swap(chunks_[key]);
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

/** A BinRecord's given normal and direction (NaN where not given), binned beside it. */
struct VectorRecord
{
  float normal[3], direction[3];
};

/**
 * A row's frame waiting in its bucket to be written. Its position is the node's (kept in the
 * run) and its links the whole cloud's at the end (a later tile may change one), so neither is
 * stored: 56 bytes a row instead of a FrameRow's 84.
 */
struct OutRecord
{
  std::uint32_t row, node;
  float normal[3], u[3], v[3];
  float scale, curvature;
  std::uint8_t valid, oriented;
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
  /** The depth steps' share, step and roughness the tile's run took (the cloud's). */
  double depth_share, depth_step, depth_roughness;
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

inline std::array<int, 3>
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

/** Tiles a run may have: 2 KB each for its sub-cells. */
constexpr std::size_t max_tiles = std::size_t{ 1 } << 16;

/**
 * Binning finds a point's bin in an array over the grid's box where the box has at most this many
 * cells (16 MB), else by a hash lookup.
 */
constexpr std::int64_t dense_bin_cells = std::int64_t{ 1 } << 22;

/**
 * Every process's `mine`, in rank order (this process's alone without an exchange); sent as
 * bytes, so for trivially copyable types only.
 */
template<typename T>
std::vector<T>
gathered(const std::vector<T>& mine, TileExchange* exchange)
{
  static_assert(std::is_trivially_copyable_v<T>, "gathered sends T as its bytes");
  if (!exchange || exchange->size() <= 1)
    return mine;
  std::vector<char> bytes(mine.size() * sizeof(T));
  detail::copyBytes(bytes.data(), mine.data(), bytes.size());
  bytes = exchange->allGather(bytes);
  std::vector<T> all(bytes.size() / sizeof(T));
  detail::copyBytes(all.data(), bytes.data(), all.size() * sizeof(T));
  return all;
}

/**
 * The rows this process reads: the whole source (to its end) alone or on one rank, its
 * rowsOfRank with an exchange of several.
 */
inline RowRange
ownRows(const PointSource& source, const TileExchange* exchange)
{
  if (!exchange || exchange->size() <= 1)
    return { 0, std::numeric_limits<std::uint64_t>::max() };
  return rowsOfRank(source.rows(), exchange->rank(), exchange->size());
}

/** The rows of a RowRange, a block at a time (to the source's end where the range is longer). */
class RangeReader
{
public:
  RangeReader(PointSource& source, RowRange range)
    : source_(source)
    , left_(range.count)
  {
    if (range.first == 0)
      source.rewind();
    else
      source.seek(range.first);
  }
  /** PointSource::readWithVectors of at most `max` of the range's rows; 0 at its end. */
  std::size_t read(float* xyz, float* normals, float* directions, std::size_t max)
  {
    const auto ask = static_cast<std::size_t>(std::min<std::uint64_t>(max, left_));
    if (ask == 0)
      return 0;
    const std::size_t n = normals || directions
                            ? source_.readWithVectors(xyz, normals, directions, ask)
                            : source_.read(xyz, ask);
    left_ -= n;
    return n;
  }

private:
  PointSource& source_;
  std::uint64_t left_;
};

/**
 * Reads this process's rows once (ownRows): the rows read, and the bounds and count of the
 * usable points; with an exchange of several, the whole source's, every process's added
 * (collective).
 */
SourceBounds scanBounds(PointSource& source, TileExchange* exchange);

/** A number as a message shows it. */
inline std::string
number(double x)
{
  std::ostringstream o;
  o << x;
  return o.str();
}

inline double
seconds(const std::chrono::steady_clock::time_point& t0)
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

} // namespace tiles
} // namespace pcl_ribbons
