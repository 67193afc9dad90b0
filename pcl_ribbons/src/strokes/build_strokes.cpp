// One view's strokes: buildStrokes' steps in order (§5), its working buffers, and the centre
// lines of the strokes (strokePolylines).
#include <pcl_ribbons/stroke_geometry.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include <pcl_ribbons/detail/large_buffers.h>
#include "stroke_layout.h"
#include <pcl_ribbons/types.h>

#include "claim_grid.h"
#include "contours.h"
#include "view_steps.h"
#include "view_widths.h"

namespace pcl_ribbons {

using namespace strokes;

std::vector<StrokePolyline>
strokePolylines(const StrokeSource& src, const Camera& camera, const StrokeParams& style)
{
  StrokeLayout fallback;
  const StrokeLayout& layout = layoutFor(src, style, fallback, 1);
  Widths width;
  layoutWidths(layout, src.graph(), camera, style, {}, 1, width);
  std::vector<StrokePolyline> lines;
  for (std::size_t r = 0; r < layout.ribbons(); ++r) {
    const std::uint32_t o = layout.offsets[r];
    forEachRun(width.data() + o, layout.offsets[r + 1] - o, [&](std::size_t i, std::size_t j) {
      StrokePolyline line;
      for (std::size_t q = o + i; q < o + j; ++q) {
        line.points.push_back(layout.points[q].index);
        line.widths.push_back(width[q]);
      }
      lines.push_back(std::move(line));
    });
  }
  return lines;
}

/** The working buffers of buildStrokes, kept in its StrokeGeometry between builds. */
struct detail::StrokeScratch
{
  Widths width;
  Spacing spacing;
  Runs runs;
  std::vector<ClaimGrid> grids, batch_grids;
};

detail::StrokeScratchHolder::StrokeScratchHolder() noexcept = default;
detail::StrokeScratchHolder::~StrokeScratchHolder() = default;
detail::StrokeScratchHolder::StrokeScratchHolder(const StrokeScratchHolder&) noexcept {}
detail::StrokeScratchHolder&
detail::StrokeScratchHolder::operator=(const StrokeScratchHolder&) noexcept
{
  return *this; // each keeps its own
}
detail::StrokeScratchHolder::StrokeScratchHolder(StrokeScratchHolder&&) noexcept = default;
detail::StrokeScratchHolder& detail::StrokeScratchHolder::operator=(
  StrokeScratchHolder&&) noexcept = default;

detail::StrokeScratch&
detail::StrokeScratchHolder::get()
{
  if (!scratch_)
    scratch_ = std::make_unique<StrokeScratch>();
  return *scratch_;
}

void
detail::StrokeScratchHolder::release() noexcept
{
  scratch_.reset();
}

namespace {

/**
 * Per ribbon r, the vertices and strips of the ribbons before it (at[r]) and, at[count], of all
 * of them: each ribbon's strips counted in parallel, then summed in order.
 */
std::vector<Counts>
ribbonStarts(const Builder& builder,
             const std::vector<std::uint32_t>& stride,
             std::size_t count,
             int threads)
{
  std::vector<Counts> at(count + 1);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(count); ++r)
    at[r + 1] = builder.run(r, stride[r], nullptr, Counts{});
  for (std::size_t r = 0; r < count; ++r) {
    at[r + 1].shaded_vertices += at[r].shaded_vertices;
    at[r + 1].shaded_strips += at[r].shaded_strips;
    at[r + 1].occluder_vertices += at[r].occluder_vertices;
    at[r + 1].occluder_strips += at[r].occluder_strips;
  }
  return at;
}

/**
 * With a spacing, the shaded strips are the pieces chosen, after the ribbons' (none): piece k's
 * first vertex and strip, into piece_vertex[k] and piece_strip[k], and at[count] grown by all.
 */
void
pieceStarts(const Builder& builder,
            const Runs& runs,
            std::size_t count,
            std::vector<Counts>& at,
            std::vector<std::uint32_t>& piece_vertex,
            std::vector<std::uint32_t>& piece_strip)
{
  const std::size_t pieces = runs.drawn.size();
  piece_vertex.assign(pieces + 1, at[count].shaded_vertices);
  piece_strip.assign(pieces + 1, at[count].shaded_strips);
  for (std::size_t k = 0; k < pieces; ++k) {
    const auto [b, e] = runs.drawn[k];
    const int copies = builder.copies(*runs.pointsFrom(b));
    piece_vertex[k + 1] = piece_vertex[k] + static_cast<std::uint32_t>(2 * copies * (e - b));
    piece_strip[k + 1] = piece_strip[k] + static_cast<std::uint32_t>(copies);
  }
  at[count].shaded_vertices = piece_vertex[pieces];
  at[count].shaded_strips = piece_strip[pieces];
}

/** The output's buffers sized for all the strips (`total`), their offsets started. */
void
sizeGeometry(const StrokeLayout& layout, const Counts& total, StrokeGeometry& out)
{
  // Room for the widest view (every point drawn, twice) so that later views never reallocate.
  const std::size_t most = 4 * layout.points.size();
  detail::reserveLarge(out.shaded.positions, most);
  detail::reserveLarge(out.shaded.normals, most);
  detail::reserveLarge(out.occluders.positions, total.occluder_vertices);
  out.shaded.positions.resize(total.shaded_vertices);
  out.shaded.normals.resize(total.shaded_vertices);
  out.shaded.offsets.resize(total.shaded_strips + 1);
  out.shaded.offsets[0] = 0;
  out.occluders.positions.resize(total.occluder_vertices);
  out.occluders.normals.clear();
  out.occluders.offsets.resize(total.occluder_strips + 1);
  out.occluders.offsets[0] = 0;
}

/** The strips written in place: each ribbon's, then each chosen piece's. */
void
writeStrips(const Builder& builder,
            const std::vector<std::uint32_t>& stride,
            const Runs& runs,
            const std::vector<Counts>& at,
            const std::vector<std::uint32_t>& piece_vertex,
            const std::vector<std::uint32_t>& piece_strip,
            int threads,
            StrokeGeometry& out)
{
  const std::size_t count = stride.size();
  const std::size_t pieces = runs.drawn.size();
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(count); ++r)
    builder.run(r, stride[r], &out, at[r]);
#pragma omp parallel for num_threads(threads) schedule(static, 256)
  for (std::ptrdiff_t k = 0; k < static_cast<std::ptrdiff_t>(pieces); ++k) {
    const auto [b, e] = runs.drawn[k];
    const StrokeLayout::Point* pts = runs.pointsFrom(b);
    const int copies = builder.copies(*pts);
    for (int copy = 0; copy < copies; ++copy)
      builder.writeShaded(pts,
                          runs.w.data() + b,
                          runs.scale.data() + b,
                          0,
                          e - b,
                          copy == 0 ? 1.f : -1.f,
                          out,
                          piece_vertex[k] + static_cast<std::uint32_t>(2 * copy * (e - b)),
                          piece_strip[k] + static_cast<std::uint32_t>(copy));
  }
}

} // namespace

