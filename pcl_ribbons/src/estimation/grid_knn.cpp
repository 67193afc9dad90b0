// Stage "neighbours": the exact k nearest on a grid of cells (gridNearest; docs/design.md, "k-NN").
#include "grid_knn.h"
#include <pcl_ribbons/detail/large_buffers.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "float_points.h"
#include "knn_loops.h"
#include "radix_sort.h"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace pcl_ribbons {
namespace detail {

namespace {
std::atomic<bool> baseline_knn_loops{ false };
} // namespace

void
useBaselineKnnLoops(bool baseline)
{
  baseline_knn_loops.store(baseline);
}

namespace {

std::uint64_t
cellKey(std::int64_t x, std::int64_t y, std::int64_t z)
{
  return spreadBits(static_cast<std::uint64_t>(x)) |
         spreadBits(static_cast<std::uint64_t>(y)) << 1 |
         spreadBits(static_cast<std::uint64_t>(z)) << 2;
}

/**
 * The typical distance to the ask-th nearest (the upper quartile over a sample of rows, not the
 * median: where the spacing varies, as in a scan, more rows are then answered on the first try;
 * chosen as measured: docs/tuning.md), from a tree over every 16th point: among those, the
 * ask/16-th nearest is about as far as the ask-th among all on a surface or in a volume sampled
 * evenly enough.
 */
class ReachSampler
{
public:
  ReachSampler(const float* xyz, std::size_t m, std::size_t ask)
    : xyz_(xyz)
    , points_{ xyz, m / step }
    , j_(std::max<std::size_t>(1, (ask + step / 2) / step))
    , tree_(3, points_, nanoflann::KDTreeSingleIndexAdaptorParams(16))
  {
    if (points_.count >= 64 + j_)
      tree_.buildIndex();
  }

  /** 0 where there are too few points. */
  template<typename RowOf>
  double typical(std::size_t rows, const RowOf& rowOf) const
  {
    if (points_.count < 64 + j_ || rows == 0)
      return 0.0;
    const std::size_t samples = std::min<std::size_t>(rows, 1024);
    std::vector<float> reach;
    reach.reserve(samples);
    std::vector<std::uint32_t> idx(j_ + 1);
    std::vector<float> dst(j_ + 1);
    for (std::size_t s = 0; s < samples; ++s) {
      const float* q = xyz_ + 3 * static_cast<std::size_t>(rowOf(s * rows / samples));
      // The row itself may or may not be in the tree: take the (j+1)-th, an upper bound.
      nanoflann::KNNResultSet<float, std::uint32_t> result(j_ + 1);
      result.init(idx.data(), dst.data());
      tree_.findNeighbors(result, q, nanoflann::SearchParams());
      if (result.size() == j_ + 1)
        reach.push_back(dst[j_]);
    }
    if (reach.empty())
      return 0.0;
    std::nth_element(reach.begin(), reach.begin() + reach.size() * 3 / 4, reach.end());
    return std::sqrt(static_cast<double>(reach[reach.size() * 3 / 4]));
  }

private:
  static constexpr std::size_t step = 16;
  const float* xyz_;
  FloatPoints<3 * step> points_; ///< every step-th point
  std::size_t j_;
  FloatTree<3 * step> tree_;
};

/**
 * Cell width against the typical reach of the ask-th nearest. Wider cells answer more rows on
 * the first try but compare each with more points (docs/design.md, "k-NN"); chosen as measured:
 * docs/tuning.md.
 */
constexpr double cell_per_reach = 1.0;

/** A 27-cell block holding more points than this many times `ask` is left to the tree. */
constexpr std::size_t crowded_block = 16;

/** Levels of grids at most, and the fewest rows left that take another. */
constexpr int levels = 3;
constexpr std::size_t min_level_rows = 256;

/** The widest block a row left by its 27 cells takes: `widest` cells each way (7 across). */
constexpr int widest = 3;

/** The ranges of the points of a block of cells (CellGrid::findBlock), and how many they are. */
struct Block
{
  std::vector<std::uint32_t> begin, end;
  std::size_t total = 0;
};

/** What CellGrid::findBlock found: a block, or one with fewer than ask points, or crowded. */
enum class Found { block, sparse, crowded };

/**
 * One level of gridNearest: cells `width` wide over the points' box, the points sorted by their
 * cell's Morton key, the cells that hold points, and a hash from a cell's key to the cell.
 */
struct CellGrid
{
  CellGrid(const float* xyz_in,
           std::size_t m_in,
           std::size_t ask_in,
           const double lo_in[3],
           double width_in)
    : xyz(xyz_in)
    , m(m_in)
    , ask(ask_in)
    , lo(lo_in)
    , width(width_in)
  {
  }

