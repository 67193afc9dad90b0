// Internal to src/strokes: what the steps of drawing one view (§5) share, and the steps.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/detail/large_buffers.h>
#include "stroke_layout.h"
#include <pcl_ribbons/stroke_geometry.h>

namespace pcl_ribbons {
namespace strokes {

using detail::StrokeLayout;

/**
 * A stroke scale no larger than `cap` (the pen's, in the world): `scale`, or `cap` where it is
 * larger by more than rounding (a pen computed as the spacing's own stroke leaves that as it is,
 * to the bit).
 */
inline float
penCapped(float scale, float cap)
{
  return scale > cap * 1.0001f ? cap : scale;
}

/** The pen's largest stroke scale in pixels, pen / (Wmax (1 - tau)); 0: no pen for the style. */
inline float
penScalePx(const StrokeParams& style)
{
  if (!(style.pen > 0.f) || style.style == StrokeStyle::shaded)
    return 0.f;
  return style.pen / (style.wmax * (1.f - style.tau));
}

/** strokeWidth (§5.1), inline for the builder's loop over every point of a view. */
inline float
widthOf(const StrokeParams& style,
        const Eigen::Vector3f& normal,
        const Eigen::Vector3f& view_direction,
        float scale)
{
  if (style.style == StrokeStyle::shaded)
    return style.wmax * scale;
  const float abs_cos = std::abs(normal.dot(view_direction));
  return style.wmax * (1.f - abs_cos - style.tau) * scale;
}

/**
 * An occluder's half width, in units of H_p. Silhouette fins stand along the normal, not on the
 * surface: their width is not what the occluder has to cover (a wide one hides the fins of thin
 * parts such as the bunny's ears).
 */
inline float
occluderHalfWidth(const StrokeParams& style)
{
  const float on_surface = style.style == StrokeStyle::silhouette ? 0.f : style.wmax;
  return 0.5f * (on_surface + style.occluder_extra);
}

/** Stroke widths, per layout point (not zeroed first: every one read is written). */
using Widths = detail::UninitialisedVector<float>;

/** Where a layout point lands in the picture. */
struct ScreenPoint
{
  float x, y;        ///< pixels, x right, y down
  float depth;       ///< along the view axis (<= 0: behind the eye)
  float px_per_unit; ///< pixels per world unit at that depth
};

/**
 * Pixels from a to b on screen. A plain square root: std::hypot guards against overflow that
 * pixel coordinates never reach, and costs more.
 */
inline float
screenStep(const ScreenPoint& a, const ScreenPoint& b)
{
  const float dx = b.x - a.x, dy = b.y - a.y;
  return std::sqrt(dx * dx + dy * dy);
}

inline ScreenPoint
screenPoint(const Projection& project, const Eigen::Vector3f& x)
{
  const Eigen::Vector4f q = project.withScale(x);
  return { q[0], q[1], q[2], q[3] };
}

/** The length on screen of the polyline through n screen points. */
inline float
screenLength(const ScreenPoint* s, std::size_t n)
{
  float length = 0.f;
  for (std::size_t q = 1; q < n; ++q)
    length += screenStep(s[q - 1], s[q]);
  return length;
}

/**
 * Stroke density in screen space (StrokeParams::spacing): what a camera needs to thin. Its
 * constants: chosen as measured, docs/tuning.md.
 */
struct Spacing
{
  float px = 0.f;
  float min_width_px = 1.5f; ///< thinner strokes are drawn this wide, further apart
  float max_stretch = 6.f;   ///< at most this many spacings apart; lighter is left blank
  /** Strokes keep at least this share of their separation from others' ... */
  float keep_out = 0.6f;
  /** ... so drawn neighbours lie about this many spacings apart: the scale of their widths. */
  float mean_gap = 2.5f;
  /** Pieces shorter than this many spacings on screen are not drawn (they would be specks). */
  float min_length = 3.f;
  /**
   * The pen (StrokeParams::pen) as the largest stroke scale in pixels: pen / (Wmax (1 - tau));
   * 0: none.
   */
  float pen_scale_px = 0.f;
  float pen_px = 0.f; ///< the pen itself (0: none)
  int width = 0, height = 0;
  detail::UninitialisedVector<ScreenPoint> screen; ///< per layout point

