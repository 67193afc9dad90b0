#include <pcl_ribbons/stroke_geometry.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numeric>
#include <stdexcept>

#include <Eigen/Geometry>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <pcl_ribbons/detail/estimation_stages.h>
#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/detail/stroke_layout.h>
#include <pcl_ribbons/ribbon_decimator.h>
#include <pcl_ribbons/errors.h>

namespace pcl_ribbons {

namespace {
std::atomic<bool> portable_stroke_loops{ false };
} // namespace

void
detail::usePortableStrokeLoops(bool portable)
{
  portable_stroke_loops.store(portable);
}

using detail::StrokeLayout;

Camera
Camera::fit(const Eigen::Vector3f& centre,
            float radius,
            float azimuth_deg,
            float elevation_deg,
            float distance)
{
  Camera c;
  const float az = azimuth_deg * static_cast<float>(M_PI) / 180.f;
  const float el = elevation_deg * static_cast<float>(M_PI) / 180.f;
  const Eigen::Vector3f dir(std::sin(az) * std::cos(el), std::sin(el), std::cos(az) * std::cos(el));
  if (!(distance > 0.f))
    distance =
      1.08f * radius / std::sin(0.5f * c.view_angle_deg * static_cast<float>(M_PI) / 180.f);
  c.focal = centre;
  c.eye = centre + distance * dir;
  // View-up: +y, made orthogonal to the view (straight up or down falls back to -z).
  Eigen::Vector3f up = Eigen::Vector3f::UnitY();
  if (std::abs(dir.dot(up)) > 0.999f)
    up = -Eigen::Vector3f::UnitZ() * (dir.y() > 0.f ? 1.f : -1.f);
  c.up = (up - up.dot(dir) * dir).normalized();
  c.parallel_scale = radius;
  return c;
}

Camera
Camera::fitPoints(const std::vector<Eigen::Vector3f>& points,
                  float azimuth_deg,
                  float elevation_deg,
                  float aspect,
                  float fill)
{
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (const auto& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  if (points.empty())
    lo = hi = Eigen::Vector3f::Zero();
  const Eigen::Vector3f centre = 0.5f * (lo + hi);
  float radius = 1e-6f;
  for (const auto& p : points)
    radius = std::max(radius, (p - centre).norm());
  // The sphere's camera gives the direction and the view-up; the distance is then the least at
  // which every point lies within `fill` of the half-angle on the picture's limiting side.
  Camera c = fit(centre, radius, azimuth_deg, elevation_deg);
  const Eigen::Vector3f back = (c.eye - c.focal).normalized();
  const Eigen::Vector3f right = c.up.cross(back);
  const float tan_half = std::tan(0.5f * c.view_angle_deg * static_cast<float>(M_PI) / 180.f);
  const float a = aspect > 0.f ? aspect : 1.f;
  float distance = 0.f, lateral_max = 1e-6f;
  for (const auto& p : points) {
    const Eigen::Vector3f d = p - centre;
    const float lateral = std::max(std::abs(d.dot(right)) / a, std::abs(d.dot(c.up)));
    lateral_max = std::max(lateral_max, lateral);
    distance = std::max(distance, d.dot(back) + lateral / (fill * tan_half));
  }
  if (!(distance > 1e-3f * radius))
    distance = 1.08f * radius / std::sin(std::atan(tan_half));
  c.eye = centre + distance * back;
  c.parallel_scale = lateral_max / fill;
  return c;
}

Projection::Projection(const Camera& c, int width, int height)
  : eye_(c.eye)
  , orthographic_(c.orthographic)
  , cx_(0.5f * width)
  , cy_(0.5f * height)
{
  // View axes as vtkCamera: z backwards (from focal point to eye), y the view-up.
  const Eigen::Vector3f back = (c.eye - c.focal).normalized();
  const Eigen::Vector3f right = c.up.cross(back).normalized();
  const Eigen::Vector3f up = back.cross(right);
  rotation_.row(0) = right;
  rotation_.row(1) = up;
  rotation_.row(2) = back;
  // VTK's view angle is vertical; pixels are square.
  focal_px_ = 0.5f * height / std::tan(0.5f * c.view_angle_deg * static_cast<float>(M_PI) / 180.f);
  ortho_px_ = 0.5f * height / c.parallel_scale;
}

void
StripMesh::clear()
{
  positions.clear();
  normals.clear();
  offsets.assign(1, 0);
}

namespace {

/** strokeWidth, inline for the builder's loop over every point of a view. */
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

} // namespace

float
strokeWidth(const StrokeParams& style,
            const Eigen::Vector3f& normal,
            const Eigen::Vector3f& view_direction,
            float scale)
{
  return widthOf(style, normal, view_direction, scale);
}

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
 * Where p lies at the edge of the data: the unit tangent direction away from its links. Inside,
 * a point has a link in each of its four directions (Left/Right/Up/Down) and their directions
 * cancel; at an edge one or two are missing and the rest lean inwards.
 */
Eigen::Vector3f
outwardAt(const RibbonGraph& g, index_t p)
{
  // Inside (every link there, most points) or alone: zero, without the four normalisations.
  const int links = (g.left[p] != p) + (g.right[p] != p) + (g.up[p] != p) + (g.down[p] != p);
  if (links == 0 || links == 4)
    return Eigen::Vector3f::Zero();
  const Eigen::Vector3f& n = g.normal[p];
  Eigen::Vector3f sum = Eigen::Vector3f::Zero();
  int missing = 0;
  for (const index_t q : { g.left[p], g.right[p], g.up[p], g.down[p] }) {
    if (q == p) {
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
 * The normals strokes are drawn with: the estimation's, or where the cloud is noisy, averaged
 * over the links. Noise is measured as the median angle between a normal and the mean of its
 * linked neighbours' (sign-matched): about 2 degrees on clean models; a sweep of averaging per
 * 3 degrees past 4, at most 8 (each sweep reaches one link further). Empty where the estimation's
 * normals are drawn as they are (no copy of them).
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
  // Measured on every 8th node (spread over the cloud by the spatial order): the median of a
  // million angles is no better than of 125,000.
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
  const int threads = detail::resolveThreadCount(threads_asked);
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
  const std::vector<Eigen::Vector3f> smoothed = drawingNormals(g, threads);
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
      // A ribbon's points lie all over the graph's arrays: fetch those of a few points ahead.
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
  layout.set_begin.assign(1, 0);
  for (const auto& set : sets)
    layout.set_begin.push_back(layout.set_begin.back() + static_cast<std::uint32_t>(set->size()));
  // Longest first, ties in ribbon order: a counting sort by length (a stable sort of the 110,000
  // ribbons of 1M points was a tenth of the layout's time, on one thread).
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

namespace {

/**
 * An occluder's half width, in units of H_p. Silhouette fins stand along the normal, not on the
 * surface: their width is not what the occluder has to cover (a wide one hides the fins of thin
 * parts such as the bunny's ears).
 */
float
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
 * pixel coordinates never reach, and was 6% of a zoomed redraw.
 */
float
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

/** Stroke density in screen space (StrokeParams::spacing): what a camera needs to thin. */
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
  int width = 0, height = 0;
  detail::UninitialisedVector<ScreenPoint> screen; ///< per layout point

  bool active() const { return px > 0.f && width > 0 && height > 0; }
  /** In front of the eye and inside the picture. */
  bool inPicture(const ScreenPoint& s) const
  {
    return s.depth > 0.f && s.x >= 0.f && s.y >= 0.f && s.x < static_cast<float>(width) &&
           s.y < static_cast<float>(height);
  }
  /** The scale of strokes at a point of H_p h: the larger of h and the mean gap in the world. */
  float strokeScale(const ScreenPoint& s, float h) const
  {
    return s.depth > 0.f ? std::max(h, mean_gap * px / s.px_per_unit) : h;
  }
};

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
 * The spacing for a camera, into `s` (its buffer reused, sized for every layout point; the
 * points are projected with the widths, layoutWidths).
 */
void
spacingFor(const StrokeLayout& layout, const Camera& camera, const StrokeParams& style, Spacing& s)
{
  s.px = style.spacing;
  s.width = camera.width_px;
  s.height = camera.height_px;
  if (s.active())
    detail::resizeLarge(s.screen, layout.points.size());
}

/**
 * With a spacing (and so a picture size): per ribbon, whether any of it can reach the picture.
 * A ribbon is left out where the box of its points, grown by its occluder's half width, lies in
 * front of the eye and its projection (Projection::screenBoxOf), grown by a pixel, misses the
 * picture: none of its points is in the picture (no run of it is drawn) and its occluder hides
 * nothing in it (Builder::outsidePicture), and leaving it out changes nothing (a zoomed view shows
 * a part). Empty: every ribbon is visible.
 */
std::vector<std::uint8_t>
visibleRibbons(const StrokeLayout& layout,
               const Camera& camera,
               const StrokeParams& style,
               int threads)
{
  std::vector<std::uint8_t> visible;
  if (!(style.spacing > 0.f) || camera.width_px <= 0 || camera.height_px <= 0 ||
      layout.box_min.size() != layout.ribbons())
    return visible;
  const Projection project(camera, camera.width_px, camera.height_px);
  const float k = occluderHalfWidth(style);
  const float w = static_cast<float>(camera.width_px), h = static_cast<float>(camera.height_px);
  visible.assign(layout.ribbons(), 1);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(layout.ribbons()); ++r) {
    const float grow = k * layout.max_scale[r];
    const Eigen::Vector3f lo = layout.box_min[r] - Eigen::Vector3f::Constant(grow);
    const Eigen::Vector3f hi = layout.box_max[r] + Eigen::Vector3f::Constant(grow);
    Eigen::Vector4f box;
    if (project.screenBoxOf(lo, hi, box) &&
        (box[2] + 1.f < 0.f || box[3] + 1.f < 0.f || box[0] - 1.f > w || box[1] - 1.f > h))
      visible[r] = 0;
  }
  return visible;
}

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
    // taken once: this loop was a quarter of a zoomed redraw). Then the rest of the disc, block
    // by block, skipping blocks nobody claimed.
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

  void claim(float x, float y, float depth, std::uint32_t ribbon)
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

private:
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
constexpr std::size_t ribbon_chunk = 256;

/**
 * The strokes chosen for a spacing: each run of a ribbon's points with W > 0, reverse-subdivided
 * along, with widths and where its points land; `drawn` are the pieces the thinning across keeps.
 */
struct Runs
{
  /**
   * The points of the runs that are reverse-subdivided; the others are read where they are, in
   * the layout (a zoomed view coarsens little, and a copy of every point was a tenth of it).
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

float
screenLength(const ScreenPoint* s, std::size_t n)
{
  float length = 0.f;
  for (std::size_t q = 1; q < n; ++q)
    length += screenStep(s[q - 1], s[q]);
  return length;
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
  // Scratch kept per thread: a run is short, and there are a hundred thousand of them.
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
  // point's long link into a denser part, as where a scan's rays graze) ends the stroke.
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
           std::vector<ClaimGrid>& batch_grids)
{
  // Cells three quarters of a spacing wide (half: the same picture, 1.5x the time), but never more
  // than about 4M of them (16 bytes each) for a tiny spacing or a huge picture.
  const float area = static_cast<float>(sp.width) * static_cast<float>(sp.height);
  const float cell = std::max({ 0.75f * sp.px, 0.25f, std::sqrt(area / 4e6f) });
  // All pieces drawn and those of the current batch, per set: the last build's grids where they
  // fit (cleared in the time of their claims), else new ones.
  const bool fit = grids.size() == layout.sets() && batch_grids.size() == layout.sets() &&
                   std::all_of(grids.begin(), grids.end(), [&](const ClaimGrid& g) {
                     return g.fits(sp.width, sp.height, cell);
                   });
  if (fit) {
    for (ClaimGrid& g : grids)
      g.clear();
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
  const auto setOf = [&](std::uint32_t r) {
    return static_cast<std::size_t>(
      std::upper_bound(layout.set_begin.begin(), layout.set_begin.end(), r) -
      layout.set_begin.begin() - 1);
  };
  const auto free = [&](const ClaimGrid& grid, std::uint32_t r, std::uint32_t q) {
    const ScreenPoint& s = runs.screen[q];
    const float tolerance = 2.f * std::max(runs.scale[q], sp.px / s.px_per_unit);
    const float sep = runs.separation[q];
    return sep > 0.f && !grid.blocked(s.x, s.y, sp.keep_out * sep, s.depth, tolerance, r);
  };
  auto& accept = runs.accept;
  detail::resizeLarge(accept, runs.points());
  // Longest first, only the ribbons with a run to draw (a zoomed view leaves most without):
  // batches of ribbons that have something to test, and no parallel pass for empty ones.
  std::vector<std::uint32_t> order;
  order.reserve(layout.by_length.size());
  for (const std::uint32_t r : layout.by_length)
    if (runs.ribbon_runs[r + 1] > runs.ribbon_runs[r])
      order.push_back(r);
  constexpr std::size_t batch = 256;
  std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>> drawn_by_set(layout.sets());
  // Ribbon r's points against the pieces of the batches before its own (grid): accept[] set.
  const auto test = [&](std::uint32_t r, const ClaimGrid& grid) {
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
        return sp.inPicture(s[i]) && free(grid, r, o + i);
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
  };
  // Ribbon r's accepted points against its batch's pieces so far; the pieces kept are claimed.
  const auto claim = [&](std::uint32_t r, std::size_t set) {
    ClaimGrid& grid = grids[set];
    ClaimGrid& batch_grid = batch_grids[set];
    auto& drawn = drawn_by_set[set];
    for (std::uint32_t k = runs.ribbon_runs[r]; k < runs.ribbon_runs[r + 1]; ++k) {
      const std::uint32_t o = runs.offsets[k], m = runs.offsets[k + 1] - o;
      std::uint8_t* ok = accept.data() + o;
      for (std::uint32_t i = 0; i < m; ++i)
        if (ok[i]) // against the batch's strokes so far (none yet: nothing changes)
          ok[i] = free(batch_grid, r, o + i);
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
        i = j;
      }
    }
  };
  std::vector<std::uint8_t> set_of(order.size());
  for (std::size_t t = 0; t < order.size(); ++t)
    set_of[t] = static_cast<std::uint8_t>(setOf(order[t]));
  const int sets = static_cast<int>(layout.sets());
  if (sets > 1 && threads <= sets) {
    // As many sets as threads or more (cross-hatching on two): each set goes through all the
    // batches on a thread of its own, its grid in that core's cache and no thread waiting for
    // the other at every batch. The batches are the same, so are the strokes.
#pragma omp parallel for num_threads(threads) schedule(static, 1)
    for (int set = 0; set < sets; ++set)
      for (std::size_t b0 = 0; b0 < order.size(); b0 += batch) {
        const std::size_t b1 = std::min(order.size(), b0 + batch);
        for (std::size_t t = b0; t < b1; ++t)
          if (set_of[t] == set)
            test(order[t], grids[set]);
        for (std::size_t t = b0; t < b1; ++t)
          if (set_of[t] == set)
            claim(order[t], static_cast<std::size_t>(set));
        batch_grids[set].clear();
      }
  }
  else
    for (std::size_t b0 = 0; b0 < order.size(); b0 += batch) {
      const std::size_t b1 = std::min(order.size(), b0 + batch);
#pragma omp parallel for num_threads(threads) schedule(dynamic, 4)
      for (std::ptrdiff_t t = static_cast<std::ptrdiff_t>(b0); t < static_cast<std::ptrdiff_t>(b1);
           ++t) {
        test(order[t], grids[set_of[t]]);
      }
      // The sets' grids are apart: each set's ribbons are claimed in order on a thread of its own.
#pragma omp parallel for num_threads(std::max(1, std::min(threads, sets))) schedule(static, 1)
      for (int set = 0; set < sets; ++set)
        for (std::size_t t = b0; t < b1; ++t)
          if (set_of[t] == set)
            claim(order[t], static_cast<std::size_t>(set));
      for (ClaimGrid& g : batch_grids)
        g.clear();
    }
  for (const auto& drawn : drawn_by_set)
    runs.drawn.insert(runs.drawn.end(), drawn.begin(), drawn.end());
  std::sort(runs.drawn.begin(), runs.drawn.end());
}

struct Builder
{
  const StrokeLayout& layout;
  const Camera& camera;
  const StrokeParams& style;
  const Widths& width; ///< per layout point
  const Spacing& spacing;
  const std::vector<std::uint8_t>& visible; ///< per ribbon (empty: all)

  int copies(const StrokeLayout::Point& p) const
  {
    if (style.style == StrokeStyle::silhouette)
      return 1;
    if (style.one_sided_when_oriented && p.oriented)
      return 1;
    return style.eye_side_strip ? 1 : 2;
  }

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
  std::uint32_t occluderStride(std::size_t r, float k) const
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
  Counts run(std::size_t r, std::uint32_t stride, StrokeGeometry* mesh, Counts at) const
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
        // Behind the surface for strokes on it; on the surface for silhouette fins, where a deeper
        // occluder lets fins of the far side of a rim through (bun_zipper F1 0.86 -> 0.83).
        const float depth = style.style == StrokeStyle::silhouette ? 0.f : style.occluder_depth;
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
        mesh->occluders.offsets[at.occluder_strips + 1] =
          at.occluder_vertices + c.occluder_vertices;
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
  void writeShaded(const StrokeLayout::Point* pts,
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
};

/** The layout to draw with: the source's own where it fits the style, else a fresh one. */
const StrokeLayout&
layoutFor(const StrokeSource& src, const StrokeParams& style, StrokeLayout& fallback, int threads)
{
  if (src.layout().extended == style.extend_ends)
    return src.layout();
  fallback = detail::layoutStrokes(
    src.graph(), src.sets(), style.extend_ends, static_cast<thread_count>(threads));
  return fallback;
}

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
  WidthsAndScreenSse(const Projection& project, const Camera& camera, const StrokeParams& style)
    : project_(project)
    , camera_(camera)
    , style_(style)
  {
    const Eigen::Matrix3f& m = project.rotation();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        m_[r][c] = _mm_set1_ps(m(r, c));
    for (int a = 0; a < 3; ++a) {
      eye_[a] = _mm_set1_ps(project.eye()[a]);
      camera_eye_[a] = _mm_set1_ps(camera.eye[a]);
    }
    // The view direction of an orthographic camera is one for all points.
    const Eigen::Vector3f flat = (camera.focal - camera.eye).normalized();
    for (int a = 0; a < 3; ++a)
      flat_[a] = _mm_set1_ps(flat[a]);
  }

  void operator()(const StrokeLayout& layout,
                  std::size_t b,
                  std::size_t e,
                  float* width,
                  ScreenPoint* screen) const
  {
    using P = StrokeLayout::Point;
    static_assert(offsetof(P, normal) == 12 && offsetof(P, scale) == 36, "the loads below");
    static_assert(sizeof(ScreenPoint) == 16, "four floats");
    const auto splat = [](float v) { return _mm_set1_ps(v); };
    const auto select = [](__m128 mask, __m128 a, __m128 b) {
      return _mm_or_ps(_mm_and_ps(mask, a), _mm_andnot_ps(mask, b));
    };
    const __m128 cx = splat(project_.centre().x()), cy = splat(project_.centre().y());
    const bool ortho = project_.orthographic();
    const __m128 focal = splat(project_.focalPx()), ortho_px = splat(project_.orthoPx());
    const __m128 zero = _mm_setzero_ps(), one = splat(1.f);
    const __m128 sign = splat(-0.f), abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
    const bool shaded = style_.style == StrokeStyle::shaded;
    const __m128 wmax = splat(style_.wmax), tau = splat(style_.tau);
    std::size_t i = b;
    for (; i + 4 <= e; i += 4) {
      const P* pts = layout.points.data() + i;
      __m128 x = _mm_loadu_ps(pts[0].x.data()), y = _mm_loadu_ps(pts[1].x.data()),
             z = _mm_loadu_ps(pts[2].x.data()), nx = _mm_loadu_ps(pts[3].x.data());
      _MM_TRANSPOSE4_PS(x, y, z, nx); // x, y, z and the normal's x of the four points
      __m128 ny = _mm_loadu_ps(pts[0].normal.data() + 1),
             nz = _mm_loadu_ps(pts[1].normal.data() + 1),
             s0 = _mm_loadu_ps(pts[2].normal.data() + 1),
             s1 = _mm_loadu_ps(pts[3].normal.data() + 1);
      _MM_TRANSPOSE4_PS(ny, nz, s0, s1); // the normal's y and z (then the sides', unused)
      const __m128 scale = _mm_setr_ps(pts[0].scale, pts[1].scale, pts[2].scale, pts[3].scale);
      // screenPoint: Projection::withScale.
      const __m128 dx = _mm_sub_ps(x, eye_[0]), dy = _mm_sub_ps(y, eye_[1]),
                   dz = _mm_sub_ps(z, eye_[2]);
      const auto row = [&](int r) {
        return _mm_add_ps(_mm_mul_ps(m_[r][0], dx),
                          _mm_add_ps(_mm_mul_ps(m_[r][1], dy), _mm_mul_ps(m_[r][2], dz)));
      };
      const __m128 vx = row(0), vy = row(1), vz = row(2);
      const __m128 depth = _mm_xor_ps(vz, sign);
      const __m128 k = ortho ? ortho_px : _mm_div_ps(focal, depth);
      __m128 sx = _mm_add_ps(cx, _mm_mul_ps(vx, k)), sy = _mm_sub_ps(cy, _mm_mul_ps(vy, k)),
             sd = depth, sk = select(_mm_cmpgt_ps(depth, zero), k, one);
      _MM_TRANSPOSE4_PS(sx, sy, sd, sk);
      _mm_storeu_ps(&screen[i].x, sx);
      _mm_storeu_ps(&screen[i + 1].x, sy);
      _mm_storeu_ps(&screen[i + 2].x, sd);
      _mm_storeu_ps(&screen[i + 3].x, sk);
      // widthAt: widthOf with Camera::viewDirection.
      __m128 wx = flat_[0], wy = flat_[1], wz = flat_[2];
      if (!ortho) {
        wx = _mm_sub_ps(x, camera_eye_[0]), wy = _mm_sub_ps(y, camera_eye_[1]),
        wz = _mm_sub_ps(z, camera_eye_[2]);
        const __m128 n2 =
          _mm_add_ps(_mm_mul_ps(wx, wx), _mm_add_ps(_mm_mul_ps(wy, wy), _mm_mul_ps(wz, wz)));
        const __m128 positive = _mm_cmpgt_ps(n2, zero), root = _mm_sqrt_ps(n2);
        wx = select(positive, _mm_div_ps(wx, root), wx);
        wy = select(positive, _mm_div_ps(wy, root), wy);
        wz = select(positive, _mm_div_ps(wz, root), wz);
      }
      __m128 w;
      if (shaded)
        w = _mm_mul_ps(wmax, scale);
      else {
        const __m128 dot =
          _mm_add_ps(_mm_mul_ps(nx, wx), _mm_add_ps(_mm_mul_ps(ny, wy), _mm_mul_ps(nz, wz)));
        const __m128 abs_cos = _mm_and_ps(dot, abs_mask);
        w = _mm_mul_ps(_mm_mul_ps(wmax, _mm_sub_ps(_mm_sub_ps(one, abs_cos), tau)), scale);
      }
      _mm_storeu_ps(width + i, w);
    }
    for (; i < e; ++i) {
      const P& p = layout.points[i];
      screen[i] = screenPoint(project_, p.x);
      width[i] = widthOf(style_, p.normal, camera_.viewDirection(p.x), p.scale);
    }
  }

private:
  const Projection& project_;
  const Camera& camera_;
  const StrokeParams& style_;
  __m128 m_[3][3];
  __m128 eye_[3], camera_eye_[3], flat_[3];
};
#endif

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
          !portable_stroke_loops.load();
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

/** layoutWidths with nothing after each ribbon. */
void
layoutWidths(const StrokeLayout& layout,
             const RibbonGraph& g,
             const Camera& camera,
             const StrokeParams& style,
             const std::vector<std::uint8_t>& visible,
             int threads,
             Widths& width,
             Spacing* spacing = nullptr)
{
  layoutWidths(layout, g, camera, style, visible, threads, width, spacing, [](std::size_t) {});
}

} // namespace

void
detail::viewPoints(const StrokeSource& src,
                   const Camera& camera,
                   const StrokeParams& style,
                   thread_count threads,
                   std::vector<float>& widths,
                   std::vector<Eigen::Vector4f>& screen)
{
  const int t = detail::resolveThreadCount(threads);
  StrokeLayout fallback;
  const StrokeLayout& layout = layoutFor(src, style, fallback, t);
  Spacing spacing;
  spacingFor(layout, camera, style, spacing);
  Widths width;
  layoutWidths(layout, src.graph(), camera, style, {}, t, width, &spacing);
  widths.assign(width.begin(), width.end());
  screen.clear();
  for (const ScreenPoint& s : spacing.screen)
    screen.emplace_back(s.x, s.y, s.depth, s.px_per_unit);
}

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

void
buildStrokes(const StrokeSource& src,
             const Camera& camera,
             const StrokeParams& style,
             StrokeGeometry& out,
             thread_count threads_asked)
{
  const int threads = detail::resolveThreadCount(threads_asked);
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
    thinAcross(layout, spacing, runs, threads, scratch.grids, scratch.batch_grids);
  }
  else {
    layoutWidths(layout, src.graph(), camera, style, visible, threads, width);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
    for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(count); ++r)
      stride[r] = builder.occluderStride(r, k);
  }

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
  // With a spacing, the shaded strips are the pieces chosen, after the ribbons' (none).
  const std::size_t pieces = runs.drawn.size();
  std::vector<std::uint32_t> piece_vertex(pieces + 1, at[count].shaded_vertices);
  std::vector<std::uint32_t> piece_strip(pieces + 1, at[count].shaded_strips);
  for (std::size_t k = 0; k < pieces; ++k) {
    const auto [b, e] = runs.drawn[k];
    const int copies = builder.copies(*runs.pointsFrom(b));
    piece_vertex[k + 1] = piece_vertex[k] + static_cast<std::uint32_t>(2 * copies * (e - b));
    piece_strip[k + 1] = piece_strip[k] + static_cast<std::uint32_t>(copies);
  }
  at[count].shaded_vertices = piece_vertex[pieces];
  at[count].shaded_strips = piece_strip[pieces];
  // Room for the widest view (every point drawn, twice) so that later views never reallocate.
  const std::size_t most = 4 * layout.points.size();
  detail::reserveLarge(out.shaded.positions, most);
  detail::reserveLarge(out.shaded.normals, most);
  detail::reserveLarge(out.occluders.positions, at[count].occluder_vertices);
  out.shaded.positions.resize(at[count].shaded_vertices);
  out.shaded.normals.resize(at[count].shaded_vertices);
  out.shaded.offsets.resize(at[count].shaded_strips + 1);
  out.shaded.offsets[0] = 0;
  out.occluders.positions.resize(at[count].occluder_vertices);
  out.occluders.normals.clear();
  out.occluders.offsets.resize(at[count].occluder_strips + 1);
  out.occluders.offsets[0] = 0;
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

} // namespace pcl_ribbons
