// The strokes' camera-independent layout: every ribbon extended by §4's one step past each end,
// with the vector across it and the normals it is drawn with, longest first.
#include "stroke_layout.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numeric>
#include <utility>

#include <Eigen/Geometry>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/stroke_geometry.h>
#include <pcl_ribbons/types.h>

#include "view_steps.h"

namespace pcl_ribbons {

using detail::StrokeLayout;

namespace {

/** The extension of §4 of a ribbon: the points one step past each end along next_* (or none). */
std::pair<index_t, index_t>
extensionOf(const RibbonGraph& g, RibbonDirection dir, const RibbonView& body, bool extend)
{
  constexpr index_t none = std::numeric_limits<index_t>::max();
  if (!extend)
    return { none, none };
  index_t f, b;
  if (body.size() == 1) {
    f = g.first(dir)[body[0]];
    b = g.second(dir)[body[0]];
  }
  else {
    f = g.next(dir, body[1], body[0]);
    b = g.next(dir, body[body.size() - 2], body.back());
  }
  const bool front = f != body.front() && g.valid[f];
  const bool back = b != body.back() && g.valid[b] && !(front && b == f);
  return { front ? f : none, back ? b : none };
}

/** A ribbon's points with the extension of §4: one more point at each end along next_*. */
void
extendedRibbon(const RibbonView& body, std::pair<index_t, index_t> ends, std::vector<index_t>& out)
{
  constexpr index_t none = std::numeric_limits<index_t>::max();
  out.clear();
  if (ends.first != none)
    out.push_back(ends.first);
  out.insert(out.end(), body.begin(), body.end());
  if (ends.second != none)
    out.push_back(ends.second);
}

/** Unit vector across the ribbon in the tangent plane: t x n (any perpendicular if t || n). */
Eigen::Vector3f
sideAt(const RibbonGraph& g,
       const std::vector<Eigen::Vector3f>& normals,
       const std::vector<index_t>& r,
       std::size_t i)
{
  const std::size_t a = i == 0 ? 0 : i - 1;
  const std::size_t b = i + 1 == r.size() ? i : i + 1;
  const Eigen::Vector3f& n = normals[r[i]];
  const Eigen::Vector3f s = (g.xyz[r[b]] - g.xyz[r[a]]).cross(n);
  const float len = s.norm();
  return len > 0.f ? Eigen::Vector3f(s / len) : Eigen::Vector3f(n.unitOrthogonal());
}

/**
 * The normals strokes are drawn with: the estimation's, or where the cloud is noisy, averaged
 * over the links. Noise is measured as the median angle between a normal and the mean of its
 * linked neighbours' (sign-matched); a sweep of averaging per 3 degrees past 4, at most 8 (each
 * sweep reaches one link further): chosen as measured, docs/tuning.md. Empty where the
 * estimation's normals are drawn as they are (no copy of them).
 */
std::vector<Eigen::Vector3f>
drawingNormals(const RibbonGraph& g, int threads)
{
  const auto n = static_cast<std::ptrdiff_t>(g.size());
  auto linkedMean = [&](const std::vector<Eigen::Vector3f>& normals, std::ptrdiff_t p) {
    Eigen::Vector3f sum = Eigen::Vector3f::Zero();
    for (const index_t q : { g.left[p], g.right[p], g.up[p], g.down[p] })
      if (q != p && g.valid[q])
        sum += normals[q].dot(normals[p]) >= 0.f ? normals[q] : Eigen::Vector3f(-normals[q]);
    return sum;
  };
  // The noise is taken on every 8th node, spread over the cloud by the spatial order (8: chosen
  // as measured, docs/tuning.md).
  constexpr std::ptrdiff_t stride = 8;
  std::vector<float> angle(static_cast<std::size_t>((n + stride - 1) / stride), -1.f);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(angle.size()); ++i) {
    const std::ptrdiff_t p = i * stride;
    if (!g.valid[p])
      continue;
    const Eigen::Vector3f m = linkedMean(g.normal, p);
    if (m.squaredNorm() > 0.f)
      angle[i] = std::acos(std::min(1.f, m.normalized().dot(g.normal[p])));
  }
  angle.erase(std::remove(angle.begin(), angle.end(), -1.f), angle.end());
  if (angle.empty())
    return {};
  std::nth_element(angle.begin(), angle.begin() + angle.size() / 2, angle.end());
  const float noise_deg = angle[angle.size() / 2] * 180.f / float(M_PI);
  const int sweeps = std::clamp(static_cast<int>((noise_deg - 4.f) / 3.f + 1.f), 0, 8);
  if (sweeps == 0)
    return {};
  std::vector<Eigen::Vector3f> normals = g.normal, next(g.normal.size());
  for (int sweep = 0; sweep < sweeps; ++sweep) {
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
    for (std::ptrdiff_t p = 0; p < n; ++p) {
      next[p] = normals[p];
      if (!g.valid[p])
        continue;
      const Eigen::Vector3f m = normals[p] + linkedMean(normals, p);
      if (m.squaredNorm() > 0.f)
        next[p] = m.normalized();
    }
    normals.swap(next);
  }
  return normals;
}

std::vector<std::pair<RibbonDirection, RibbonView>>
allRibbons(const std::vector<std::shared_ptr<const RibbonSet>>& sets)
{
  std::vector<std::pair<RibbonDirection, RibbonView>> ribbons;
  for (const auto& set : sets)
    for (std::size_t r = 0; r < set->size(); ++r)
      ribbons.emplace_back(set->direction, (*set)[r]);
  return ribbons;
}

} // namespace