  const float* xyz;
  std::size_t m;
  std::size_t ask;
  const double* lo;
  double width;
  std::int64_t cells_along[3];
  int bits = 0;
  std::vector<std::uint32_t> order;      ///< the points' rows, in cell order
  std::vector<std::uint64_t> cell_key;   ///< the cells' keys, ascending
  std::vector<std::uint32_t> cell_start; ///< where each cell's points start in `order`; then m
  std::size_t cells = 0;
  std::vector<float> px, py, pz; ///< the points' coordinates in cell order
  std::size_t slots = 16;
  int slot_bits = 0;
  std::vector<std::uint32_t> table; ///< open addressing: 0 = empty, else cell + 1

  /** The grid over the box up to `hi`; false, building nothing, where it has too many cells. */
  bool build(const double hi[3], int threads)
  {
    if (!countCells(hi))
      return false;
    makeCells(sortByCell(threads), threads);
    makeHash();
    return true;
  }

  /** Cells along each axis, and the bits of the widest; false where there are too many. */
  bool countCells(const double hi[3])
  {
    for (int a = 0; a < 3; ++a) {
      // Cell coordinates stay inside 21 bits (the Morton key; a scan 100 m across at 0.1 mm still
      // fits) and exact in the doubles; only cells that hold points are stored.
      const double along = width > 0.0 ? (hi[a] - lo[a]) / width : INFINITY;
      if (!(along < double(1 << 20)))
        return false;
      cells_along[a] = static_cast<std::int64_t>(along) + 1;
      int b = 1;
      while ((std::int64_t{ 1 } << b) < cells_along[a])
        ++b;
      bits = std::max(bits, b);
    }
    return true;
  }

  std::int64_t cellOf(const float* p, int a) const
  {
    const double u = (static_cast<double>(p[a]) - lo[a]) / width;
    return std::min<std::int64_t>(static_cast<std::int64_t>(u), cells_along[a] - 1);
  }

  /**
   * The points sorted by their cell's Morton key into `order` (stable: rows keep their order in
   * a cell, a radix sort); returns the keys in that order.
   */
  std::vector<std::uint64_t> sortByCell(int threads)
  {
    std::vector<std::uint64_t> key;
    resizeLarge(key, m, threads);
    resizeLarge(order, m, threads);
#pragma omp parallel for num_threads(threads) schedule(static)
    for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(m); ++i) {
      const float* p = xyz + 3 * i;
      key[i] = cellKey(cellOf(p, 0), cellOf(p, 1), cellOf(p, 2));
      order[i] = static_cast<std::uint32_t>(i);
    }
    stableRadixSort(key, order, 3 * bits, 11, threads);
    return key;
  }

  /** Cells: their keys and where their points start; the points' coordinates in cell order. */
  void makeCells(std::vector<std::uint64_t> key, int threads)
  {
    for (std::size_t i = 0; i < m; ++i)
      if (i == 0 || key[i] != key[i - 1]) {
        cell_key.push_back(key[i]);
        cell_start.push_back(static_cast<std::uint32_t>(i));
      }
    cell_start.push_back(static_cast<std::uint32_t>(m));
    std::vector<std::uint64_t>().swap(key);
    cells = cell_key.size();
    resizeLarge(px, m, threads);
    resizeLarge(py, m, threads);
    resizeLarge(pz, m, threads);
#pragma omp parallel for num_threads(threads) schedule(static)
    for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(m); ++i) {
      const float* p = xyz + 3 * static_cast<std::size_t>(order[i]);
      px[i] = p[0];
      py[i] = p[1];
      pz[i] = p[2];
    }
  }

