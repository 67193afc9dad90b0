// Silhouettes as contour lines (§5.2 drawn as mesh line drawings draw them, DeCarlo et al.'s
// rtsc on a mesh's edges): the points between samples where n.v changes sign, interpolated along
// the links, chained into polylines; and the data's own edges where the surface went on out of
// sight. Both are thin lines facing the eye, one pen wide in pixels.
#include "contours.h"
#include "view_widths.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

namespace pcl_ribbons {
namespace strokes {

namespace {

/**
 * A link longer than this many times the smaller H_p of its ends spans a depth jump (the rim of
 * a scan over what lies behind, a flying pixel): it carries no contour and is no neighbour for
 * an edge's outward direction. The same bound ends a run of thinned strokes (runs.cpp).
 */
constexpr float jump_spacing = 3.f;

/**
 * Half the length of an outline piece at a point, in H_p: the pieces of neighbouring points
 * overlap into one line. Chosen as measured on the Kinect-like scans (docs/benchmarks.md).
 */
constexpr float edge_piece = 1.f;

/**
 * A point whose |n.v| is under this is seen edge on and draws a piece of outline (the paper's
 * rule, §5.2, with the threshold of a line rather than a fin's width); chosen as measured on the
 * Kinect-like scans, whose rims are rarely sampled so far round that n.v changes sign.
 */
constexpr float grazing = 0.25f;
/** Half the length of the piece at such a point, in H_p (as measured, as the above). */
constexpr float grazing_piece = 0.5f;

/**
 * An edge of the data is an outline where its outward tangent's |cosine| with the view is above
 * this: only where the tangent lies in the screen's plane does the data just end on a surface
 * that faces the eye (a cut, not an outline). Chosen as measured on the Kinect-like scans.
 */
constexpr float edge_tilt = 0.05f;

/** A point of a contour line: on the surface, with the H_p there. */
struct LinePoint
{
  Eigen::Vector3f x;
  float scale;
};

class ContourFinder
{
public:
  ContourFinder(const detail::StrokeLayout& layout,
                const RibbonGraph& g,
                const Camera& camera,
                const StrokeParams& style)
    : g_(g)
    , camera_(camera)
    , style_(style)
    , normal_(layout.node_normals.empty() ? g.normal : layout.node_normals)
  {
  }

  /** The contour polylines (n.v = 0) and the edges' outline pieces, in a fixed order. */
  void find(std::vector<std::vector<LinePoint>>& lines)
  {
    const std::size_t n = g_.size();
    f_.assign(n, 0.f);
    for (std::size_t p = 0; p < n; ++p)
      if (g_.valid[p])
        f_[p] = normal_[p].dot(camera_.viewDirection(g_.xyz[p]));
    // Two triangles a node, (p, Right, Down) and (p, Left, Up): on a grid of links they tile
    // each cell once, split along one diagonal.
    for (std::size_t p = 0; p < n; ++p) {
      if (!g_.valid[p])
        continue;
      const auto i = static_cast<index_t>(p);
      triangle(i, g_.right[p], g_.down[p]);
      triangle(i, g_.left[p], g_.up[p]);
    }
    chain(lines);
    edgeOutlines(lines);
  }

private:
  bool jump(index_t a, index_t b) const
  {
    return (g_.xyz[a] - g_.xyz[b]).norm() > jump_spacing * std::min(g_.scale[a], g_.scale[b]);
  }

  /** n.v at b, with b's (unoriented) normal turned to agree with a's. */
  float matched(index_t a, index_t b) const
  {
    return normal_[a].dot(normal_[b]) >= 0.f ? f_[b] : -f_[b];
  }

  bool crosses(index_t a, index_t b) const { return f_[a] * matched(a, b) < 0.f; }

