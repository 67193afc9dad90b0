// Internal to src/strokes: a view's stroke widths (§5.1) and screen points, in one pass.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <pcl_ribbons/detail/large_buffers.h>
#include "stroke_layout.h"
#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/stroke_geometry.h>

#include "view_steps.h"

namespace pcl_ribbons {
namespace strokes {

/**
 * The unit direction in the tangent plane of `n` away from p's links (Left/Right/Up/Down) that
 * `counts(q)` keeps: zero where it keeps all four or none, or where they do not lean one way
 * (their mean direction under 0.5 long). outwardAt's, and the contour lines' edges (which count a
 * link across a depth jump as missing).
 */
template <class Counts>
Eigen::Vector3f
outwardFrom(const RibbonGraph& g, index_t p, const Eigen::Vector3f& n, Counts counts)
{
  Eigen::Vector3f sum = Eigen::Vector3f::Zero();
  int missing = 0;
  for (const index_t q : { g.left[p], g.right[p], g.up[p], g.down[p] }) {
    if (!counts(q)) {
      ++missing;
      continue;
    }
    Eigen::Vector3f d = g.xyz[q] - g.xyz[p];
    d -= d.dot(n) * n;
    const float len = d.norm();
    if (len > 0.f)
      sum += d / len;
  }
  const float len = sum.norm();
  if (missing == 0 || missing == 4 || !(len > 0.5f))
    return Eigen::Vector3f::Zero();
  return -sum / len;
}

/**
 * Where p lies at the edge of the data: the unit tangent direction away from its links (zero
 * inside). view_widths.cpp.
 */
Eigen::Vector3f outwardAt(const RibbonGraph& g, index_t p);

/**
 * What a view's widths need besides the style: the light's turn (StrokeParams::light_*) and,
 * without a spacing, the pen (StrokeParams::pen) with what it takes to measure pixels. Made once
 * a view.
 */
struct ViewShading
{
  /** The light is not at the eye: l = turn (-v), v the view direction at a point. */
  bool lit = false;
  Eigen::Matrix3f turn = Eigen::Matrix3f::Identity();
  /** The pen's largest stroke scale in pixels (0: none here; with a spacing, Spacing's). */
  float pen_scale_px = 0.f;
  float pen_px = 0.f;
  Eigen::Vector3f eye = Eigen::Vector3f::Zero(), forward = -Eigen::Vector3f::UnitZ();
  bool orthographic = false;
  float focal_px = 1.f, ortho_px = 1.f;

  ViewShading() = default;
  /** For `camera` and `style`; `spacing`: the pen is the spacing's (strokeScale), not here. */
  ViewShading(const Camera& camera, const StrokeParams& style, bool spacing);

  /** H_p `h` at x, no more than the pen allows there. */
  float scaleAt(const Eigen::Vector3f& x, float h) const
  {
    if (!(pen_scale_px > 0.f))
      return h;
    float ppu = ortho_px;
    if (!orthographic) {
      const float depth = (x - eye).dot(forward);
      if (!(depth > 0.f))
        return h;
      ppu = focal_px / depth;
    }
    return penCapped(h, pen_scale_px / ppu);
  }

  /** A width at x no wider than the pen (the silhouettes' edges, drawn wider, too). */
  float widthAt(const Eigen::Vector3f& x, float w) const
  {
    if (!(pen_px > 0.f))
      return w;
    float ppu = ortho_px;
    if (!orthographic) {
      const float depth = (x - eye).dot(forward);
      if (!(depth > 0.f))
        return w;
      ppu = focal_px / depth;
    }
    return penCapped(w, pen_px / ppu);
  }
};

/**
 * Hatching by the light (StrokeParams::light_*): Wmax (1 - max(0, n.l) - tau) scale, n turned
 * towards the eye, l the view direction turned to the light (at the eye, |n.v|: widthOf).
 */
inline float
litWidthOf(const StrokeParams& style,
           const Eigen::Vector3f& normal,
           const Eigen::Vector3f& view,
           const Eigen::Matrix3f& turn,
           float scale)
{
  const Eigen::Vector3f towards_eye = -view;
  const Eigen::Vector3f l = turn * towards_eye;
  const Eigen::Vector3f n = normal.dot(towards_eye) < 0.f ? Eigen::Vector3f(-normal) : normal;
  return style.wmax * (1.f - std::max(0.f, n.dot(l)) - style.tau) * scale;
}

/** A layout point's stroke width for a camera. */
inline float
widthAt(const RibbonGraph& g,
        const Camera& camera,
        const StrokeParams& style,
        const ViewShading& shading,
        const StrokeLayout::Point& p)
{
  const Eigen::Vector3f view = camera.viewDirection(p.x);
  const float scale = shading.scaleAt(p.x, p.scale);
  float width = shading.lit ? litWidthOf(style, p.normal, view, shading.turn, scale)
                            : widthOf(style, p.normal, view, scale);
  if (style.style == StrokeStyle::silhouette && style.boundary_tilt < 1.f) {
    // A scan's edge is an occluding contour where the surface, going on past the edge, goes
    // away from the eye (its outward tangent points along the view): it went on out of the
    // sensor's sight. Drawn as a silhouette. Where the data simply ends on a surface that faces
    // the eye, the outward tangent lies across the view, and nothing is drawn.
    if (outwardAt(g, p.index).dot(view) > style.boundary_tilt) // zero inside
      width = std::max(width, style.boundary_width * style.wmax * (1.f - style.tau) * scale);
  }
  return shading.widthAt(p.x, width);
}

#if defined(__SSE2__)
/**
 * layoutWidths' pass with a spacing over layout points, four at a time in the lanes of SSE
 * registers: in each lane the operations of screenPoint and widthAt, in their order (Eigen sums
 * three products as x + (y + z)), so the same bits. Not for silhouettes drawn at data edges
 * (widthAt's outward test), which take the scalar pass. Made once a view (its constants), run
 * on each ribbon's points.
 */
class WidthsAndScreenSse
{
public:
  WidthsAndScreenSse(const Projection& project, const Camera& camera, const StrokeParams& style);

