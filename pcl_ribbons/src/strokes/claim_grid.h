// Internal to src/strokes: the cells of the picture that drawn strokes claim, for the thinning.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace pcl_ribbons {
namespace strokes {

/**
 * The pixels drawn strokes of one set pass over: a grid of cells three quarters of the spacing
 * wide, each keeping the two nearest claims (ribbon and depth). Two layers of surface that overlap
 * on screen (the near and the far side of the object) do not block each other.
 */
class ClaimGrid
{
public:
  ClaimGrid(int width_px, int height_px, float cell_px)
    : inv_cell_(1.f / cell_px)
    , w_(std::max(1, static_cast<int>(std::ceil(static_cast<float>(width_px) * inv_cell_))))
    , h_(std::max(1, static_cast<int>(std::ceil(static_cast<float>(height_px) * inv_cell_))))
    , cells_(static_cast<std::size_t>(w_) * h_)
    , bw_(((w_ - 1) >> block_shift) + 1)
    , used_(static_cast<std::size_t>(bw_) * (((h_ - 1) >> block_shift) + 1), 0)
  {
  }

  std::pair<int, int> cellOf(float x, float y) const
  {
    return { std::clamp(static_cast<int>(x * inv_cell_), 0, w_ - 1),
             std::clamp(static_cast<int>(y * inv_cell_), 0, h_ - 1) };
  }

  /**
   * Whether another ribbon than `ribbon` claims a cell whose centre lies within `radius_px` of
   * (x, y), at a depth within `tolerance` of `depth`.
   */
  bool blocked(float x,
               float y,
               float radius_px,
               float depth,
               float tolerance,
               std::uint32_t ribbon) const;

  /** Claims the cell of (x, y) for `ribbon` at `depth`: a cell keeps its two nearest claims. */
  void claim(float x, float y, float depth, std::uint32_t ribbon);

  float cellPx() const { return 1.f / inv_cell_; }

  /** Whether this grid is the one ClaimGrid(width_px, height_px, cell_px) would make. */
  bool fits(int width_px, int height_px, float cell_px) const
  {
    return inv_cell_ == 1.f / cell_px &&
           w_ ==
             std::max(1, static_cast<int>(std::ceil(static_cast<float>(width_px) * inv_cell_))) &&
           h_ ==
             std::max(1, static_cast<int>(std::ceil(static_cast<float>(height_px) * inv_cell_)));
  }

  /** Frees every claimed cell (in the time of the claims, not of the grid's size). */
  void clear()
  {
    for (const std::uint32_t index : touched_) {
      cells_[index] = Cell{};
      const int cx = static_cast<int>(index % static_cast<std::uint32_t>(w_));
      const int cy = static_cast<int>(index / static_cast<std::uint32_t>(w_));
      used_[static_cast<std::size_t>(cy >> block_shift) * bw_ + (cx >> block_shift)] = 0;
    }
    touched_.clear();
  }

