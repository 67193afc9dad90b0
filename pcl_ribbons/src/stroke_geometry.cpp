#include <pcl_ribbons/stroke_geometry.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Geometry>

#include <pcl_ribbons/detail/estimation_stages.h>
#include <pcl_ribbons/detail/stroke_layout.h>
#include <pcl_ribbons/errors.h>

namespace pcl_ribbons {

using detail::StrokeLayout;

Eigen::Vector3f
Camera::viewDirection(const Eigen::Vector3f& p) const
{
  const Eigen::Vector3f d = orthographic ? Eigen::Vector3f(focal - eye) : Eigen::Vector3f(p - eye);
  return d.normalized();
}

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

void
StripMesh::clear()
{
  positions.clear();
  normals.clear();
  offsets.assign(1, 0);
}

float
strokeWidth(const StrokeParams& style,
            const Eigen::Vector3f& normal,
            const Eigen::Vector3f& view_direction,
            float scale)
{
  if (style.style == StrokeStyle::shaded)
    return style.wmax * scale;
  const float abs_cos = std::abs(normal.dot(view_direction));
  return style.wmax * (1.f - abs_cos - style.tau) * scale;
}

namespace {

/** A ribbon's points with the extension of §4: one more point at each end along next_*. */
void
extendedRibbon(const RibbonGraph& g,
               RibbonDirection dir,
               const RibbonView& body,
               bool extend,
               std::vector<index_t>& out)
{
  out.assign(body.begin(), body.end());
  if (!extend)
    return;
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
  if (b != body.back() && g.valid[b] && !(front && b == f))
    out.push_back(b);
  if (front)
    out.insert(out.begin(), f);
}

/** Unit vector across the ribbon in the tangent plane: t x n (any perpendicular if t || n). */
Eigen::Vector3f
sideAt(const RibbonGraph& g, const std::vector<index_t>& r, std::size_t i)
{
  const std::size_t a = i == 0 ? 0 : i - 1;
  const std::size_t b = i + 1 == r.size() ? i : i + 1;
  const Eigen::Vector3f& n = g.normal[r[i]];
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
  layout.offsets.assign(ribbons.size() + 1, 0);
  std::vector<index_t> scratch;
  for (std::size_t r = 0; r < ribbons.size(); ++r)
    layout.offsets[r + 1] = layout.offsets[r] + static_cast<std::uint32_t>(
                                                  ribbons[r].second.size() + (extend_ends ? 2 : 0));
  // Extensions are counted as at most two; fill, then close the gaps of the missing ones.
  layout.points.resize(layout.offsets.back());
  std::vector<std::uint32_t> used(ribbons.size());
#pragma omp parallel for num_threads(threads) schedule(dynamic, 256) private(scratch)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(ribbons.size()); ++r) {
    extendedRibbon(g, ribbons[r].first, ribbons[r].second, extend_ends, scratch);
    StrokeLayout::Point* out = layout.points.data() + layout.offsets[r];
    for (std::size_t i = 0; i < scratch.size(); ++i) {
      const index_t p = scratch[i];
      out[i] = { g.xyz[p],   g.normal[p], sideAt(g, scratch, i), outwardAt(g, p),
                 g.scale[p], p,           g.oriented[p] };
    }
    used[r] = static_cast<std::uint32_t>(scratch.size());
  }
  std::uint32_t write = 0;
  for (std::size_t r = 0; r < ribbons.size(); ++r) {
    const std::uint32_t read = layout.offsets[r];
    std::copy(layout.points.begin() + read,
              layout.points.begin() + read + used[r],
              layout.points.begin() + write);
    layout.offsets[r] = write;
    write += used[r];
  }
  layout.offsets.back() = write;
  layout.points.resize(write);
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

/** Calls f(i, j) for each run [i, j) of at least two points with W > 0 of a laid-out ribbon. */
template<typename F>
void
forEachRun(const float* width, std::size_t m, F&& f)
{
  std::size_t i = 0;
  while (i < m) {
    while (i < m && !(width[i] > 0.f))
      ++i;
    std::size_t j = i;
    while (j < m && width[j] > 0.f)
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

struct Builder
{
  const StrokeLayout& layout;
  const Camera& camera;
  const StrokeParams& style;
  const std::vector<float>& width; ///< per layout point

  int copies(const StrokeLayout::Point& p) const
  {
    if (style.style == StrokeStyle::silhouette)
      return 1;
    if (style.one_sided_when_oriented && p.oriented)
      return 1;
    return style.eye_side_strip ? 1 : 2;
  }

  /** Counts, or with `mesh` set writes, the strips of ribbon r. */
  Counts run(std::size_t r, StrokeGeometry* mesh, Counts at) const
  {
    Counts c;
    const StrokeLayout::Point* pts = layout.points.data() + layout.offsets[r];
    const float* w = width.data() + layout.offsets[r];
    const std::size_t m = layout.offsets[r + 1] - layout.offsets[r];
    if (m < 2)
      return c;
    // Occluder: the whole extended ribbon, constant width, on the surface.
    c.occluder_vertices = static_cast<std::uint32_t>(2 * m);
    c.occluder_strips = 1;
    if (mesh) {
      Eigen::Vector3f* out = mesh->occluders.positions.data() + at.occluder_vertices;
      // Silhouette fins stand along the normal, not on the surface: their width is not what the
      // occluder has to cover (a wide one hides the fins of thin parts such as the bunny's ears).
      const float on_surface = style.style == StrokeStyle::silhouette ? 0.f : style.wmax;
      const float k = 0.5f * (on_surface + style.occluder_extra);
      // Behind the surface for strokes on it; on the surface for silhouette fins, where a deeper
      // occluder lets fins of the far side of a rim through (bun_zipper F1 0.86 -> 0.83).
      const float depth = style.style == StrokeStyle::silhouette ? 0.f : style.occluder_depth;
      for (std::size_t i = 0; i < m; ++i) {
        const float half = k * pts[i].scale;
        const Eigen::Vector3f base =
          pts[i].x + (depth * pts[i].scale) * camera.viewDirection(pts[i].x);
        out[2 * i] = base + half * pts[i].side;
        out[2 * i + 1] = base - half * pts[i].side;
      }
      mesh->occluders.offsets[at.occluder_strips + 1] = at.occluder_vertices + c.occluder_vertices;
    }
    // Shaded: each run of points with W > 0, once per copy (+d, and -d unless one-sided).
    forEachRun(w, m, [&](std::size_t i, std::size_t j) {
      const int k = copies(pts[i]);
      for (int copy = 0; copy < k; ++copy) {
        if (mesh)
          writeShaded(pts,
                      w,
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

  void writeShaded(const StrokeLayout::Point* pts,
                   const float* w,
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
        fin ? p.x : Eigen::Vector3f(p.x + (side_sign * style.offset * p.scale) * p.normal);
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

std::vector<float>
layoutWidths(const StrokeLayout& layout,
             const Camera& camera,
             const StrokeParams& style,
             int threads)
{
  std::vector<float> width(layout.points.size());
#pragma omp parallel for num_threads(threads) schedule(static)
  for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(width.size()); ++i) {
    const StrokeLayout::Point& p = layout.points[i];
    const Eigen::Vector3f view = camera.viewDirection(p.x);
    width[i] = strokeWidth(style, p.normal, view, p.scale);
    if (style.style == StrokeStyle::silhouette && style.boundary_tilt < 1.f &&
        p.outward.squaredNorm() > 0.f) {
      // A scan's edge is an occluding contour where the surface, going on past the edge, goes
      // away from the eye (its outward tangent points along the view): it went on out of the
      // sensor's sight. Drawn as a silhouette. Where the data simply ends on a surface that faces
      // the eye, the outward tangent lies across the view, and nothing is drawn.
      if (p.outward.dot(view) > style.boundary_tilt)
        width[i] =
          std::max(width[i], style.boundary_width * style.wmax * (1.f - style.tau) * p.scale);
    }
  }
  return width;
}

} // namespace

std::vector<StrokePolyline>
strokePolylines(const StrokeSource& src, const Camera& camera, const StrokeParams& style)
{
  StrokeLayout fallback;
  const StrokeLayout& layout = layoutFor(src, style, fallback, 1);
  const std::vector<float> width = layoutWidths(layout, camera, style, 1);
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
  const std::vector<float> width = layoutWidths(layout, camera, style, threads);
  const std::size_t count = layout.ribbons();

  const Builder builder{ layout, camera, style, width };
  std::vector<Counts> at(count + 1);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(count); ++r)
    at[r + 1] = builder.run(r, nullptr, Counts{});
  for (std::size_t r = 0; r < count; ++r) {
    at[r + 1].shaded_vertices += at[r].shaded_vertices;
    at[r + 1].shaded_strips += at[r].shaded_strips;
    at[r + 1].occluder_vertices += at[r].occluder_vertices;
    at[r + 1].occluder_strips += at[r].occluder_strips;
  }
  // Room for the widest view (every point drawn, twice) so that later views never reallocate.
  const std::size_t most = 4 * layout.points.size();
  if (out.shaded.positions.capacity() < most) {
    out.shaded.positions.reserve(most);
    out.shaded.normals.reserve(most);
  }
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
    builder.run(r, &out, at[r]);
}

} // namespace pcl_ribbons
