#include <pcl_ribbons/stroke_geometry.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <Eigen/Geometry>

#include <pcl_ribbons/estimation_stages.h>

namespace pcl_ribbons {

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
    distance = 1.08f * radius / std::sin(0.5f * c.view_angle_deg * static_cast<float>(M_PI) / 180.f);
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

void
StripMesh::clear()
{
  positions.clear();
  normals.clear();
  offsets.assign(1, 0);
}

StrokeSource
makeStrokeSource(RibbonGraph graph,
                 const pcl::PointCloud<RibbonFrame>& frames,
                 std::vector<RibbonSet> sets)
{
  if (frames.size() != graph.size())
    throw std::invalid_argument("strokes need one frame per point of the graph");
  StrokeSource s;
  s.graph = std::move(graph);
  s.normals.resize(frames.size());
  s.oriented.resize(frames.size());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    s.normals[i] = frames[i].getNormalVector3fMap();
    s.oriented[i] = frames[i].oriented;
  }
  s.sets = std::move(sets);
  return s;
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

/** A ribbon with its end extensions: up to two extra points around the ribbon's own. */
struct ExtendedRibbon
{
  index_t front = -1;
  RibbonView body;
  index_t back = -1;

  std::size_t size() const { return body.size() + (front >= 0) + (back >= 0); }
  index_t operator[](std::size_t i) const
  {
    if (front >= 0) {
      if (i == 0)
        return front;
      --i;
    }
    return i < body.size() ? body[i] : back;
  }
};

ExtendedRibbon
extend(const StrokeSource& src, RibbonDirection dir, const RibbonView& body, bool on)
{
  ExtendedRibbon e;
  e.body = body;
  if (!on)
    return e;
  const RibbonGraph& g = src.graph;
  index_t f, b;
  if (body.size() == 1) {
    f = g.first(dir)[body[0]];
    b = g.second(dir)[body[0]];
  }
  else {
    f = g.next(dir, body[1], body[0]);
    b = g.next(dir, body[body.size() - 2], body.back());
  }
  if (f != body.front() && g.valid[f])
    e.front = f;
  if (b != body.back() && g.valid[b] && b != e.front)
    e.back = b;
  return e;
}

std::vector<float>
pointWidths(const StrokeSource& src, const Camera& camera, const StrokeParams& style, int threads)
{
  const std::size_t n = src.graph.size();
  if (src.normals.size() != n || src.oriented.size() != n)
    throw std::invalid_argument("a stroke source needs one normal per point");
  std::vector<float> width(n);
#pragma omp parallel for num_threads(threads) schedule(static)
  for (std::ptrdiff_t p = 0; p < static_cast<std::ptrdiff_t>(n); ++p)
    width[p] = src.graph.valid[p]
                   ? strokeWidth(style, src.normals[p], camera.viewDirection(src.graph.xyz[p]),
                                 src.graph.scale[p])
                   : 0.f;
  return width;
}

std::vector<std::pair<RibbonDirection, RibbonView>>
allRibbons(const StrokeSource& src)
{
  std::vector<std::pair<RibbonDirection, RibbonView>> ribbons;
  for (const RibbonSet& set : src.sets)
    for (std::size_t r = 0; r < set.size(); ++r)
      ribbons.emplace_back(set.direction, set[r]);
  return ribbons;
}

/** Calls f(i, j) for each run [i, j) of at least two points with W > 0 of an extended ribbon. */
template <typename F>
void
forEachRun(const ExtendedRibbon& r, const std::vector<float>& width, F&& f)
{
  const std::size_t m = r.size();
  std::size_t i = 0;
  while (i < m) {
    while (i < m && !(width[r[i]] > 0.f))
      ++i;
    std::size_t j = i;
    while (j < m && width[r[j]] > 0.f)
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
  const StrokeSource& src;
  const Camera& camera;
  const StrokeParams& style;
  const std::vector<float>& width;

  int copies(index_t p) const
  {
    if (style.style == StrokeStyle::silhouette)
      return 1;
    return style.one_sided_when_oriented && src.oriented[p] ? 1 : 2;
  }

  /** Counts, or with `mesh` set writes, the strips of one extended ribbon. */
  Counts run(const ExtendedRibbon& r, StrokeGeometry* mesh, Counts at) const
  {
    Counts c;
    const std::size_t m = r.size();
    if (m < 2)
      return c;
    // Occluder: the whole extended ribbon, constant width, on the surface.
    c.occluder_vertices = static_cast<std::uint32_t>(2 * m);
    c.occluder_strips = 1;
    if (mesh) {
      Eigen::Vector3f* out = mesh->occluders.positions.data() + at.occluder_vertices;
      for (std::size_t i = 0; i < m; ++i) {
        const index_t p = r[i];
        const float half = 0.5f * (style.wmax + style.occluder_extra) * src.graph.scale[p];
        const Eigen::Vector3f s = side(r, i);
        out[2 * i] = src.graph.xyz[p] + half * s;
        out[2 * i + 1] = src.graph.xyz[p] - half * s;
      }
      mesh->occluders.offsets[at.occluder_strips + 1] = at.occluder_vertices + c.occluder_vertices;
    }
    // Shaded: each run of points with W > 0, once per copy (+d, and -d unless one-sided).
    forEachRun(r, width, [&](std::size_t i, std::size_t j) {
      const int k = copies(r[i]);
      for (int copy = 0; copy < k; ++copy) {
        if (mesh)
          writeShaded(r, i, j, copy == 0 ? 1.f : -1.f, *mesh, at.shaded_vertices + c.shaded_vertices,
                      at.shaded_strips + c.shaded_strips);
        c.shaded_vertices += static_cast<std::uint32_t>(2 * (j - i));
        c.shaded_strips += 1;
      }
    });
    return c;
  }

  Eigen::Vector3f tangent(const ExtendedRibbon& r, std::size_t i) const
  {
    const std::size_t a = i == 0 ? 0 : i - 1;
    const std::size_t b = i + 1 == r.size() ? i : i + 1;
    return src.graph.xyz[r[b]] - src.graph.xyz[r[a]];
  }

  /** Unit vector across the ribbon in the tangent plane: t x n. */
  Eigen::Vector3f side(const ExtendedRibbon& r, std::size_t i) const
  {
    const Eigen::Vector3f& n = src.normals[r[i]];
    Eigen::Vector3f s = tangent(r, i).cross(n);
    const float len = s.norm();
    return len > 0.f ? Eigen::Vector3f(s / len) : Eigen::Vector3f(n.unitOrthogonal());
  }

  void writeShaded(const ExtendedRibbon& r,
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
      const index_t p = r[q];
      const Eigen::Vector3f& x = src.graph.xyz[p];
      const Eigen::Vector3f& n = src.normals[p];
      const Eigen::Vector3f s = side(r, q);
      const Eigen::Vector3f view = camera.viewDirection(x);
      const float half = 0.5f * width[p];
      Eigen::Vector3f across = fin ? n : s;
      Eigen::Vector3f facing = fin ? s : n;
      if (facing.dot(view) > 0.f)
        facing = -facing;
      const Eigen::Vector3f base = fin ? x : Eigen::Vector3f(x + sign * style.offset * src.graph.scale[p] * n);
      pos[2 * (q - i)] = base + half * across;
      pos[2 * (q - i) + 1] = base - half * across;
      nrm[2 * (q - i)] = facing;
      nrm[2 * (q - i) + 1] = facing;
    }
    mesh.shaded.offsets[strip + 1] = vertex + static_cast<std::uint32_t>(2 * (j - i));
  }
};

}  // namespace

