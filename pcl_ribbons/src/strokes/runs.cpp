// Along the ribbons (§5.3): each run of points with W > 0 that can be drawn, reverse-subdivided
// until its segments are about the spacing long on screen.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include <pcl_ribbons/detail/large_buffers.h>
#include "stroke_layout.h"
#include <pcl_ribbons/ribbon_decimator.h>
#include <pcl_ribbons/stroke_geometry.h>

#include "view_steps.h"

namespace pcl_ribbons {
namespace strokes {

namespace {

/** A stroke point as one vector, for the linear filters of reverse subdivision. */
using Sample = Eigen::Matrix<float, 8, 1>; ///< x (3), normal (3), width, scale

/**
 * How many times a run of n points, `length_px` long on screen, is reverse-subdivided so that
 * its segments are about `spacing_px` long (not shorter than half), and how many points it keeps.
 */
std::pair<int, std::size_t>
levelsAlong(std::size_t n, float length_px, float spacing_px)
{
  int levels = 0;
  while (n >= min_reversible_length) {
    std::size_t coarse = n;
    decimationRule(n, &coarse);
    if (coarse == n || 2.f * length_px / static_cast<float>(n - 1) > spacing_px)
      break;
    n = coarse;
    ++levels;
  }
  return { levels, n };
}

/** Run [i, j) of pts reverse-subdivided `levels` times, into out_pts / out_w (n points). */
void
coarsenRun(const StrokeLayout::Point* pts,
           const float* w,
           std::size_t i,
           std::size_t j,
           int levels,
           StrokeLayout::Point* out_pts,
           float* out_w)
{
  // Scratch kept per thread: a run is short, and there are many of them.
  static thread_local std::vector<Sample> f, c;
  f.resize(j - i);
  Eigen::Vector3f previous = pts[i].normal;
  for (std::size_t q = i; q < j; ++q) {
    // Unoriented normals may flip along a run: filter them on one side.
    const Eigen::Vector3f n = pts[q].normal.dot(previous) < 0.f ? -pts[q].normal : pts[q].normal;
    previous = n;
    f[q - i] << pts[q].x, n, w[q], pts[q].scale;
  }
  for (int l = 0; l < levels; ++l) {
    chaikinReverseByRule(f, c); // §5.3's rule, without details: an odd run keeps its last point
    f.swap(c);
  }
  const std::size_t n = f.size();
  for (std::size_t q = 0; q < n; ++q) {
    StrokeLayout::Point& p = out_pts[q];
    // What is not filtered (index, oriented) is the nearest fine point's.
    p = pts[std::min(j - 1, i + (q << levels))];
    p.x = f[q].head<3>();
    const Eigen::Vector3f normal = f[q].segment<3>(3);
    p.normal = normal.norm() > 0.f ? Eigen::Vector3f(normal.normalized()) : pts[i].normal;
    p.scale = std::max(f[q][7], 0.f);
    out_w[q] = std::max(f[q][6], 0.f);
  }
  for (std::size_t q = 0; q < n; ++q) {
    const std::size_t a = q == 0 ? 0 : q - 1, b = q + 1 == n ? q : q + 1;
    const Eigen::Vector3f side = (out_pts[b].x - out_pts[a].x).cross(out_pts[q].normal);
    const float len = side.norm();
    out_pts[q].side =
      len > 0.f ? Eigen::Vector3f(side / len) : Eigen::Vector3f(out_pts[q].normal.unitOrthogonal());
  }
}

} // namespace

/**
 * Along, its first part, for ribbon r of a view (right after its widths and screen points, while
 * they are in the cache): the runs of points with W > 0 that will be drawn, each with the levels
 * of reverse subdivision (§5.3) that bring its segments to about the spacing on screen, into the
 * chunk's list of runs.found and the ribbon's counts (Runs::startFinding first).
 */
void
findRuns(const StrokeLayout& layout,
         const Widths& width,
         const Spacing& sp,
         const std::vector<std::uint8_t>& visible,
         std::size_t r,
         Runs& runs)
{
  if (!visible.empty() && !visible[r])
    return;
  // No spikes: a step longer than `spike` times the smaller H_p of its two points (a sparse
  // point's long link into a denser part, as where a scan's rays graze) ends the stroke (3:
  // chosen as measured, docs/tuning.md).
  const float spike = 3.f;
  const std::uint32_t o = layout.offsets[r], m = layout.offsets[r + 1] - o;
  const StrokeLayout::Point* pts = layout.points.data() + o;
  std::vector<Runs::Found>& found = runs.found[r / ribbon_chunk];
  forEachRun(
    width.data() + o,
    m,
    [&](std::size_t i, std::size_t j) {
      const ScreenPoint* s = sp.screen.data() + o + i;
      // A run with no point in the picture, or too short on screen to leave a piece after the
      // thinning across, is never drawn: not coarsened either.
      if (!std::any_of(s, s + (j - i), [&](const ScreenPoint& q) { return sp.inPicture(q); }))
        return;
      const float length = screenLength(s, j - i);
      if (length < sp.min_length * sp.px)
        return;
      const auto [levels, n] = levelsAlong(j - i, length, sp.px);
      runs.point_at[r + 1] += static_cast<std::uint32_t>(n);
      runs.run_at[r + 1] += 1;
      if (levels > 0)
        runs.coarse_at[r + 1] += static_cast<std::uint32_t>(n);
      found.push_back({ o,
                        static_cast<std::uint32_t>(i),
                        static_cast<std::uint32_t>(j),
                        levels,
                        static_cast<std::uint32_t>(n) });
    },
    [&](std::size_t q) {
      const float h = std::min(pts[q].scale, pts[q + 1].scale);
      return (pts[q + 1].x - pts[q].x).squaredNorm() > spike * spike * h * h;
    });
}

/**
 * Along, its second part: the runs findRuns found (in the pass over the view's widths), each
 * reverse-subdivided until its segments are about the spacing long on screen, then projected;
 * widths scale from H_p to the larger of H_p and the spacing's size in the world. In parallel
 * over the chunks of ribbons: the same for any thread count.
 */
void
coarseRuns(const StrokeLayout& layout,
           const Widths& width,
           const Spacing& sp,
           const Camera& camera,
           int threads,
           Runs& runs)
{
  const std::size_t count = layout.ribbons();
  const std::size_t chunks = runs.found.size();
  std::vector<std::uint32_t>& point_at = runs.point_at;
  std::vector<std::uint32_t>& run_at = runs.run_at;
  std::vector<std::uint32_t>& coarse_at = runs.coarse_at;
  for (std::size_t r = 0; r < count; ++r) {
    point_at[r + 1] += point_at[r];
    run_at[r + 1] += run_at[r];
    coarse_at[r + 1] += coarse_at[r];
  }
  detail::resizeLarge(runs.coarse, coarse_at[count]);
  detail::resizeLarge(runs.scale, point_at[count]);
  runs.base.resize(run_at[count]);
  detail::resizeLarge(runs.w, point_at[count]);
  detail::resizeLarge(runs.screen, point_at[count]);
  detail::resizeLarge(runs.separation, point_at[count]);
  runs.offsets.assign(run_at[count] + 1, 0);
  runs.ribbon_runs = run_at;
  runs.drawn.clear();
  const Projection project(camera, sp.width, sp.height);
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1)
  for (std::ptrdiff_t c = 0; c < static_cast<std::ptrdiff_t>(chunks); ++c) {
    const std::size_t r0 = c * ribbon_chunk;
    std::uint32_t at = point_at[r0], k = run_at[r0], coarse = coarse_at[r0];
    for (const Runs::Found& run : runs.found[c]) {
      const std::uint32_t o = run.o;
      const std::size_t i = run.i, j = run.j, n = run.n;
      const int levels = run.levels;
      const StrokeLayout::Point* pts = layout.points.data() + o;
      const StrokeLayout::Point* from = pts + i;
      if (levels > 0) {
        StrokeLayout::Point* to = runs.coarse.data() + coarse;
        coarsenRun(pts, width.data() + o, i, j, levels, to, runs.w.data() + at);
        for (std::size_t q = 0; q < n; ++q)
          runs.screen[at + q] = screenPoint(project, to[q].x);
        from = to;
        coarse += static_cast<std::uint32_t>(n);
      }
      else
        for (std::size_t q = i; q < j; ++q) { // projected already
          runs.w[at + q - i] = width[o + q];
          runs.screen[at + q - i] = sp.screen[o + q];
        }
      runs.base[k] = from;
      for (std::size_t q = at; q < at + n; ++q) {
        const StrokeLayout::Point& p = from[q - at];
        const float h = p.scale, ppu = runs.screen[q].px_per_unit;
        runs.scale[q] = h;
        if (h > 0.f) {
          // The stroke's scale is now the spacing's: its width, and its offset from the surface
          // (a wide stroke on a curved surface must clear the occluders beside it).
          const float scale = sp.strokeScale(runs.screen[q], h);
          runs.w[q] *= scale / h;
          runs.scale[q] = scale;
        }
        // The pen holds whatever the filters of reverse subdivision made of the widths.
        if (sp.pen_px > 0.f && runs.screen[q].depth > 0.f)
          runs.w[q] = penCapped(runs.w[q], sp.pen_px / ppu);
        // A stroke under a pixel wide on screen (foreshortened where the strip turns its side to
        // the eye) breaks into dots: drawn min_width_px wide instead, with its neighbours as much
        // further away, so that the tone (ink per area) stays; too light for that, not drawn.
        const float along_view = p.side.dot(camera.viewDirection(p.x));
        const float shown = std::sqrt(std::max(0.04f, 1.f - along_view * along_view));
        const float w_px = runs.w[q] * ppu * shown;
        runs.separation[q] = sp.px;
        if (w_px < sp.min_width_px) {
          const float stretch = sp.min_width_px / std::max(w_px, 1e-6f);
          runs.separation[q] = stretch <= sp.max_stretch ? sp.px * stretch : 0.f;
          runs.w[q] = sp.min_width_px / (ppu * shown);
        }
      }
      at += static_cast<std::uint32_t>(n);
      runs.offsets[++k] = at;
    }
  }
}

} // namespace strokes
} // namespace pcl_ribbons