  /** The hash from a cell's key to the cell, at least twice as many slots as cells. */
  void makeHash()
  {
    while (slots < 2 * cells)
      slots <<= 1;
    while ((std::size_t{ 1 } << slot_bits) < slots)
      ++slot_bits;
    table.assign(slots, 0);
    for (std::size_t c = 0; c < cells; ++c) {
      std::size_t s = slotOf(cell_key[c]);
      while (table[s] != 0)
        s = (s + 1) & (slots - 1);
      table[s] = static_cast<std::uint32_t>(c + 1);
    }
  }

  std::size_t slotOf(std::uint64_t k) const
  {
    return static_cast<std::size_t>((k * 0x9E3779B97F4A7C15ULL) >> (64 - slot_bits));
  }

  /** The cell of key k; -1 where no point lies in it. */
  std::ptrdiff_t findCell(std::uint64_t k) const
  {
    for (std::size_t s = slotOf(k);; s = (s + 1) & (slots - 1)) {
      const std::uint32_t c = table[s];
      if (c == 0)
        return -1;
      if (cell_key[c - 1] == k)
        return static_cast<std::ptrdiff_t>(c - 1);
    }
  }

  /**
   * The (2 reach + 1)^3 block of cells around cell `at`: the ranges of its points, unless it
   * holds fewer than ask or is crowded (duplicates, a dense patch: a row there goes to the tree).
   */
  Found findBlock(const std::int64_t at[3], int reach_cells, Block& block) const
  {
    block.begin.clear();
    block.end.clear();
    block.total = 0;
    const std::size_t side = 2 * static_cast<std::size_t>(reach_cells) + 1;
    const std::size_t cap = crowded_block * ask * side * side / 9;
    for (std::int64_t x = at[0] - reach_cells; x <= at[0] + reach_cells; ++x)
      for (std::int64_t y = at[1] - reach_cells; y <= at[1] + reach_cells; ++y)
        for (std::int64_t z = at[2] - reach_cells; z <= at[2] + reach_cells; ++z) {
          if (x < 0 || y < 0 || z < 0 || x >= cells_along[0] || y >= cells_along[1] ||
              z >= cells_along[2])
            continue;
          const std::ptrdiff_t n = findCell(cellKey(x, y, z));
          if (n < 0)
            continue;
          block.begin.push_back(cell_start[n]);
          block.end.push_back(cell_start[n + 1]);
          block.total += cell_start[n + 1] - cell_start[n];
          if (block.total > cap)
            return Found::crowded;
        }
    return block.total >= ask ? Found::block : Found::sparse;
  }
};

/**
 * One thread's search in a CellGrid: the block gathered (its points' coordinates and rows), the
 * scratch of the sort, the answer of the last row and its positions in the block.
 */
struct BlockSearch
{
  BlockSearch(const CellGrid& grid_in, const KnnLoops& loops_in)
    : grid(grid_in)
    , loops(loops_in)
    , ask(grid_in.ask)
    , out_idx(ask)
    , out_dst(ask)
    , previous(ask)
  {
  }

  const CellGrid& grid;
  const KnnLoops& loops;
  std::size_t ask;
  Block block;
  std::vector<float> cx, cy, cz, d;
  std::vector<std::uint32_t> cid, sel_bits, sel_at;
  std::vector<std::uint64_t> chosen, sorted;
  std::vector<std::uint32_t> bucket_of, bucket_count;
  std::vector<std::uint32_t> out_idx;
  std::vector<float> out_dst;
  std::vector<std::uint32_t> previous; // the previous row's answer, positions in the block
  bool have_previous = false;

