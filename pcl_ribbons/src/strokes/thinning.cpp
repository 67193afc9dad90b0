// Across the ribbons: strokes (§5.1) kept evenly spaced on screen, as Jobard and Lefer space
// streamlines.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include <pcl_ribbons/detail/large_buffers.h>
#include "stroke_layout.h"

#include "claim_grid.h"
#include "view_steps.h"

namespace pcl_ribbons {
namespace strokes {

namespace {

/** The ribbons a batch holds: fixed, so the strokes are the same for any thread count. */
constexpr std::size_t batch = 256;

/** The pieces a set keeps, [begin, end) of the runs' points. */
using Pieces = std::vector<std::pair<std::uint32_t, std::uint32_t>>;

/**
 * All pieces drawn and those of the current batch, per set: the last build's grids where they
 * fit (cleared in the time of their claims), else new ones.
 */
void
prepareGrids(const StrokeLayout& layout,
             const Spacing& sp,
             std::vector<ClaimGrid>& grids,
             std::vector<ClaimGrid>& batch_grids,
             bool continuing)
{
  // Cells three quarters of a spacing wide (chosen as measured: docs/tuning.md), but never more
  // than about 4M of them (16 bytes each) for a tiny spacing or a huge picture.
  const float area = static_cast<float>(sp.width) * static_cast<float>(sp.height);
  const float cell = std::max({ 0.75f * sp.px, 0.25f, std::sqrt(area / 4e6f) });
  const bool fit = grids.size() == layout.sets() && batch_grids.size() == layout.sets() &&
                   std::all_of(grids.begin(), grids.end(), [&](const ClaimGrid& g) {
                     return g.fits(sp.width, sp.height, cell);
                   });
  if (fit) {
    for (ClaimGrid& g : grids)
      continuing ? g.retire() : g.clear();
    for (ClaimGrid& g : batch_grids) // clear already, unless a build was cut short
      g.clear();
  }
  else {
    grids.clear();
    batch_grids.clear();
    for (std::size_t s = 0; s < layout.sets(); ++s) {
      grids.emplace_back(sp.width, sp.height, cell);
      batch_grids.emplace_back(sp.width, sp.height, cell);
    }
  }
}

/**
 * Longest first, only the ribbons with a run to draw (a zoomed view leaves most without):
 * batches of ribbons that have something to test, and no parallel pass for empty ones.
 */
std::vector<std::uint32_t>
drawOrder(const StrokeLayout& layout, const Runs& runs)
{
  std::vector<std::uint32_t> order;
  order.reserve(layout.by_length.size());
  for (const std::uint32_t r : layout.by_length)
    if (runs.ribbon_runs[r + 1] > runs.ribbon_runs[r])
      order.push_back(r);
  return order;
}

/** The set of each ribbon of `order`. */
std::vector<std::uint8_t>
setsOf(const StrokeLayout& layout, const std::vector<std::uint32_t>& order)
{
  const auto setOf = [&](std::uint32_t r) {
    return static_cast<std::size_t>(
      std::upper_bound(layout.set_begin.begin(), layout.set_begin.end(), r) -
      layout.set_begin.begin() - 1);
  };
  std::vector<std::uint8_t> set_of(order.size());
  for (std::size_t t = 0; t < order.size(); ++t)
    set_of[t] = static_cast<std::uint8_t>(setOf(order[t]));
  return set_of;
}

/** The thinning's state: the runs, the sets' grids and the pieces each set keeps. */
struct Thinning
{
  const Spacing& sp;
  Runs& runs;
  std::vector<ClaimGrid>& grids;
  std::vector<ClaimGrid>& batch_grids;
  std::vector<Pieces> drawn_by_set;

  /** Whether point q of ribbon r lies clear of the pieces of `grid`. */
  bool freeIn(const ClaimGrid& grid, std::uint32_t r, std::uint32_t q) const
  {
    const ScreenPoint& s = runs.screen[q];
    const float tolerance = 2.f * std::max(runs.scale[q], sp.px / s.px_per_unit);
    const float sep = runs.separation[q];
    return sep > 0.f && !grid.blocked(s.x, s.y, sp.keep_out * sep, s.depth, tolerance, r);
  }

