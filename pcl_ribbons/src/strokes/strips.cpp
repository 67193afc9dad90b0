// The strips of a view, ribbon by ribbon: its occluder, the unshaded middle quad of §4, and its
// shaded quads (§4, §5.1; along the normal for the silhouettes of §5.2).
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "stroke_layout.h"
#include <pcl_ribbons/stroke_geometry.h>

#include "view_steps.h"

namespace pcl_ribbons {

void
StripMesh::clear()
{
  positions.clear();
  normals.clear();
  offsets.assign(1, 0);
}

namespace strokes {

/**
 * Ribbon r's occluder (half width k H_p, k = occluderHalfWidth): 0 where it is left out, else
 * every how many of its points it keeps (and its last). Without a spacing, every point of every
 * ribbon of two points or more. With a spacing (and so a picture size), an occluder wholly
 * outside the picture hides nothing in it and is left out (a zoomed view draws a part of the
 * object): every point in front of the eye, and the box of their projections, grown by the
 * occluder's half width (and a pixel), clear of it (the occluder's offset behind the surface
 * runs along the ray through the point: it moves the point away, never across the picture).
 * The rest keep segments about the spacing long on screen, as the strokes' are (coarseRuns):
 * an occluder only hides what lies behind it, and a chord that short strays from a smooth
 * surface far less than the occluder lies behind the strokes (occluder_depth times their
 * scale, at least the spacing's size in the world). One pass over the ribbon's points.
 */
std::uint32_t
Builder::occluderStride(std::size_t r, float k) const
{
  const std::uint32_t o = layout.offsets[r], m = layout.offsets[r + 1] - o;
  if (m < 2)
    return 0;
  if (!spacing.active())
    return 1;
  if (!visible.empty() && !visible[r])
    return 0;
  const ScreenPoint* s = spacing.screen.data() + o;
  const StrokeLayout::Point* pts = layout.points.data() + o;
  float x0 = std::numeric_limits<float>::max(), y0 = x0, x1 = -x0, y1 = -x0;
  float length = 0.f;
  for (std::uint32_t q = 0; q < m; ++q) {
    if (!(s[q].depth > 0.f))
      return 1; // behind the eye: in the picture for all we know, and steps mean nothing
    const float grow = k * pts[q].scale * s[q].px_per_unit + 1.f;
    x0 = std::min(x0, s[q].x - grow);
    x1 = std::max(x1, s[q].x + grow);
    y0 = std::min(y0, s[q].y - grow);
    y1 = std::max(y1, s[q].y + grow);
    if (q > 0)
      length += screenStep(s[q - 1], s[q]);
  }
  if (x1 < 0.f || y1 < 0.f || x0 > static_cast<float>(spacing.width) ||
      y0 > static_cast<float>(spacing.height))
    return 0;
  const float step = length / static_cast<float>(m - 1);
  if (m < 3 || !(step > 0.f) || !std::isfinite(step))
    return 1;
  return static_cast<std::uint32_t>(std::clamp(spacing.px / step, 1.f, static_cast<float>(m)));
}

/**
 * Counts, or with `mesh` set writes, the strips of ribbon r, its occluder keeping every
 * `stride`-th point (occluderStride; 0: none, and no strips).
 */
Counts
Builder::run(std::size_t r, std::uint32_t stride, StrokeGeometry* mesh, Counts at) const
{
  Counts c;
  const StrokeLayout::Point* pts = layout.points.data() + layout.offsets[r];
  const float* w = width.data() + layout.offsets[r];
  const std::size_t m = layout.offsets[r + 1] - layout.offsets[r];
  if (stride == 0)
    return c;
  // Silhouette fins stand along the normal, not on the surface: their width is not what the
  // occluder has to cover (a wide one hides the fins of thin parts such as the bunny's ears).
  const float k = occluderHalfWidth(style);
  // Occluder: the whole extended ribbon, constant width, on the surface.
  {
    const std::size_t kept = (m - 1) / stride + 1 + ((m - 1) % stride != 0 ? 1 : 0);
    c.occluder_vertices = static_cast<std::uint32_t>(2 * kept);
    c.occluder_strips = 1;
    if (mesh) {
      Eigen::Vector3f* out = mesh->occluders.positions.data() + at.occluder_vertices;
      // Behind the surface for strokes on it (contour lines too); on the surface for silhouette
      // fins, where a deeper occluder lets fins of the far side of a rim through (as measured:
      // docs/tuning.md).
      const bool fins = style.style == StrokeStyle::silhouette && !style.contours;
      const float depth = fins ? 0.f : style.occluder_depth;
      const std::size_t o = layout.offsets[r];
      for (std::size_t i = 0;; i = std::min(i + stride, m - 1)) {
        const float half = k * pts[i].scale;
        // With a spacing, the strokes' scale is the spacing's where that is larger than H_p, and
        // the occluders keep as far behind them.
        const float scale = spacing.active()
                              ? spacing.strokeScale(spacing.screen[o + i], pts[i].scale)
                              : pts[i].scale;
        const Eigen::Vector3f base = pts[i].x + (depth * scale) * camera.viewDirection(pts[i].x);
        *out++ = base + half * pts[i].side;
        *out++ = base - half * pts[i].side;
        if (i == m - 1)
          break;
      }
      mesh->occluders.offsets[at.occluder_strips + 1] = at.occluder_vertices + c.occluder_vertices;
    }
  }
  // Shaded: each run of points with W > 0, once per copy (+d, and -d unless one-sided).
  // With a spacing, the shaded strips come from the chosen strokes instead (Runs).
  if (spacing.active())
    return c;
  forEachRun(w, m, [&](std::size_t i, std::size_t j) {
    const int k = copies(pts[i]);
    for (int copy = 0; copy < k; ++copy) {
      if (mesh)
        writeShaded(pts,
                    w,
                    nullptr,
                    i,
                    j,
                    copy == 0 ? 1.f : -1.f,
                    *mesh,
                    at.shaded_vertices + c.shaded_vertices,
                    at.shaded_strips + c.shaded_strips);
      c.shaded_vertices += static_cast<std::uint32_t>(2 * (j - i));
      c.shaded_strips += 1;
    }
  });
  return c;
}

/** Points [i, j) of pts as a strip, offset from the surface by `scale` (null: their own). */
void
Builder::writeShaded(const StrokeLayout::Point* pts,
                     const float* w,
                     const float* scale,
                     std::size_t i,
                     std::size_t j,
                     float sign,
                     StrokeGeometry& mesh,
                     std::uint32_t vertex,
                     std::uint32_t strip) const
{
  Eigen::Vector3f* pos = mesh.shaded.positions.data() + vertex;
  Eigen::Vector3f* nrm = mesh.shaded.normals.data() + vertex;
  const bool fin = style.style == StrokeStyle::silhouette;
  for (std::size_t q = i; q < j; ++q) {
    const StrokeLayout::Point& p = pts[q];
    const Eigen::Vector3f view = camera.viewDirection(p.x);
    const float half = 0.5f * w[q];
    const Eigen::Vector3f& across = fin ? p.normal : p.side;
    Eigen::Vector3f facing = fin ? p.side : p.normal;
    if (facing.dot(view) > 0.f)
      facing = -facing;
    // One strip for an unoriented normal: on the eye's side of the surface, point by point.
    const bool eye_side = style.eye_side_strip && !(style.one_sided_when_oriented && p.oriented);
    const float side_sign = eye_side ? (p.normal.dot(view) <= 0.f ? 1.f : -1.f) : sign;
    const Eigen::Vector3f base =
      fin ? p.x
          : Eigen::Vector3f(p.x +
                            (side_sign * style.offset * (scale ? scale[q] : p.scale)) * p.normal);
    pos[2 * (q - i)] = base + half * across;
    pos[2 * (q - i) + 1] = base - half * across;
    nrm[2 * (q - i)] = facing;
    nrm[2 * (q - i) + 1] = facing;
  }
  mesh.shaded.offsets[strip + 1] = vertex + static_cast<std::uint32_t>(2 * (j - i));
}

} // namespace strokes
} // namespace pcl_ribbons