  /** The widths and screen points of layout points [b, e). */
  void operator()(const StrokeLayout& layout,
                  std::size_t b,
                  std::size_t e,
                  float* width,
                  ScreenPoint* screen) const;

private:
  const Projection& project_;
  const Camera& camera_;
  const StrokeParams& style_;
  __m128 m_[3][3];
  __m128 eye_[3], camera_eye_[3], flat_[3];
};
#endif

/** Whether the drawing takes its portable loops (detail::usePortableStrokeLoops). */
bool portableStrokeLoops();

/**
 * Runs `f(i)` for every point of the ribbons marked in `visible` (every point where it is
 * empty), in parallel: over ribbons where some are left out, else over points.
 */
template<class F>
void
forVisiblePoints(const StrokeLayout& layout,
                 const std::vector<std::uint8_t>& visible,
                 int threads,
                 F&& f)
{
  if (visible.empty()) {
#pragma omp parallel for num_threads(threads) schedule(static)
    for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(layout.points.size()); ++i)
      f(static_cast<std::size_t>(i));
    return;
  }
#pragma omp parallel for num_threads(threads) schedule(dynamic, 256)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(layout.ribbons()); ++r)
    if (visible[r])
      for (std::uint32_t q = layout.offsets[r]; q < layout.offsets[r + 1]; ++q)
        f(q);
}

/**
 * The widths for a camera, into `width` (its buffer reused; unset for ribbons out of view), and
 * with an active `spacing` the points projected into its screen points in the same pass (one
 * read of the layout instead of two). With a spacing the ribbons go in chunks of ribbon_chunk,
 * and `after(r)` is called for each ribbon (in view or not) on the thread that did its points,
 * right after them: what else reads a ribbon's screen points reads them from the cache.
 */
template<typename After>
void
layoutWidths(const StrokeLayout& layout,
             const RibbonGraph& g,
             const Camera& camera,
             const StrokeParams& style,
             const std::vector<std::uint8_t>& visible,
             int threads,
             Widths& width,
             Spacing* spacing,
             After&& after)
{
  detail::resizeLarge(width, layout.points.size());
  const ViewShading shading(camera, style, spacing && spacing->active());
  if (spacing && spacing->active()) {
    const Projection project(camera, spacing->width, spacing->height);
    ScreenPoint* screen = spacing->screen.data();
    bool sse = false;
#if defined(__SSE2__)
    // Not for silhouettes drawn at data edges (widthAt's outward test).
    sse = !(style.style == StrokeStyle::silhouette && style.boundary_tilt < 1.f) &&
          !shading.lit && !portableStrokeLoops();
    const WidthsAndScreenSse widthsAndScreenSse(project, camera, style);
#endif
    const std::size_t count = layout.ribbons();
    const std::size_t chunks = (count + ribbon_chunk - 1) / ribbon_chunk;
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1)
    for (std::ptrdiff_t c = 0; c < static_cast<std::ptrdiff_t>(chunks); ++c)
      for (std::size_t r = c * ribbon_chunk; r < std::min(count, (c + 1) * ribbon_chunk); ++r) {
        if (visible.empty() || visible[r]) {
          const std::size_t b = layout.offsets[r], e = layout.offsets[r + 1];
#if defined(__SSE2__)
          if (sse)
            widthsAndScreenSse(layout, b, e, width.data(), screen);
          else
#endif
            for (std::size_t i = b; i < e; ++i) {
              const StrokeLayout::Point& p = layout.points[i];
              screen[i] = screenPoint(project, p.x);
              width[i] = widthAt(g, camera, style, shading, p);
            }
        }
        after(r);
      }
    (void)sse;
    return;
  }
  forVisiblePoints(layout, visible, threads, [&](std::size_t i) {
    width[i] = widthAt(g, camera, style, shading, layout.points[i]);
  });
}

/** layoutWidths with nothing after each ribbon. view_widths.cpp. */
void layoutWidths(const StrokeLayout& layout,
                  const RibbonGraph& g,
                  const Camera& camera,
                  const StrokeParams& style,
                  const std::vector<std::uint8_t>& visible,
                  int threads,
                  Widths& width,
                  Spacing* spacing = nullptr);

} // namespace strokes
} // namespace pcl_ribbons