  /**
   * Keeps every claim but gives it to no ribbon of the next build (their numbers start again):
   * the next build's ribbons are all blocked by it.
   */
  void retire()
  {
    for (const std::uint32_t index : touched_)
      for (Claim& c : cells_[index].claims)
        if (c.ribbon != 0)
          c.ribbon = retired;
  }

private:
  static constexpr std::uint32_t retired = 0xffffffffu; ///< no ribbon's number + 1
  struct Claim
  {
    std::uint32_t ribbon = 0; ///< the ribbon + 1; 0 = free
    float depth = 0.f;
  };
  struct Cell
  {
    Claim claims[2];
  };
  static constexpr int block_shift = 3; ///< blocks of 8 x 8 cells
  float inv_cell_;
  int w_, h_;
  std::vector<Cell> cells_;
  int bw_;                             ///< blocks per row
  std::vector<std::uint8_t> used_;     ///< per block: whether any of its cells is claimed
  std::vector<std::uint32_t> touched_; ///< the cells claimed since the last clear()
};

inline bool
ClaimGrid::blocked(float x,
                   float y,
                   float radius_px,
                   float depth,
                   float tolerance,
                   std::uint32_t ribbon) const
{
  const float r = radius_px * inv_cell_;
  const int cx = static_cast<int>(x * inv_cell_), cy = static_cast<int>(y * inv_cell_);
  const int reach = static_cast<int>(std::ceil(r));
  const float fx = x * inv_cell_ - 0.5f, fy = y * inv_cell_ - 0.5f;
  const auto claimed = [&](int xx, int yy) {
    if (xx < 0 || yy < 0 || xx >= w_ || yy >= h_)
      return false;
    const float dx = static_cast<float>(xx) - fx, dy = static_cast<float>(yy) - fy;
    if (dx * dx + dy * dy > r * r)
      return false;
    for (const Claim& c : cells_[static_cast<std::size_t>(yy) * w_ + xx].claims)
      if (c.ribbon != 0 && c.ribbon != ribbon + 1 && std::abs(c.depth - depth) < tolerance)
        return true;
    return false;
  };
  // The point's own cell and those around it first: most points are blocked, and by a near
  // claim (the same test as `claimed`, with the bounds clamped once and a row's distance
  // taken once). Then the rest of the disc, block by block, skipping blocks nobody claimed.
  const float r2 = r * r;
  for (int yy = std::max(0, cy - 1); yy <= std::min(h_ - 1, cy + 1); ++yy) {
    const float dy = static_cast<float>(yy) - fy;
    const float dy2 = dy * dy;
    if (dy2 > r2)
      continue;
    const Cell* row = cells_.data() + static_cast<std::size_t>(yy) * w_;
    for (int xx = std::max(0, cx - 1); xx <= std::min(w_ - 1, cx + 1); ++xx) {
      const float dx = static_cast<float>(xx) - fx;
      if (dx * dx + dy2 > r2)
        continue;
      for (const Claim& c : row[xx].claims)
        if (c.ribbon != 0 && c.ribbon != ribbon + 1 && std::abs(c.depth - depth) < tolerance)
          return true;
    }
  }
  if (reach <= 1)
    return false;
  const int x0 = std::max(0, cx - reach), x1 = std::min(w_ - 1, cx + reach);
  const int y0 = std::max(0, cy - reach), y1 = std::min(h_ - 1, cy + reach);
  for (int by = y0 >> block_shift; by <= y1 >> block_shift; ++by)
    for (int bx = x0 >> block_shift; bx <= x1 >> block_shift; ++bx) {
      if (!used_[static_cast<std::size_t>(by) * bw_ + bx])
        continue;
      const int ya = std::max(y0, by << block_shift),
                yb = std::min(y1, ((by + 1) << block_shift) - 1);
      const int xa = std::max(x0, bx << block_shift),
                xb = std::min(x1, ((bx + 1) << block_shift) - 1);
      for (int yy = ya; yy <= yb; ++yy)
        for (int xx = xa; xx <= xb; ++xx)
          if (claimed(xx, yy))
            return true;
    }
  return false;
}

inline void
ClaimGrid::claim(float x, float y, float depth, std::uint32_t ribbon)
{
  const auto [cx, cy] = cellOf(x, y);
  const std::size_t index = static_cast<std::size_t>(cy) * w_ + cx;
  Cell& cell = cells_[index];
  used_[static_cast<std::size_t>(cy >> block_shift) * bw_ + (cx >> block_shift)] = 1;
  if (cell.claims[0].ribbon == 0 && cell.claims[1].ribbon == 0)
    touched_.push_back(static_cast<std::uint32_t>(index));
  Claim* slot = nullptr;
  for (Claim& c : cell.claims) {
    if (c.ribbon == ribbon + 1) {
      c.depth = std::min(c.depth, depth);
      return;
    }
    if (c.ribbon == 0 && !slot)
      slot = &c;
  }
  if (!slot) { // both taken: keep the nearest two
    slot = cell.claims[0].depth > cell.claims[1].depth ? &cell.claims[0] : &cell.claims[1];
    if (!(depth < slot->depth))
      return;
  }
  *slot = { ribbon + 1, depth };
}

} // namespace strokes
} // namespace pcl_ribbons