  /** Ribbon r's points against the pieces of the batches before its own (grid): accept[] set. */
  void test(std::uint32_t r, const ClaimGrid& grid) const
  {
    auto& accept = runs.accept;
    for (std::uint32_t k = runs.ribbon_runs[r]; k < runs.ribbon_runs[r + 1]; ++k) {
      const std::uint32_t o = runs.offsets[k], m = runs.offsets[k + 1] - o;
      // Samples less than `gap` px of arc apart (the first point, then the first at least `gap`
      // past the last sample): the points strictly between two samples, or after the last, span
      // less than `gap`, shorter than a piece may be, so every piece kept holds a free sample.
      // Only the stretches of free points through a free sample are tested, from it outwards;
      // the rest are marked taken (no piece could come of them). Most runs, once the picture
      // fills, have no free sample and cost a test per sample.
      const ScreenPoint* s = runs.screen.data() + o;
      std::uint8_t* ok = accept.data() + o;
      std::fill(ok, ok + m, std::uint8_t{ 0 });
      const auto isFree = [&](std::uint32_t i) {
        return sp.inPicture(s[i]) && freeIn(grid, r, o + i);
      };
      const float gap = sp.min_length * sp.px - sp.px; // >= the spacing: segments are shorter
      std::uint32_t tested = 0;                        // points [0, tested) are decided
      float since = gap;
      for (std::uint32_t i = 0; i < m; ++i) {
        if (i > 0)
          since += screenStep(s[i - 1], s[i]);
        if (since < gap)
          continue;
        since = 0.f;
        if (i < tested)
          continue;                             // in a stretch decided from an earlier sample
        const std::uint32_t undecided = tested; // points [undecided, i) are not tested yet
        tested = i + 1;
        if (!isFree(i))
          continue;
        ok[i] = 1;
        for (std::uint32_t j = i; j-- > undecided;) {
          if (!isFree(j))
            break;
          ok[j] = 1;
        }
        for (std::uint32_t j = i + 1; j < m; ++j) {
          tested = j + 1;
          if (!isFree(j))
            break;
          ok[j] = 1;
        }
      }
    }
  }

  /** Ribbon r's accepted points against its batch's pieces so far; the pieces kept are claimed. */
  void claim(std::uint32_t r, std::size_t set)
  {
    auto& accept = runs.accept;
    ClaimGrid& grid = grids[set];
    ClaimGrid& batch_grid = batch_grids[set];
    auto& drawn = drawn_by_set[set];
    for (std::uint32_t k = runs.ribbon_runs[r]; k < runs.ribbon_runs[r + 1]; ++k) {
      const std::uint32_t o = runs.offsets[k], m = runs.offsets[k + 1] - o;
      std::uint8_t* ok = accept.data() + o;
      for (std::uint32_t i = 0; i < m; ++i)
        if (ok[i]) // against the batch's strokes so far (none yet: nothing changes)
          ok[i] = freeIn(batch_grid, r, o + i);
      std::uint32_t i = 0;
      while (i < m) {
        while (i < m && !ok[i])
          ++i;
        std::uint32_t j = i;
        while (j < m && ok[j])
          ++j;
        if (j - i >= 2 &&
            screenLength(runs.screen.data() + o + i, j - i) >= sp.min_length * sp.px) {
          drawn.emplace_back(o + i, o + j);
          claimPiece(r, o, i, j, grid, batch_grid);
        }
        i = j;
      }
    }
  }