StrokeLayout
detail::layoutStrokes(const RibbonGraph& g,
                      const std::vector<std::shared_ptr<const RibbonSet>>& sets,
                      bool extend_ends,
                      thread_count threads_asked)
{
  const int threads = resolveThreadCount(threads_asked);
  const auto ribbons = allRibbons(sets);
  StrokeLayout layout;
  layout.extended = extend_ends;
  // Two passes, count and fill, so that each ribbon is written in place.
  constexpr index_t none = std::numeric_limits<index_t>::max();
  std::vector<std::pair<index_t, index_t>> ends(ribbons.size());
  layout.offsets.assign(ribbons.size() + 1, 0);
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1024)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(ribbons.size()); ++r) {
    ends[r] = extensionOf(g, ribbons[r].first, ribbons[r].second, extend_ends);
    layout.offsets[r + 1] = static_cast<std::uint32_t>(ribbons[r].second.size()) +
                            (ends[r].first != none) + (ends[r].second != none);
  }
  for (std::size_t r = 0; r < ribbons.size(); ++r)
    layout.offsets[r + 1] += layout.offsets[r];
  detail::resizeLarge(layout.points, layout.offsets.back());
  std::vector<Eigen::Vector3f> smoothed = drawingNormals(g, threads);
  const std::vector<Eigen::Vector3f>& normals = smoothed.empty() ? g.normal : smoothed;
  layout.box_min.resize(ribbons.size());
  layout.box_max.resize(ribbons.size());
  layout.max_scale.resize(ribbons.size());
  std::vector<index_t> scratch;
#pragma omp parallel for num_threads(threads) schedule(dynamic, 256) private(scratch)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(ribbons.size()); ++r) {
    extendedRibbon(ribbons[r].second, ends[r], scratch);
    StrokeLayout::Point* out = layout.points.data() + layout.offsets[r];
    // The box of the ribbon's points and their largest H_p, in the same pass.
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
    float scale = 0.f;
    for (std::size_t i = 0; i < scratch.size(); ++i) {
      const index_t p = scratch[i];
      // A ribbon's points lie all over the graph's arrays: fetch those of a few points ahead
      // (8: chosen as measured, docs/tuning.md).
#if defined(__GNUC__)
      if (i + 8 < scratch.size()) {
        const index_t ahead = scratch[i + 8];
        __builtin_prefetch(&g.xyz[ahead]);
        __builtin_prefetch(&normals[ahead]);
        __builtin_prefetch(&g.scale[ahead]);
        __builtin_prefetch(&g.oriented[ahead]);
      }
#endif
      out[i] = {
        g.xyz[p], normals[p], sideAt(g, normals, scratch, i), g.scale[p], p, g.oriented[p]
      };
      lo = lo.cwiseMin(out[i].x);
      hi = hi.cwiseMax(out[i].x);
      scale = std::max(scale, out[i].scale);
    }
    layout.box_min[r] = lo;
    layout.box_max[r] = hi;
    layout.max_scale[r] = scale;
  }
  layout.node_normals = std::move(smoothed);
  layout.set_begin.assign(1, 0);
  for (const auto& set : sets)
    layout.set_begin.push_back(layout.set_begin.back() + static_cast<std::uint32_t>(set->size()));
  // Longest first, ties in ribbon order: a counting sort by length, linear in the ribbons
  // (chosen over a stable sort as measured: docs/tuning.md).
  const auto length = [&](std::size_t r) { return layout.offsets[r + 1] - layout.offsets[r]; };
  std::uint32_t longest = 0;
  for (std::size_t r = 0; r < ribbons.size(); ++r)
    longest = std::max(longest, length(r));
  std::vector<std::uint32_t> start(static_cast<std::size_t>(longest) + 2, 0);
  for (std::size_t r = 0; r < ribbons.size(); ++r)
    ++start[longest - length(r) + 1];
  std::partial_sum(start.begin(), start.end(), start.begin());
  layout.by_length.resize(ribbons.size());
  for (std::size_t r = 0; r < ribbons.size(); ++r)
    layout.by_length[start[longest - length(r)]++] = static_cast<std::uint32_t>(r);
  return layout;
}

StrokeSource::StrokeSource()
  : graph_(std::make_shared<const RibbonGraph>())
  , layout_(std::make_shared<const StrokeLayout>())
{
}

StrokeSource::StrokeSource(std::shared_ptr<const RibbonGraph> graph,
                           std::vector<std::shared_ptr<const RibbonSet>> sets,
                           thread_count threads)
  : graph_(std::move(graph))
  , sets_(std::move(sets))
{
  if (!graph_)
    throw InvalidInputError("a stroke source needs a graph.");
  graph_->checkSets(sets_);
  layout_ =
    std::make_shared<const StrokeLayout>(detail::layoutStrokes(*graph_, sets_, true, threads));
}

StrokeSource::~StrokeSource() = default;
StrokeSource::StrokeSource(const StrokeSource&) = default;
StrokeSource& StrokeSource::operator=(const StrokeSource&) = default;
StrokeSource::StrokeSource(StrokeSource&&) noexcept = default;
StrokeSource& StrokeSource::operator=(StrokeSource&&) noexcept = default;

std::size_t
StrokeSource::ribbons() const
{
  std::size_t n = 0;
  for (const auto& set : sets_)
    n += set->size();
  return n;
}

/** The layout to draw with: the source's own where it fits the style, else a fresh one. */
const StrokeLayout&
strokes::layoutFor(const StrokeSource& src,
                   const StrokeParams& style,
                   StrokeLayout& fallback,
                   int threads)
{
  if (src.layout().extended == style.extend_ends)
    return src.layout();
  fallback = detail::layoutStrokes(
    src.graph(), src.sets(), style.extend_ends, static_cast<thread_count>(threads));
  return fallback;
}

} // namespace pcl_ribbons