  /** The block's points, copied together (after findBlock). */
  void gather()
  {
    const std::size_t total = block.total;
    cx.resize(total);
    cy.resize(total);
    cz.resize(total);
    cid.resize(total);
    d.resize(total);
    chosen.resize(total);
    sorted.resize(total);
    sel_bits.resize(total + 8);
    sel_at.resize(total + 8);
    bucket_of.resize(total);
    bucket_count.resize(total + 1);
    std::size_t w = 0;
    for (std::size_t r = 0; r < block.begin.size(); ++r) {
      const std::uint32_t b = block.begin[r], e = block.end[r];
      std::copy(grid.px.begin() + b, grid.px.begin() + e, cx.begin() + w);
      std::copy(grid.py.begin() + b, grid.py.begin() + e, cy.begin() + w);
      std::copy(grid.pz.begin() + b, grid.pz.begin() + e, cz.begin() + w);
      std::copy(grid.order.begin() + b, grid.order.begin() + e, cid.begin() + w);
      w += e - b;
    }
    have_previous = false;
  }

  /**
   * Answers one row from the gathered block (`reach_cells` around cell `at`) into out_idx and
   * out_dst; returns whether no point outside the block is nearer than its ask-th nearest there.
   */
  bool answer(std::uint32_t row, const std::int64_t at[3], int reach_cells)
  {
    const float* q = grid.xyz + 3 * static_cast<std::size_t>(row);
    const float qx = q[0], qy = q[1], qz = q[2];
    const std::size_t total = block.total;
    // The squared distance as nanoflann's L2_Simple_Adaptor sums it, so that rows the tree
    // answers and rows the grid answers agree to the bit.
    loops.distances(cx.data(), cy.data(), cz.data(), total, qx, qy, qz, d.data());
    const float bound = narrowedBound(total);
    const std::uint32_t n = sortWithin(bound, total);
    writeAnswer(n);
    have_previous = true;
    double margin = std::numeric_limits<double>::max();
    for (int a = 0; a < 3; ++a) {
      const double u = (static_cast<double>(q[a]) - grid.lo[a]) / grid.width;
      margin = std::min({ margin,
                          u - static_cast<double>(at[a] - reach_cells),
                          static_cast<double>(at[a] + reach_cells + 1) - u });
    }
    margin *= grid.width;
    return static_cast<double>(out_dst[ask - 1]) < margin * margin * (1.0 - 1e-6);
  }

  /** A squared distance within which at least ask of the block's `total` distances `d` lie. */
  float narrowedBound(std::size_t total) const
  {
    // The previous row's answer (its points, in this block) bounds this row's ask-th nearest.
    const float* __restrict dist = d.data();
    float bound = std::numeric_limits<float>::infinity();
    if (have_previous) {
      bound = 0.f;
      for (std::size_t j = 0; j < ask; ++j)
        bound = std::max(bound, dist[previous[j]]);
    }
    if (!(bound < std::numeric_limits<float>::infinity())) {
      bound = 0.f;
      for (std::size_t j = 0; j < total; ++j)
        bound = std::max(bound, d[j]);
    }
    // Narrow the bound while more than a few candidates lie within it (the counts are
    // branch-free, so vectorised), then sort what is left. Each guess takes the count within
    // a squared distance to grow in proportion to it, as on a surface (the secant through
    // zero), aiming at 1.12 ask; where a guess leaves (below, bound), bisection. Which bound
    // is reached changes how many candidates are sorted, never the ask nearest. The aim, the
    // stop at 1.25 ask and the 12 counts chosen as measured: docs/tuning.md.
    const float target = 1.12f * static_cast<float>(ask);
    float below = 0.f;
    // The first count is at the previous row's bound itself (often already narrow enough;
    // otherwise it gives the secant its slope), or without one at the guess from the block.
    float mid = have_previous ? bound : std::min(1.f, target / static_cast<float>(total)) * bound;
    for (int step = 0; step < 12; ++step) {
      const std::uint32_t within = loops.count(dist, total, mid);
      if (within >= ask) {
        bound = mid;
        if (within <= ask + ask / 4)
          break;
      }
      else
        below = mid;
      const float guess = within > 0 ? mid * (target / static_cast<float>(within)) : -1.f;
      mid = guess > below && guess < bound ? guess : 0.5f * (below + bound);
    }
    return bound;
  }