  /** Claims piece [o + i, o + j) of ribbon r in both grids: its points and the steps between. */
  void claimPiece(std::uint32_t r,
                  std::uint32_t o,
                  std::uint32_t i,
                  std::uint32_t j,
                  ClaimGrid& grid,
                  ClaimGrid& batch_grid) const
  {
    for (std::uint32_t a = i; a < j; ++a) {
      const ScreenPoint& s0 = runs.screen[o + a];
      grid.claim(s0.x, s0.y, s0.depth, r);
      batch_grid.claim(s0.x, s0.y, s0.depth, r);
      if (a + 1 == j)
        continue;
      const ScreenPoint& s1 = runs.screen[o + a + 1];
      const int steps = static_cast<int>(screenStep(s0, s1) / (0.5f * grid.cellPx()));
      for (int q = 1; q <= steps; ++q) {
        const float f = static_cast<float>(q) / static_cast<float>(steps + 1);
        const float x = s0.x + f * (s1.x - s0.x), y = s0.y + f * (s1.y - s0.y);
        const float depth = s0.depth + f * (s1.depth - s0.depth);
        grid.claim(x, y, depth, r);
        batch_grid.claim(x, y, depth, r);
      }
    }
  }
};

/**
 * As many sets as threads or more (cross-hatching on two): each set goes through all the
 * batches on a thread of its own, its grid in that core's cache and no thread waiting for
 * the other at every batch. The batches are the same, so are the strokes.
 */
void
thinSetsApart(Thinning& thin,
              const std::vector<std::uint32_t>& order,
              const std::vector<std::uint8_t>& set_of,
              int sets,
              int threads)
{
#pragma omp parallel for num_threads(threads) schedule(static, 1)
  for (int set = 0; set < sets; ++set)
    for (std::size_t b0 = 0; b0 < order.size(); b0 += batch) {
      const std::size_t b1 = std::min(order.size(), b0 + batch);
      for (std::size_t t = b0; t < b1; ++t)
        if (set_of[t] == set)
          thin.test(order[t], thin.grids[set]);
      for (std::size_t t = b0; t < b1; ++t)
        if (set_of[t] == set)
          thin.claim(order[t], static_cast<std::size_t>(set));
      thin.batch_grids[set].clear();
    }
}

/**
 * Batch by batch: its ribbons tested in parallel, then each set's ribbons claimed in order on a
 * thread of its own.
 */
void
thinBatches(Thinning& thin,
            const std::vector<std::uint32_t>& order,
            const std::vector<std::uint8_t>& set_of,
            int sets,
            int threads)
{
  for (std::size_t b0 = 0; b0 < order.size(); b0 += batch) {
    const std::size_t b1 = std::min(order.size(), b0 + batch);
#pragma omp parallel for num_threads(threads) schedule(dynamic, 4)
    for (std::ptrdiff_t t = static_cast<std::ptrdiff_t>(b0); t < static_cast<std::ptrdiff_t>(b1);
         ++t) {
      thin.test(order[t], thin.grids[set_of[t]]);
    }
    // The sets' grids are apart: each set's ribbons are claimed in order on a thread of its own.
#pragma omp parallel for num_threads(std::max(1, std::min(threads, sets))) schedule(static, 1)
    for (int set = 0; set < sets; ++set)
      for (std::size_t t = b0; t < b1; ++t)
        if (set_of[t] == set)
          thin.claim(order[t], static_cast<std::size_t>(set));
    for (ClaimGrid& g : thin.batch_grids)
      g.clear();
  }
}

} // namespace

/**
 * Across: Jobard and Lefer's evenly spaced streamlines with ribbons for streamlines. Ribbons are
 * taken longest first; a point of a run is kept where no piece of its set already drawn passes
 * within `keep_out` of its separation on screen at about its depth; pieces of kept points
 * shorter than `min_length` spacings on screen are dropped (they would be specks).
 *
 * In batches of `batch` ribbons: the points of a batch are first tested in parallel against the
 * pieces of the batches before it (most are dropped there), then the batch's ribbons, in order,
 * test the points that passed against the batch's pieces drawn so far and claim theirs (each set
 * on a thread of its own: the sets' grids are apart). A point is kept when it passes both. The
 * batches are fixed, so the strokes are the same for any thread count.
 */
void
thinAcross(const StrokeLayout& layout,
           const Spacing& sp,
           Runs& runs,
           int threads,
           std::vector<ClaimGrid>& grids,
           std::vector<ClaimGrid>& batch_grids,
           bool continuing)
{
  prepareGrids(layout, sp, grids, batch_grids, continuing);
  detail::resizeLarge(runs.accept, runs.points());
  const std::vector<std::uint32_t> order = drawOrder(layout, runs);
  Thinning thin{ sp, runs, grids, batch_grids, std::vector<Pieces>(layout.sets()) };
  const std::vector<std::uint8_t> set_of = setsOf(layout, order);
  const int sets = static_cast<int>(layout.sets());
  if (sets > 1 && threads <= sets)
    thinSetsApart(thin, order, set_of, sets, threads);
  else
    thinBatches(thin, order, set_of, sets, threads);
  for (const auto& drawn : thin.drawn_by_set)
    runs.drawn.insert(runs.drawn.end(), drawn.begin(), drawn.end());
  std::sort(runs.drawn.begin(), runs.drawn.end());
}

} // namespace strokes
} // namespace pcl_ribbons