  /** The contour point on edge (a, b), made once whichever triangle asks. */
  std::uint32_t vertexOn(index_t a, index_t b)
  {
    if (b < a)
      std::swap(a, b);
    const std::uint64_t key = (static_cast<std::uint64_t>(a) << 32) | b;
    const auto found = vertex_of_.find(key);
    if (found != vertex_of_.end())
      return found->second;
    const float fa = f_[a], fb = matched(a, b);
    const float t = std::clamp(fa / (fa - fb), 0.f, 1.f);
    vertices_.push_back(
      { g_.xyz[a] + t * (g_.xyz[b] - g_.xyz[a]), g_.scale[a] + t * (g_.scale[b] - g_.scale[a]) });
    const auto id = static_cast<std::uint32_t>(vertices_.size() - 1);
    vertex_of_.emplace(key, id);
    return id;
  }

  /** The segment of n.v = 0 across triangle (p, a, b), where it has one. */
  void triangle(index_t p, index_t a, index_t b)
  {
    if (a == p || b == p || a == b || !g_.valid[a] || !g_.valid[b])
      return;
    if (jump(p, a) || jump(p, b) || jump(a, b))
      return;
    const index_t edges[3][2] = { { p, a }, { a, b }, { b, p } };
    int ends[3];
    int count = 0;
    for (int e = 0; e < 3; ++e)
      if (crosses(edges[e][0], edges[e][1]))
        ends[count++] = e;
    // Two crossings: the zero runs across. One or three: the normals' signs, matched edge by
    // edge, disagree around the triangle (a fold), and nothing is drawn.
    if (count != 2)
      return;
    const std::uint32_t u = vertexOn(edges[ends[0]][0], edges[ends[0]][1]);
    const std::uint32_t w = vertexOn(edges[ends[1]][0], edges[ends[1]][1]);
    if (u != w)
      segments_.emplace_back(std::min(u, w), std::max(u, w));
  }

  /** The segments chained into polylines: open chains from their ends first, then loops. */
  void chain(std::vector<std::vector<LinePoint>>& lines)
  {
    std::sort(segments_.begin(), segments_.end());
    segments_.erase(std::unique(segments_.begin(), segments_.end()), segments_.end());
    const std::size_t nv = vertices_.size(), ns = segments_.size();
    std::vector<std::uint32_t> start(nv + 1, 0), at(2 * ns);
    for (const auto& [u, w] : segments_) {
      ++start[u + 1];
      ++start[w + 1];
    }
    for (std::size_t v = 0; v < nv; ++v)
      start[v + 1] += start[v];
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (std::size_t s = 0; s < ns; ++s) {
      at[fill[segments_[s].first]++] = static_cast<std::uint32_t>(s);
      at[fill[segments_[s].second]++] = static_cast<std::uint32_t>(s);
    }
    std::vector<std::uint8_t> used(ns, 0);
    const auto degree = [&](std::uint32_t v) { return start[v + 1] - start[v]; };
    const auto walk = [&](std::uint32_t v, std::uint32_t s) {
      std::vector<LinePoint> line{ vertices_[v] };
      while (!used[s]) {
        used[s] = 1;
        v = segments_[s].first == v ? segments_[s].second : segments_[s].first;
        line.push_back(vertices_[v]);
        if (degree(v) != 2)
          break;
        const std::uint32_t a = at[start[v]], b = at[start[v] + 1];
        s = a == s ? b : a;
      }
      lines.push_back(std::move(line));
    };
    for (int pass = 0; pass < 2; ++pass)
      for (std::uint32_t v = 0; v < nv; ++v) {
        if (pass == 0 && degree(v) == 2)
          continue; // first the chains that end somewhere
        for (std::uint32_t k = start[v]; k < start[v + 1]; ++k)
          if (!used[at[k]])
            walk(v, at[k]);
      }
  }