  bool active() const { return px > 0.f && width > 0 && height > 0; }
  /** In front of the eye and inside the picture. */
  bool inPicture(const ScreenPoint& s) const
  {
    return s.depth > 0.f && s.x >= 0.f && s.y >= 0.f && s.x < static_cast<float>(width) &&
           s.y < static_cast<float>(height);
  }
  /**
   * The scale of strokes at a point of H_p h: the larger of h and the mean gap in the world, and
   * no more than the pen allows (penCapped).
   */
  float strokeScale(const ScreenPoint& s, float h) const
  {
    if (!(s.depth > 0.f))
      return h;
    const float scale = std::max(h, mean_gap * px / s.px_per_unit);
    return pen_scale_px > 0.f ? penCapped(scale, pen_scale_px / s.px_per_unit) : scale;
  }
};

/** The pen of strokes `spacing` apart (spacingPen): Wmax (1 - tau) times their mean gap. */
inline float
penOfSpacing(const StrokeParams& style)
{
  return style.spacing > 0.f ? style.wmax * (1.f - style.tau) * (Spacing{}.mean_gap * style.spacing)
                             : 0.f;
}

/** Never cuts a run. */
struct NoCut
{
  bool operator()(std::size_t) const { return false; }
};

/**
 * Calls f(i, j) for each run [i, j) of at least two points with W > 0 of a laid-out ribbon;
 * `cut(q)` true ends a run between points q and q + 1.
 */
template<typename F, typename Cut = NoCut>
void
forEachRun(const float* width, std::size_t m, F&& f, Cut cut = {})
{
  std::size_t i = 0;
  while (i < m) {
    while (i < m && !(width[i] > 0.f))
      ++i;
    std::size_t j = i;
    while (j < m && width[j] > 0.f && (j == i || !cut(j - 1)))
      ++j;
    if (j - i >= 2)
      f(i, j);
    i = j;
  }
}

/** What one ribbon adds: vertices and strips, shaded and occluders. */
struct Counts
{
  std::uint32_t shaded_vertices = 0, shaded_strips = 0;
  std::uint32_t occluder_vertices = 0, occluder_strips = 0;
};

/**
 * A view's passes over the ribbons go in chunks of this many, in any order over threads: the
 * chunks are the same for any thread count, and so are the runs found in them.
 */
inline constexpr std::size_t ribbon_chunk = 256;

/**
 * The strokes chosen for a spacing: each run of a ribbon's points with W > 0, reverse-subdivided
 * along, with widths and where its points land; `drawn` are the pieces the thinning across keeps.
 */
struct Runs
{
  /**
   * The points of the runs that are reverse-subdivided; the others are read where they are, in
   * the layout (a zoomed view coarsens little).
   */
  detail::UninitialisedVector<StrokeLayout::Point> coarse;
  std::vector<const StrokeLayout::Point*> base; ///< run k's first point, in `coarse` or the layout
  /** Per point: the stroke's scale (H_p, or the spacing's size in the world where larger). */
  detail::UninitialisedVector<float> scale;
  detail::UninitialisedVector<float> w;
  detail::UninitialisedVector<ScreenPoint> screen;
  /** How far (px) the other strokes keep from this point: the spacing, more where it is light. */
  detail::UninitialisedVector<float> separation;
  std::vector<std::uint32_t> offsets{ 0 }; ///< run k: points [offsets[k], offsets[k+1])
  std::vector<std::uint32_t> ribbon_runs;  ///< ribbon r: runs [ribbon_runs[r], ribbon_runs[r+1])
  std::vector<std::pair<std::uint32_t, std::uint32_t>> drawn; ///< [begin, end) of points
  detail::UninitialisedVector<std::uint8_t> accept;           ///< thinAcross's, per point
  /**
   * A run findRuns found: points [i, j) of the ribbon whose first layout point is o, its levels
   * of reverse subdivision and its size after them.
   */
  struct Found
  {
    std::uint32_t o, i, j;
    int levels;
    std::uint32_t n;
  };
  /** findRuns', per chunk of ribbon_chunk ribbons: the runs found, in ribbon order. */
  std::vector<std::vector<Found>> found;
  /** findRuns', per ribbon r at r + 1: its runs' points, runs, and points reverse-subdivided. */
  std::vector<std::uint32_t> point_at, run_at, coarse_at;

