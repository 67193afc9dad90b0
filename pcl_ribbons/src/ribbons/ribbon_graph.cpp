// The one value between the stages: RibbonGraph and RibbonSet, and their conversions to and from
// the RibbonFrame cloud.
#include <pcl_ribbons/ribbon_frame.h>
#include <pcl_ribbons/ribbon_graph.h>

#include <algorithm>
#include <limits>
#include <numeric>
#include <string>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/errors.h>

#include "estimation/stages.h"

namespace pcl_ribbons {

using detail::assignLarge;
using detail::reserveLarge;
using detail::resizeLarge;

void
RibbonSet::reset(RibbonDirection dir, std::size_t nodes)
{
  direction = dir;
  points.clear();
  reserveLarge(points, nodes);
  offsets.assign(1, 0);
  assignLarge(ribbon_of, nodes, -1);
  assignLarge(position_of, nodes, -1);
}

void
RibbonSet::append(const index_t* first, std::size_t length)
{
  // Checked before anything is written: a node outside the maps would write past them.
  for (std::size_t i = 0; i < length; ++i)
    if (first[i] < 0 || static_cast<std::size_t>(first[i]) >= ribbon_of.size() ||
        static_cast<std::size_t>(first[i]) >= position_of.size())
      detail::throwInvalidInput(
        "a ribbon appended to the set names node " + std::to_string(first[i]) + ", outside its " +
        std::to_string(ribbon_of.size()) + " nodes (RibbonSet::reset sizes it for a graph).");
  const auto id = static_cast<index_t>(size());
  for (std::size_t i = 0; i < length; ++i) {
    ribbon_of[first[i]] = id;
    position_of[first[i]] = static_cast<index_t>(i);
  }
  points.insert(points.end(), first, first + length);
  offsets.push_back(points.size());
}

void
RibbonSet::indexPoints(std::size_t nodes)
{
  assignLarge(ribbon_of, nodes, -1);
  assignLarge(position_of, nodes, -1);
  for (std::size_t r = 0; r < size(); ++r)
    for (std::size_t i = offsets[r]; i < offsets[r + 1]; ++i) {
      ribbon_of[points[i]] = static_cast<index_t>(r);
      position_of[points[i]] = static_cast<index_t>(i - offsets[r]);
    }
}

void
RibbonGraph::resize(std::size_t nodes, std::size_t rows)
{
  resizeLarge(xyz, nodes);
  resizeLarge(normal, nodes);
  resizeLarge(u, nodes);
  resizeLarge(v, nodes);
  resizeLarge(scale, nodes);
  resizeLarge(curvature, nodes);
  resizeLarge(k1, nodes);
  resizeLarge(k2, nodes);
  resizeLarge(left, nodes);
  resizeLarge(right, nodes);
  resizeLarge(up, nodes);
  resizeLarge(down, nodes);
  resizeLarge(valid, nodes);
  resizeLarge(oriented, nodes);
  resizeLarge(row, nodes);
  resizeLarge(node, rows);
}

void
RibbonGraph::resizeIdentity(std::size_t nodes)
{
  resize(nodes, nodes);
  std::iota(row.begin(), row.end(), 0);
  std::iota(node.begin(), node.end(), 0);
}

namespace {

/**
 * Whether any of `values` lies outside [0, n): one pass without early exits (vectorised: an
 * element's compare and an OR), so that the checks cost little against a stroke layout; the
 * caller looks for the first bad one only where there is one.
 */
bool
outOfRange(const std::vector<index_t>& values, std::size_t n)
{
  // As unsigned, a negative value is 2^31 or more: out of range too, whatever n.
  const auto limit = static_cast<std::uint32_t>(
    std::min<std::size_t>(n, std::size_t{ 1 } << (8 * sizeof(index_t) - 1)));
  std::uint32_t bad = 0;
  for (const index_t v : values)
    bad |= static_cast<std::uint32_t>(static_cast<std::uint32_t>(v) >= limit);
  return bad != 0;
}

} // namespace

std::size_t
RibbonGraph::duplicateRows() const
{
  std::size_t count = 0;
  for (std::size_t r = 0; r < node.size(); ++r)
    count += node[r] >= 0 && static_cast<std::size_t>(row[node[r]]) != r ? 1 : 0;
  return count;
}

void
RibbonGraph::check() const
{
  const std::size_t n = size();
  const std::size_t sizes[] = { normal.size(),    u.size(),  v.size(),    scale.size(),
                                curvature.size(), k1.size(), k2.size(),   left.size(),
                                right.size(),     up.size(), down.size(), valid.size(),
                                oriented.size(),  row.size() };
  for (const std::size_t s : sizes)
    if (s != n)
      detail::throwInvalidInput("the ribbon graph's arrays differ in size (" + std::to_string(s) +
                                " against " + std::to_string(n) + " positions).");
  checkLinks();
  // Every node's row maps back to it: passes without early exits (outOfRange), the first bad node
  // looked for only where there is one.
  const auto rowOk = [&](std::size_t i) {
    return static_cast<std::size_t>(static_cast<std::uint32_t>(row[i])) < node.size() &&
           node[static_cast<std::uint32_t>(row[i])] == index_t(i);
  };
  if (!outOfRange(row, node.size())) {
    std::uint32_t differ = 0;
    for (std::size_t i = 0; i < n; ++i)
      differ |= static_cast<std::uint32_t>(node[row[i]] != index_t(i));
    if (!differ)
      return;
  }
  for (std::size_t i = 0; i < n; ++i)
    if (!rowOk(i))
      detail::throwInvalidInput("node " + std::to_string(i) +
                                " of the ribbon graph has no row that maps back to it.");
}

void
RibbonGraph::checkLinks() const
{
  const std::size_t n = size();
  for (const std::size_t s : { left.size(), right.size(), up.size(), down.size(), valid.size() })
    if (s != n)
      detail::throwInvalidInput("the ribbon graph's arrays differ in size (" + std::to_string(s) +
                                " against " + std::to_string(n) + " positions).");
  const auto inRange = [n](index_t l) {
    return static_cast<std::size_t>(static_cast<std::uint32_t>(l)) < n;
  };
  if (!outOfRange(left, n) && !outOfRange(right, n) && !outOfRange(up, n) && !outOfRange(down, n))
    return;
  for (std::size_t i = 0; i < n; ++i)
    for (const index_t l : { left[i], right[i], up[i], down[i] })
      if (!inRange(l))
        detail::throwInvalidInput("node " + std::to_string(i) + " of the ribbon graph links to " +
                                  std::to_string(l) + ", outside its " + std::to_string(n) +
                                  " nodes.");
}

void
RibbonGraph::checkSet(const RibbonSet& set) const
{
  if (set.ribbon_of.size() != size() || set.position_of.size() != size())
    detail::throwInvalidInput("the ribbon set was grown on a graph of " +
                              std::to_string(set.ribbon_of.size()) + " nodes, not on this one of " +
                              std::to_string(size()) + ".");
  if (set.offsets.empty() || set.offsets.back() != set.points.size())
    detail::throwInvalidInput("the ribbon set's offsets do not end at its " +
                              std::to_string(set.points.size()) + " points.");
  if (!outOfRange(set.points, size()))
    return;
  for (const index_t p : set.points)
    if (p < 0 || static_cast<std::size_t>(p) >= size())
      detail::throwInvalidInput("the ribbon set names node " + std::to_string(p) +
                                ", outside the graph of " + std::to_string(size()) + ".");
}

void
RibbonGraph::checkSets(const std::vector<std::shared_ptr<const RibbonSet>>& sets) const
{
  check();
  for (const auto& set : sets) {
    if (!set)
      detail::throwInvalidInput("a ribbon set pointer is empty.");
    checkSet(*set);
  }
}

RibbonGraph
makeRibbonGraph(const std::vector<Eigen::Vector3f>& xyz, const pcl::PointCloud<RibbonFrame>& frames)
{
  if (xyz.size() != frames.size())
    detail::throwInvalidInput("the cloud has " + std::to_string(xyz.size()) +
                              " points but the frames have " + std::to_string(frames.size()) +
                              " rows.");
  const std::size_t rows = frames.size();
  for (std::size_t i = 0; i < rows; ++i)
    for (const index_t l : { frames[i].left, frames[i].right, frames[i].up, frames[i].down })
      if (l < 0 || static_cast<std::size_t>(l) >= rows)
        detail::throwInvalidInput("frame row " + std::to_string(i) + " links to point " +
                                  std::to_string(l) + ", outside the cloud of " +
                                  std::to_string(rows) + ".");
  // The finite rows in the spatial order RibbonEstimation runs in: the same frames give the same
  // graph, and so the same ribbons, as the estimation's own.
  detail::PointRows points;
  points.xyz = xyz;
  points.finite.resize(rows);
  for (std::size_t i = 0; i < rows; ++i)
    points.finite[i] = detail::usablePoint(xyz[i].x(), xyz[i].y(), xyz[i].z()) ? 1 : 0;
  std::vector<detail::DuplicateRow> duplicates;
  const std::vector<index_t> order = detail::spatialOrder(points, &duplicates);
  const std::size_t n = order.size();
  RibbonGraph g;
  g.resize(n, rows);
  std::fill(g.node.begin(), g.node.end(), -1);
  for (std::size_t i = 0; i < n; ++i)
    g.node[order[i]] = static_cast<index_t>(i);
  for (const auto& [row, first] : duplicates) // as the estimation: one node a point
    g.node[row] = g.node[first];
  for (std::size_t i = 0; i < n; ++i) {
    const index_t r = order[i];
    const RibbonFrame& f = frames[r];
    const auto self = static_cast<index_t>(i);
    const bool valid = f.valid != 0;
    auto map = [&](index_t q) { return valid && g.node[q] >= 0 ? g.node[q] : self; };
    g.xyz[i] = xyz[r];
    g.normal[i] = f.getNormalVector3fMap();
    g.u[i] = f.getUVector3fMap();
    g.v[i] = f.getVVector3fMap();
    g.scale[i] = f.scale;
    g.curvature[i] = f.curvature;
    g.k1[i] = f.k1;
    g.k2[i] = f.k2;
    g.left[i] = map(f.left);
    g.right[i] = map(f.right);
    g.up[i] = map(f.up);
    g.down[i] = map(f.down);
    g.valid[i] = valid ? 1 : 0;
    g.oriented[i] = f.oriented;
    g.row[i] = r;
  }
  return g;
}

namespace detail {

RibbonGraph
assembleGraph(PointRows&& points,
              LocalFrames&& frames,
              Links&& links,
              std::vector<index_t>&& order,
              std::size_t rows,
              thread_count threads,
              const std::vector<DuplicateRow>& duplicates)
{
  const int nt = resolveThreadCount(threads);
  RibbonGraph g;
  g.xyz = std::move(points.xyz);
  g.normal = std::move(frames.alpha3);
  g.u = std::move(frames.alpha1);
  g.v = std::move(frames.alpha2);
  g.scale = std::move(frames.scale);
  g.curvature = std::move(frames.curvature);
  g.k1 = std::move(frames.k1);
  g.k2 = std::move(frames.k2);
  g.valid = std::move(frames.valid);
  g.oriented = std::move(frames.oriented);
  g.left = std::move(links.left);
  g.right = std::move(links.right);
  g.up = std::move(links.up);
  g.down = std::move(links.down);
  g.row = std::move(order);
  assignLarge(g.node, rows, -1);
  const auto n = static_cast<std::ptrdiff_t>(g.row.size());
#pragma omp parallel for num_threads(nt) schedule(static)
  for (std::ptrdiff_t i = 0; i < n; ++i)
    g.node[g.row[i]] = static_cast<index_t>(i);
  for (const auto& [row, first] : duplicates) // the later rows of a point share its node
    g.node[row] = g.node[first];
  return g;
}

void
writeFrameRows(const RibbonGraph& g, RibbonFrame* out, thread_count threads)
{
  const int nt = resolveThreadCount(threads);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const auto rows = static_cast<std::ptrdiff_t>(g.rows());
#pragma omp parallel for num_threads(nt) schedule(static)
  for (std::ptrdiff_t r = 0; r < rows; ++r) {
    RibbonFrame& o = out[r];
    o.getNormalVector3fMap().setConstant(nan);
    o.data_n[3] = 0.f;
    o.getUVector3fMap().setConstant(nan);
    o.getVVector3fMap().setConstant(nan);
    o.scale = o.curvature = o.k1 = o.k2 = nan;
    o.left = o.right = o.up = o.down = static_cast<index_t>(r);
    o.valid = o.oriented = 0;
  }
  const auto n = static_cast<std::ptrdiff_t>(g.size());
#pragma omp parallel for num_threads(nt) schedule(static)
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    if (!g.valid[i])
      continue;
    RibbonFrame& o = out[g.row[i]];
    o.getNormalVector3fMap() = g.normal[i];
    o.getUVector3fMap() = g.u[i];
    o.getVVector3fMap() = g.v[i];
    o.scale = g.scale[i];
    o.curvature = g.curvature[i];
    o.k1 = g.k1[i];
    o.k2 = g.k2[i];
    o.left = g.row[g.left[i]];
    o.right = g.row[g.right[i]];
    o.up = g.row[g.up[i]];
    o.down = g.row[g.down[i]];
    o.valid = 1;
    o.oriented = g.oriented[i];
  }
  // A point's later rows (RibbonGraph: one node a point) take the frame of its first row.
#pragma omp parallel for num_threads(nt) schedule(static)
  for (std::ptrdiff_t r = 0; r < rows; ++r) {
    const index_t i = g.node[r];
    if (i < 0 || g.row[i] == r || !g.valid[i]) // without a frame: as any row without one
      continue;
    const RibbonFrame& first = out[g.row[i]];
    RibbonFrame& o = out[r];
    o.getNormalVector3fMap() = first.getNormalVector3fMap();
    o.data_n[3] = first.data_n[3];
    o.getUVector3fMap() = first.getUVector3fMap();
    o.getVVector3fMap() = first.getVVector3fMap();
    o.scale = first.scale;
    o.curvature = first.curvature;
    o.k1 = first.k1;
    o.k2 = first.k2;
    o.left = first.left;
    o.right = first.right;
    o.up = first.up;
    o.down = first.down;
    o.valid = first.valid;
    o.oriented = first.oriented;
  }
}

} // namespace detail

void
reserveFrameCloud(pcl::PointCloud<RibbonFrame>& cloud, std::size_t rows, thread_count threads)
{
  if (cloud.points.capacity() >= rows)
    return;
  reserveLarge(cloud.points, rows);
  detail::touchPages(cloud.points.data() + cloud.points.size(),
                     (cloud.points.capacity() - cloud.points.size()) * sizeof(RibbonFrame),
                     resolveThreadCount(threads));
}

pcl::PointCloud<RibbonFrame>
toFrameCloud(const RibbonGraph& graph, thread_count threads)
{
  pcl::PointCloud<RibbonFrame> cloud;
  reserveFrameCloud(cloud, graph.rows(), threads);
  cloud.resize(graph.rows());
  detail::writeFrameRows(graph, cloud.data(), threads);
  std::size_t valid = 0;
  for (std::size_t i = 0; i < graph.size(); ++i)
    valid += graph.valid[i];
  cloud.is_dense = valid == cloud.size();
  return cloud;
}

} // namespace pcl_ribbons