  /**
   * Outline pieces where the points themselves say the surface turns out of sight, which a
   * scan's rim, rarely sampled so far round that n.v changes sign, needs: a point seen edge on
   * (|n.v| under `grazing`) draws a piece along n x v; an edge of the data (a point that misses
   * links; one across a depth jump counts as missing) draws one across its outward direction
   * (the opposite of the mean direction to its links, in the tangent plane) unless that lies in
   * the screen's plane (`edge_tilt`). StrokeParams::boundary_tilt 1 turns them off.
   */
  void edgeOutlines(std::vector<std::vector<LinePoint>>& lines) const
  {
    if (!(style_.boundary_tilt < 1.f))
      return;
    for (std::size_t p = 0; p < g_.size(); ++p) {
      if (!g_.valid[p])
        continue;
      const auto i = static_cast<index_t>(p);
      const Eigen::Vector3f& n = normal_[p];
      const Eigen::Vector3f& x = g_.xyz[p];
      const Eigen::Vector3f view = camera_.viewDirection(x);
      Eigen::Vector3f along;
      float piece = edge_piece;
      if (std::abs(f_[p]) < grazing) {
        // Seen edge on: the paper's silhouette rule (§5.2), drawn as a line along the rim.
        along = n.cross(view).normalized();
        piece = grazing_piece;
      }
      else {
        const Eigen::Vector3f out = outwardFrom(g_, i, n, [&](index_t q) {
          return q != i && g_.valid[q] && !jump(i, q);
        });
        if (out.squaredNorm() == 0.f)
          continue;
        // An edge across the view: the surface went on out of sight, or behind what lies in
        // front. Only an edge whose outward tangent lies in the screen's plane (on a surface
        // that faces the eye) is where the data just ends.
        if (!(std::abs(out.dot(view)) > edge_tilt))
          continue;
        along = n.cross(out).normalized();
      }
      const float h = piece * g_.scale[p];
      lines.push_back({ { x - h * along, g_.scale[p] }, { x + h * along, g_.scale[p] } });
    }
  }

  const RibbonGraph& g_;
  const Camera& camera_;
  const StrokeParams& style_;
  const std::vector<Eigen::Vector3f>& normal_;
  std::vector<float> f_;
  std::vector<LinePoint> vertices_;
  std::unordered_map<std::uint64_t, std::uint32_t> vertex_of_;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> segments_;
};

} // namespace

void
appendContours(const detail::StrokeLayout& layout,
               const RibbonGraph& g,
               const Camera& camera,
               const StrokeParams& style,
               StripMesh& ink)
{
  std::vector<std::vector<LinePoint>> lines;
  ContourFinder(layout, g, camera, style).find(lines);
  const float px = style.pen > 0.f ? style.pen : style.contour_px;
  const bool sized = camera.width_px > 0 && camera.height_px > 0;
  const Projection project(camera, sized ? camera.width_px : 1, sized ? camera.height_px : 1);
  for (const std::vector<LinePoint>& line : lines) {
    const std::size_t m = line.size();
    if (m < 2)
      continue;
    for (std::size_t i = 0; i < m; ++i) {
      const Eigen::Vector3f& x = line[i].x;
      const Eigen::Vector3f view = camera.viewDirection(x);
      const Eigen::Vector3f d = line[std::min(i + 1, m - 1)].x - line[i == 0 ? 0 : i - 1].x;
      Eigen::Vector3f across = view.cross(d);
      const float len = across.norm();
      across = len > 0.f ? Eigen::Vector3f(across / len) : Eigen::Vector3f(view.unitOrthogonal());
      // The pen's width in the world at x; without a picture size, a quarter of H_p each side.
      const float depth = project(x).z();
      const float half =
        sized && depth > 0.f ? 0.5f * px / project.pixelsPerUnit(depth) : 0.25f * line[i].scale;
      ink.positions.push_back(x + half * across);
      ink.positions.push_back(x - half * across);
      ink.normals.push_back(-view);
      ink.normals.push_back(-view);
    }
    ink.offsets.push_back(static_cast<std::uint32_t>(ink.positions.size()));
  }
}

} // namespace strokes
} // namespace pcl_ribbons