/**
 * The steps of a view: the ribbons that can reach the picture; every point's width (§5.1) and
 * occluder stride and, with a spacing, the runs along the ribbons (§5.3) and the thinning across
 * them; then the strips counted, and written in place.
 */
namespace {

void
buildView(const StrokeSource& src,
          const Camera& camera,
          const StrokeParams& style_asked,
          StrokeGeometry& out,
          thread_count threads_asked,
          bool continuing)
{
  const int threads = resolveThreadCount(threads_asked);
  // Contour silhouettes are lines, not a texture to thin: every ribbon's occluder, no fins.
  const bool contours = style_asked.style == StrokeStyle::silhouette && style_asked.contours;
  StrokeParams unthinned = style_asked;
  unthinned.spacing = 0.f;
  const StrokeParams& style = contours ? unthinned : style_asked;
  StrokeLayout fallback;
  const StrokeLayout& layout = layoutFor(src, style, fallback, threads);
  const std::vector<std::uint8_t> visible = visibleRibbons(layout, camera, style, threads);
  detail::StrokeScratch& scratch = out.scratch.get();
  Widths& width = scratch.width;
  Spacing& spacing = scratch.spacing;
  Runs& runs = scratch.runs;
  spacingFor(layout, camera, style, spacing);
  const std::size_t count = layout.ribbons();
  const Builder builder{ layout, camera, style, width, spacing, visible };
  const float k = occluderHalfWidth(style);
  std::vector<std::uint32_t> stride(count);
  runs.drawn.clear();
  if (spacing.active()) {
    // One pass over the view's points: their widths and screen points, and ribbon by ribbon
    // after them the occluder's stride and the runs to draw, while the points are in the cache.
    runs.startFinding(count);
    layoutWidths(
      layout, src.graph(), camera, style, visible, threads, width, &spacing, [&](std::size_t r) {
        stride[r] = builder.occluderStride(r, k);
        findRuns(layout, width, spacing, visible, r, runs);
      });
    coarseRuns(layout, width, spacing, camera, threads, runs);
    thinAcross(layout, spacing, runs, threads, scratch.grids, scratch.batch_grids, continuing);
  }
  else if (contours) {
    // No point draws a fin.
    detail::resizeLarge(width, layout.points.size());
    std::fill(width.begin(), width.end(), 0.f);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
    for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(count); ++r)
      stride[r] = builder.occluderStride(r, k);
  }
  else {
    layoutWidths(layout, src.graph(), camera, style, visible, threads, width);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
    for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(count); ++r)
      stride[r] = builder.occluderStride(r, k);
  }

  std::vector<Counts> at = ribbonStarts(builder, stride, count, threads);
  std::vector<std::uint32_t> piece_vertex, piece_strip;
  pieceStarts(builder, runs, count, at, piece_vertex, piece_strip);
  sizeGeometry(layout, at[count], out);
  writeStrips(builder, stride, runs, at, piece_vertex, piece_strip, threads, out);
  if (contours)
    appendContours(layout, src.graph(), camera, style, out.shaded);
}

} // namespace

void
buildStrokes(const StrokeSource& src,
             const Camera& camera,
             const StrokeParams& style,
             StrokeGeometry& out,
             thread_count threads)
{
  buildView(src, camera, style, out, threads, false);
}

void
buildMoreStrokes(const StrokeSource& src,
                 const Camera& camera,
                 const StrokeParams& style,
                 StrokeGeometry& out,
                 thread_count threads)
{
  buildView(src, camera, style, out, threads, true);
}

} // namespace pcl_ribbons