std::vector<StrokePolyline>
strokePolylines(const StrokeSource& src, const Camera& camera, const StrokeParams& style)
{
  const std::vector<float> width = pointWidths(src, camera, style, 1);
  std::vector<StrokePolyline> lines;
  for (const auto& [dir, body] : allRibbons(src)) {
    const ExtendedRibbon r = extend(src, dir, body, style.extend_ends);
    forEachRun(r, width, [&](std::size_t i, std::size_t j) {
      StrokePolyline line;
      for (std::size_t q = i; q < j; ++q) {
        line.points.push_back(r[q]);
        line.widths.push_back(width[r[q]]);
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
             int threads)
{
  threads = resolveThreadCount(threads);
  const std::vector<float> width = pointWidths(src, camera, style, threads);
  const auto ribbons = allRibbons(src);
  const std::size_t count = ribbons.size();

  const Builder builder{src, camera, style, width};
  std::vector<Counts> at(count + 1);
#pragma omp parallel for num_threads(threads) schedule(dynamic, 256)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(count); ++r)
    at[r + 1] = builder.run(extend(src, ribbons[r].first, ribbons[r].second, style.extend_ends),
                            nullptr, Counts{});
  for (std::size_t r = 0; r < count; ++r) {
    at[r + 1].shaded_vertices += at[r].shaded_vertices;
    at[r + 1].shaded_strips += at[r].shaded_strips;
    at[r + 1].occluder_vertices += at[r].occluder_vertices;
    at[r + 1].occluder_strips += at[r].occluder_strips;
  }
  out.shaded.positions.resize(at[count].shaded_vertices);
  out.shaded.normals.resize(at[count].shaded_vertices);
  out.shaded.offsets.assign(at[count].shaded_strips + 1, 0);
  out.occluders.positions.resize(at[count].occluder_vertices);
  out.occluders.normals.clear();
  out.occluders.offsets.assign(at[count].occluder_strips + 1, 0);
#pragma omp parallel for num_threads(threads) schedule(dynamic, 256)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(count); ++r)
    builder.run(extend(src, ribbons[r].first, ribbons[r].second, style.extend_ends), &out, at[r]);
}

}  // namespace pcl_ribbons