  /**
   * The candidates within `bound`, as keys sorted into `sorted`: the distance's bits
   * (non-negative floats order as their bits) then the position in the block; returns how many.
   */
  std::uint32_t sortWithin(float bound, std::size_t total)
  {
    const float* __restrict dist = d.data();
    // The candidates within the bound, packed; then one key each.
    std::uint32_t* __restrict cand_bits = sel_bits.data();
    std::uint32_t* __restrict cand_at = sel_at.data();
    const std::uint32_t n = loops.select(dist, total, bound, 0, cand_bits, cand_at);
    // A counting sort into n buckets of distance (on a surface, distances squared spread
    // about evenly up to the bound) leaves the keys nearly sorted for an insertion sort.
    std::uint64_t* __restrict keys = chosen.data();
    std::uint64_t* __restrict sorted_keys = sorted.data();
    std::uint32_t* __restrict bucket = bucket_of.data();
    std::uint32_t* __restrict in_bucket = bucket_count.data();
    std::fill(in_bucket, in_bucket + n + 1, 0u);
    const float per_bucket = bound > 0.f ? static_cast<float>(n) / bound : 0.f;
    const float last_bucket = static_cast<float>(n - 1);
    for (std::uint32_t j = 0; j < n; ++j) {
      float dj;
      std::memcpy(&dj, &cand_bits[j], sizeof dj);
      keys[j] = static_cast<std::uint64_t>(cand_bits[j]) << 32 | cand_at[j];
      const auto b = static_cast<std::uint32_t>(std::min(dj * per_bucket, last_bucket));
      bucket[j] = b;
      ++in_bucket[b + 1];
    }
    for (std::uint32_t b = 1, sum = 0; b <= n; ++b) {
      sum += in_bucket[b]; // the running sum in a register, not through memory
      in_bucket[b] = sum;
    }
    for (std::uint32_t j = 0; j < n; ++j)
      sorted_keys[in_bucket[bucket[j]]++] = keys[j];
    for (std::uint32_t j = 1; j < n; ++j) {
      const std::uint64_t key = sorted_keys[j];
      std::uint32_t at_j = j;
      for (; at_j > 0 && sorted_keys[at_j - 1] > key; --at_j)
        sorted_keys[at_j] = sorted_keys[at_j - 1];
      sorted_keys[at_j] = key;
    }
    return n;
  }

  /** The ask nearest of the n sorted keys into out_dst and out_idx, and into `previous`. */
  void writeAnswer(std::uint32_t n)
  {
    std::uint64_t* __restrict sorted_keys = sorted.data();
    // Equal distances go to the lower index, not the lower position: each run of them that
    // starts among the ask nearest (all of it is within the bound) is ordered by index.
    const std::uint32_t* __restrict index_at = cid.data();
    const auto indexOf = [&](std::uint64_t key) {
      return index_at[static_cast<std::uint32_t>(key)];
    };
    for (std::uint32_t j = 0; j + 1 < n && j < ask;) {
      std::uint32_t end = j + 1;
      while (end < n && sorted_keys[end] >> 32 == sorted_keys[j] >> 32)
        ++end;
      for (std::uint32_t t = j + 1; t < end; ++t) {
        const std::uint64_t key = sorted_keys[t];
        std::uint32_t at_t = t;
        for (; at_t > j && indexOf(sorted_keys[at_t - 1]) > indexOf(key); --at_t)
          sorted_keys[at_t] = sorted_keys[at_t - 1];
        sorted_keys[at_t] = key;
      }
      j = end;
    }
    float* __restrict answer_dst = out_dst.data();
    std::uint32_t* __restrict answer_idx = out_idx.data();
    std::uint32_t* __restrict seen = previous.data();
    for (std::size_t j = 0; j < ask; ++j) {
      const auto bits_of_d = static_cast<std::uint32_t>(sorted_keys[j] >> 32);
      std::memcpy(&answer_dst[j], &bits_of_d, sizeof bits_of_d);
      seen[j] = static_cast<std::uint32_t>(sorted_keys[j]);
      answer_idx[j] = index_at[seen[j]];
    }
  }
};