  /** Ready for findRuns over `ribbons` ribbons. */
  void startFinding(std::size_t ribbons)
  {
    found.resize((ribbons + ribbon_chunk - 1) / ribbon_chunk);
    for (auto& f : found)
      f.clear();
    point_at.assign(ribbons + 1, 0);
    run_at.assign(ribbons + 1, 0);
    coarse_at.assign(ribbons + 1, 0);
  }

  std::size_t points() const { return w.size(); }
  /** Point q (of all runs' points) and those after it in its run. */
  const StrokeLayout::Point* pointsFrom(std::uint32_t q) const
  {
    const std::size_t k = static_cast<std::size_t>(
                            std::upper_bound(offsets.begin(), offsets.end(), q) - offsets.begin()) -
                          1;
    return base[k] + (q - offsets[k]);
  }
};

class ClaimGrid;

/**
 * The strips of a view, ribbon by ribbon: each ribbon's occluder (§4's unshaded quad) and, without
 * a spacing, its shaded strips (§4, §5.1, §5.2). strips.cpp.
 */
struct Builder
{
  const StrokeLayout& layout;
  const Camera& camera;
  const StrokeParams& style;
  const Widths& width; ///< per layout point
  const Spacing& spacing;
  const std::vector<std::uint8_t>& visible; ///< per ribbon (empty: all)

  /** How many shaded strips a stroke starting at p gets: one, or the paper's two at +-d. */
  int copies(const StrokeLayout::Point& p) const
  {
    if (style.style == StrokeStyle::silhouette)
      return 1;
    if (style.one_sided_when_oriented && p.oriented)
      return 1;
    return style.eye_side_strip ? 1 : 2;
  }

  /** Ribbon r's occluder: 0 where it is left out, else every how many of its points it keeps. */
  std::uint32_t occluderStride(std::size_t r, float k) const;

  /** Counts, or with `mesh` set writes, the strips of ribbon r. */
  Counts run(std::size_t r, std::uint32_t stride, StrokeGeometry* mesh, Counts at) const;

  /** Points [i, j) of pts as a shaded strip. */
  void writeShaded(const StrokeLayout::Point* pts,
                   const float* w,
                   const float* scale,
                   std::size_t i,
                   std::size_t j,
                   float sign,
                   StrokeGeometry& mesh,
                   std::uint32_t vertex,
                   std::uint32_t strip) const;
};

// The steps of a view, in the order buildStrokes takes them.

/** The layout to draw with: the source's own where it fits the style, else a fresh one. */
const StrokeLayout& layoutFor(const StrokeSource& src,
                              const StrokeParams& style,
                              StrokeLayout& fallback,
                              int threads);

/** Per ribbon, whether any of it can reach the picture (empty: every ribbon). view_widths.cpp. */
std::vector<std::uint8_t> visibleRibbons(const StrokeLayout& layout,
                                         const Camera& camera,
                                         const StrokeParams& style,
                                         int threads);

/** The spacing for a camera, into `s`. view_widths.cpp. */
void spacingFor(const StrokeLayout& layout,
                const Camera& camera,
                const StrokeParams& style,
                Spacing& s);

/** Along (§5.3), its first part: ribbon r's runs to draw. runs.cpp. */
void findRuns(const StrokeLayout& layout,
              const Widths& width,
              const Spacing& sp,
              const std::vector<std::uint8_t>& visible,
              std::size_t r,
              Runs& runs);

/** Along, its second part: the runs found, reverse-subdivided and projected. runs.cpp. */
void coarseRuns(const StrokeLayout& layout,
                const Widths& width,
                const Spacing& sp,
                const Camera& camera,
                int threads,
                Runs& runs);

/**
 * Across: evenly spaced strokes, into runs.drawn; `continuing`: also apart from the strokes the
 * grids hold from earlier builds of the same picture. thinning.cpp.
 */
void thinAcross(const StrokeLayout& layout,
                const Spacing& sp,
                Runs& runs,
                int threads,
                std::vector<ClaimGrid>& grids,
                std::vector<ClaimGrid>& batch_grids,
                bool continuing);

} // namespace strokes
} // namespace pcl_ribbons
