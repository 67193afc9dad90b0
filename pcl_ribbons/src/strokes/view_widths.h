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
 * Where p lies at the edge of the data: the unit tangent direction away from its links (zero
 * inside). view_widths.cpp.
 */
Eigen::Vector3f outwardAt(const RibbonGraph& g, index_t p);

/** A layout point's stroke width for a camera. */
inline float
widthAt(const RibbonGraph& g,
        const Camera& camera,
        const StrokeParams& style,
        const StrokeLayout::Point& p)
{
  const Eigen::Vector3f view = camera.viewDirection(p.x);
  float width = widthOf(style, p.normal, view, p.scale);
  if (style.style == StrokeStyle::silhouette && style.boundary_tilt < 1.f) {
    // A scan's edge is an occluding contour where the surface, going on past the edge, goes
    // away from the eye (its outward tangent points along the view): it went on out of the
    // sensor's sight. Drawn as a silhouette. Where the data simply ends on a surface that faces
    // the eye, the outward tangent lies across the view, and nothing is drawn.
    if (outwardAt(g, p.index).dot(view) > style.boundary_tilt) // zero inside
      width = std::max(width, style.boundary_width * style.wmax * (1.f - style.tau) * p.scale);
  }
  return width;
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
  if (spacing && spacing->active()) {
    const Projection project(camera, spacing->width, spacing->height);
    ScreenPoint* screen = spacing->screen.data();
    bool sse = false;
#if defined(__SSE2__)
    // Not for silhouettes drawn at data edges (widthAt's outward test).
    sse = !(style.style == StrokeStyle::silhouette && style.boundary_tilt < 1.f) &&
          !portableStrokeLoops();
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
              width[i] = widthAt(g, camera, style, p);
            }
        }
        after(r);
      }
    (void)sse;
    return;
  }
  forVisiblePoints(layout, visible, threads, [&](std::size_t i) {
    width[i] = widthAt(g, camera, style, layout.points[i]);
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