/**
 * This thread's share of the cells (the `omp for` of answerOnGrid's parallel region): the wanted
 * rows of each answered from the 27 cells around it; those it cannot answer for certain go to
 * `retry`, or to `hard` where the block is crowded.
 */
void
answerCells(const CellGrid& grid,
            const std::vector<std::uint8_t>* wanted,
            BlockSearch& search,
            KnnRowSink& sink,
            std::vector<HardRow>& retry,
            std::vector<HardRow>& hard)
{
  const float* xyz = grid.xyz;
  const std::size_t ask = grid.ask;
  const std::vector<std::uint32_t>& order = grid.order;
#pragma omp for schedule(dynamic, 16)
  for (std::ptrdiff_t c = 0; c < static_cast<std::ptrdiff_t>(grid.cells); ++c) {
    const std::uint32_t first = grid.cell_start[c], last = grid.cell_start[c + 1];
    const auto isWanted = [&](std::uint32_t i) {
      return wanted == nullptr || (*wanted)[order[i]] != 0;
    };
    if (wanted != nullptr) {
      std::uint32_t i = first;
      while (i < last && !isWanted(i))
        ++i;
      if (i == last)
        continue;
    }
    const float* p0 = xyz + 3 * static_cast<std::size_t>(order[first]);
    const std::int64_t at[3] = { grid.cellOf(p0, 0), grid.cellOf(p0, 1), grid.cellOf(p0, 2) };
    const Found found = grid.findBlock(at, 1, search.block);
    if (found != Found::block) {
      for (std::uint32_t i = first; i < last; ++i)
        if (isWanted(i))
          (found == Found::sparse ? retry : hard)
            .push_back({ order[i], std::numeric_limits<float>::max() });
      continue;
    }
    search.gather();
    for (std::uint32_t i = first; i < last; ++i) {
      if (!isWanted(i))
        continue;
      if (search.answer(order[i], at, 1))
        sink.write(order[i], search.out_idx.data(), search.out_dst.data(), ask);
      else
        retry.push_back({ order[i], search.out_dst[ask - 1] });
    }
  }
}

/**
 * Rows whose ask-th nearest may lie past the 27 cells: wider blocks, up to 7 cells across, first
 * until one holds ask points (sparse places) then one that holds the whole ball found so far (its
 * radius bounds the answer). Those still not answered go to `hard`.
 */
void
answerWider(const CellGrid& grid,
            BlockSearch& search,
            KnnRowSink& sink,
            const std::vector<HardRow>& retry,
            std::vector<HardRow>& hard)
{
  const std::size_t ask = grid.ask;
  for (HardRow r : retry) {
    const float* q = grid.xyz + 3 * static_cast<std::size_t>(r.row);
    const std::int64_t at[3] = { grid.cellOf(q, 0), grid.cellOf(q, 1), grid.cellOf(q, 2) };
    bool answered = false;
    int reach_cells = 1;
    while (!answered) {
      if (r.bound < std::numeric_limits<float>::max()) {
        const double needed = std::sqrt(static_cast<double>(r.bound)) / grid.width;
        if (!(needed < widest))
          break;
        reach_cells = std::max(reach_cells + 1, static_cast<int>(needed) + 1);
      }
      else
        ++reach_cells;
      const Found found =
        reach_cells <= widest ? grid.findBlock(at, reach_cells, search.block) : Found::crowded;
      if (found == Found::crowded)
        break;
      if (found == Found::sparse)
        continue;
      search.gather();
      answered = search.answer(r.row, at, reach_cells);
      r.bound = search.out_dst[ask - 1];
    }
    if (answered)
      sink.write(r.row, search.out_idx.data(), search.out_dst.data(), ask);
    else
      hard.push_back(r);
  }
}

/**
 * One level of gridNearest: cells `width` wide; answers the rows marked in `wanted` (all where
 * null) that it can and puts the others in `left`, by row. False, answering nothing, where the
 * grid would have too many cells.
 */
bool
answerOnGrid(const float* xyz,
             std::size_t m,
             std::size_t ask,
             int threads,
             const double lo[3],
             const double hi[3],
             double width,
             const std::vector<std::uint8_t>* wanted,
             KnnRowSink& sink,
             std::vector<HardRow>& left)
{
  CellGrid grid(xyz, m, ask, lo, width);
  if (!grid.build(hi, threads))
    return false;
  const KnnLoops loops = KnnLoops::choose(baseline_knn_loops.load());
  std::vector<std::vector<HardRow>> hard_by_thread(static_cast<std::size_t>(threads));
#pragma omp parallel num_threads(threads)
  {
    int thread = 0;
#ifdef _OPENMP
    thread = omp_get_thread_num();
#endif
    std::vector<HardRow>& my_hard = hard_by_thread[static_cast<std::size_t>(thread)];
    std::vector<HardRow> retry;
    BlockSearch search(grid, loops);
    answerCells(grid, wanted, search, sink, retry, my_hard);
    answerWider(grid, search, sink, retry, my_hard);
  }
  left.clear();
  for (const std::vector<HardRow>& h : hard_by_thread)
    left.insert(left.end(), h.begin(), h.end());
  std::sort(
    left.begin(), left.end(), [](const HardRow& a, const HardRow& b) { return a.row < b.row; });
  return true;
}

} // namespace

bool
gridNearest(const float* xyz,
            std::size_t m,
            std::size_t ask,
            int threads,
            KnnRowSink& sink,
            std::vector<HardRow>& hard)
{
  hard.clear();
  if (ask == 0 || m <= ask || m > std::numeric_limits<std::uint32_t>::max())
    return false;
  double lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::numeric_limits<double>::max();
    hi[a] = std::numeric_limits<double>::lowest();
  }
  for (std::size_t i = 0; i < m; ++i)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], static_cast<double>(xyz[3 * i + a]));
      hi[a] = std::max(hi[a], static_cast<double>(xyz[3 * i + a]));
    }
  const ReachSampler sampler(xyz, m, ask);
  // Level 0 takes the cloud's typical spacing; where the density differs much from it (a scan
  // near and far from its sensor, a dense patch), the rows left take another level with their
  // own typical spacing, up to `levels`.
  const double reach = sampler.typical(m, [](std::size_t i) { return i; });
  if (!answerOnGrid(xyz, m, ask, threads, lo, hi, cell_per_reach * reach, nullptr, sink, hard))
    return false;
  std::vector<std::uint8_t> wanted;
  std::vector<HardRow> left;
  for (int level = 1; level < levels && hard.size() >= min_level_rows; ++level) {
    const double level_reach =
      sampler.typical(hard.size(), [&](std::size_t i) { return hard[i].row; });
    assignLarge(wanted, m, std::uint8_t{ 0 });
    for (const HardRow& h : hard)
      wanted[h.row] = 1;
    if (!answerOnGrid(
          xyz, m, ask, threads, lo, hi, cell_per_reach * level_reach, &wanted, sink, left))
      break;
    // A row keeps the least bound it has had (the tree starts from it).
    for (std::size_t i = 0, j = 0; i < left.size(); ++i) {
      while (hard[j].row != left[i].row)
        ++j;
      left[i].bound = std::min(left[i].bound, hard[j].bound);
    }
    hard.swap(left);
  }
  return true;
}

double
typicalReach(const float* xyz, std::size_t m, std::size_t ask)
{
  const ReachSampler sampler(xyz, m, ask);
  return sampler.typical(m, [](std::size_t i) { return i; });
}

} // namespace detail
} // namespace pcl_ribbons
