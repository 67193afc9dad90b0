// The stages: frames and links (after --remove-outliers), --lod's decimation, ribbon figures.
#include "app_common.h"
#include "app_internal.h"

#include <algorithm>
#include <array>
#include <cstring>
#include <numeric>
#include <cmath>
#include <limits>

#include <pcl/common/common.h>
#include <pcl/common/point_tests.h>
#include <pcl/conversions.h>

#include <pcl_ribbons/outliers.h>
#include <pcl_ribbons/ribbon_decimator.h>
#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_statistics.h>

namespace ribbons_app {

namespace {

pcl_ribbons::DirectionField
parseField(const std::string& name)
{
  if (name == "curvature")
    return pcl_ribbons::DirectionField::curvature;
  if (name == "input")
    return pcl_ribbons::DirectionField::input;
  return pcl_ribbons::DirectionField::paper;
}

} // namespace

/** Rows with a frame: of a node with one (a point's later rows count, with its frame). */
std::size_t
validRows(const pcl_ribbons::RibbonGraph& g)
{
  std::size_t valid = 0;
  for (const pcl_ribbons::index_t node : g.node)
    valid += node >= 0 && g.valid[node] ? 1 : 0;
  return valid;
}

pcl_ribbons::EstimationParams
estimationParams(const PipelineOptions& o, const Eigen::Vector3d& origin)
{
  pcl_ribbons::EstimationParams p;
  p.k = o.radius > 0.0 ? 0 : o.k;
  p.radius = o.radius > 0.0 ? o.radius : 0.0;
  p.wide_k = o.wide_k;
  p.threads = o.threads;
  p.links.seed = o.seed;
  p.links.mutual_links = o.mutual_links;
  p.use_input_normals = o.use_normals;
  p.field = parseField(o.field);
  p.reject_strays = !o.keep_strays;
  p.mend_depth_steps = !o.keep_depth_steps;
  if (o.viewpoint == "sensor")
    p.orientation = pcl_ribbons::Orientation::sensor_origin;
  else if (!o.viewpoint.empty()) {
    // Given in the input's coordinates: relative to the origin, as the points are.
    p.orientation = pcl_ribbons::Orientation::viewpoint;
    p.viewpoint = (parseViewpoint(o.viewpoint).cast<double>() - origin).cast<float>();
  }
  return p;
}

namespace {

template<typename PointT>
PipelineResult
estimateAndLink(const typename pcl::PointCloud<PointT>::Ptr& cloud,
                const pcl::PointCloud<pcl_ribbons::Direction>::ConstPtr& directions,
                const Eigen::Vector3d& origin,
                const PipelineOptions& o,
                Progress& progress,
                Timings& t)
{
  PipelineResult r;
  progress.stage("estimating frames and links");
  double t0 = now();
  pcl_ribbons::RibbonEstimation<PointT> est;
  est.setInputCloud(cloud);
  est.setParams(estimationParams(o, origin));
  if (directions)
    est.setInputDirections(directions);
  pcl_ribbons::reserveFrameCloud(r.frames, cloud->size(), o.threads);
  est.compute(r.frames);
  t.estimation = now() - t0;
  t.estimation_stages = est.getReport().timings.stages;
  r.threads_used = est.getReport().threads_used;
  progress.done();
  if (r.frames.size() != cloud->size() || !est.getGraph())
    throw Failure(internal, "the frame estimation failed (see the messages above).");
  r.valid = validRows(*est.getGraph());
  r.duplicates = est.getGraph()->duplicateRows();
  r.cautions = est.getReport();
  if (r.valid == 0) {
    Eigen::Vector4f lo, hi;
    pcl::getMinMax3D(*cloud, lo, hi);
    const double extent = (hi - lo).head<3>().cast<double>().maxCoeff();
    throw noFrameFailure(std::isfinite(extent) ? extent : 0.0, o.k, o.radius);
  }

  progress.stage("linking ribbons");
  t0 = now();
  r.full.graph = est.getGraph();
  pcl_ribbons::RibbonLinker linker;
  linker.setInputGraph(r.full.graph);
  linker.setSeed(o.seed);
  linker.setNumberOfThreads(o.threads);
  if (o.want_u && o.want_v) {
    auto u = std::make_shared<pcl_ribbons::RibbonSet>();
    auto v = std::make_shared<pcl_ribbons::RibbonSet>();
    linker.compute(*u, *v);
    r.full.u = std::move(u);
    r.full.v = std::move(v);
  }
  else if (o.want_u)
    r.full.u =
      std::make_shared<pcl_ribbons::RibbonSet>(linker.compute(pcl_ribbons::RibbonDirection::u));
  else
    r.full.v =
      std::make_shared<pcl_ribbons::RibbonSet>(linker.compute(pcl_ribbons::RibbonDirection::v));
  t.linking = now() - t0;
  progress.done();
  return r;
}

/** Appends graph b (and a set over it) to graph a: b's nodes and rows after a's. */
void
append(pcl_ribbons::RibbonGraph& a, const pcl_ribbons::RibbonGraph& b)
{
  const auto offset = static_cast<pcl_ribbons::index_t>(a.size());
  auto cat = [](auto& x, const auto& y) { x.insert(x.end(), y.begin(), y.end()); };
  cat(a.xyz, b.xyz);
  cat(a.normal, b.normal);
  cat(a.u, b.u);
  cat(a.v, b.v);
  cat(a.scale, b.scale);
  cat(a.curvature, b.curvature);
  cat(a.k1, b.k1);
  cat(a.k2, b.k2);
  cat(a.valid, b.valid);
  cat(a.oriented, b.oriented);
  std::vector<pcl_ribbons::index_t>* to[4] = { &a.left, &a.right, &a.up, &a.down };
  const std::vector<pcl_ribbons::index_t>* from[4] = { &b.left, &b.right, &b.up, &b.down };
  for (int l = 0; l < 4; ++l)
    for (const pcl_ribbons::index_t q : *from[l])
      to[l]->push_back(q + offset);
  const auto row_offset = static_cast<pcl_ribbons::index_t>(a.rows());
  for (const pcl_ribbons::index_t r : b.row)
    a.row.push_back(r + row_offset);
  for (const pcl_ribbons::index_t n : b.node)
    a.node.push_back(n < 0 ? n : n + offset);
}

/**
 * The cloud's points as PointT; x, y, z stored as double are converted to float here, less the
 * cloud's origin.
 */
template<typename PointT>
typename pcl::PointCloud<PointT>::Ptr
pointsOf(const LoadedCloud& cloud)
{
  auto pts = pcl::make_shared<pcl::PointCloud<PointT>>();
  pcl::fromPCLPointCloud2(cloud.fields, *pts);
  pts->sensor_origin_.template head<3>() = cloud.sensor_origin;
  pts->sensor_orientation_ = cloud.sensor_orientation; // the depth steps' axis
  if (cloud.double_xyz) {
    const pcl::PCLPointField* axis[3] = { field(cloud.fields, "x"),
                                          field(cloud.fields, "y"),
                                          field(cloud.fields, "z") };
    for (std::size_t i = 0; i < pts->size(); ++i)
      for (int a = 0; a < 3; ++a)
        (*pts)[i].data[a] = static_cast<float>(
          readAsDouble(cloud.fields, i * cloud.fields.point_step, *axis[a]) - cloud.origin[a]);
  }
  return pts;
}

/**
 * --remove-outliers: the points whose mean distance to their k nearest (themselves not counted)
 * exceeds the mean of those over the cloud by more than o.remove_outliers standard deviations,
 * PCL's StatisticalOutlierRemoval rule (pcl_ribbons::statisticalOutliers), made non-finite so
 * that they get no frame and the rows stay as they are; `removed` counts them.
 */
template<typename PointT>
typename pcl::PointCloud<PointT>::Ptr
withoutOutliers(typename pcl::PointCloud<PointT>::Ptr pts,
                const PipelineOptions& o,
                Progress& progress,
                std::size_t& removed)
{
  removed = 0;
  if (!(o.remove_outliers > 0.0))
    return pts;
  progress.stage("finding outliers");
  // Repeated points are one point, as they are to the estimation ("Repeated points"): the rule
  // runs on each position once, so copies neither fill the k nearest nor cost a search each.
  const std::size_t n = pts->size();
  std::vector<std::array<std::uint32_t, 3>> bits(n);
  for (std::size_t r = 0; r < n; ++r) {
    // + 0.f: -0 and +0 are one position, as they are to the estimation.
    const float xyz[3] = { (*pts)[r].x + 0.f, (*pts)[r].y + 0.f, (*pts)[r].z + 0.f };
    std::memcpy(bits[r].data(), xyz, 3 * sizeof(float));
  }
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  std::stable_sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
    return bits[a] < bits[b];
  });
  std::vector<std::uint32_t> first_rows;
  for (std::size_t i = 0; i < n; ++i)
    if (i == 0 || bits[order[i]] != bits[order[i - 1]])
      first_rows.push_back(order[i]);
  std::sort(first_rows.begin(), first_rows.end()); // in row order, as without copies
  std::vector<std::uint32_t> rank_of(n);
  for (std::size_t u = 0; u < first_rows.size(); ++u)
    rank_of[first_rows[u]] = static_cast<std::uint32_t>(u);
  std::vector<Eigen::Vector3f> xyz(first_rows.size());
  for (std::size_t u = 0; u < first_rows.size(); ++u)
    xyz[u] = (*pts)[first_rows[u]].getVector3fMap();
  const std::vector<std::uint8_t> unique_outlier =
    pcl_ribbons::statisticalOutliers(xyz, o.k, o.remove_outliers, o.threads);
  std::vector<std::uint8_t> outlier(n);
  for (std::size_t u = 0, i = 0; i < n; ++i) {
    if (i == 0 || bits[order[i]] != bits[order[i - 1]])
      u = rank_of[order[i]];
    outlier[order[i]] = unique_outlier[u];
  }
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t r = 0; r < pts->size(); ++r)
    if (outlier[r]) {
      PointT& p = (*pts)[r];
      p.x = p.y = p.z = nan;
      ++removed;
    }
  pts->is_dense = pts->is_dense && removed == 0;
  progress.done();
  progress.detail(std::to_string(removed) + " outliers taken out");
  return pts;
}

/**
 * A radius that would give more than max_radius_neighbours a point is refused before the search:
 * counted by brute force around 16 spread points, so the cost is 16 passes over the cloud.
 */
template<typename PointT>
void
checkRadius(const pcl::PointCloud<PointT>& pts, double radius)
{
  const std::size_t n = pts.size();
  const float r2 = static_cast<float>(radius * radius);
  std::size_t samples = 0, within = 0;
  for (std::size_t s = 0; s < 16 && n > 0; ++s) {
    const PointT& q = pts[(s * 2 + 1) * n / 32];
    if (!pcl::isXYZFinite(q))
      continue;
    ++samples;
    for (const auto& p : pts)
      within += (p.getVector3fMap() - q.getVector3fMap()).squaredNorm() <= r2;
  }
  const std::size_t mean = samples ? within / samples : 0;
  if (mean > max_radius_neighbours)
    throw tooManyRadiusNeighbours(radius, mean);
  checkMemory(n, 0, mean);
}

} // namespace

Failure
tooManyRadiusNeighbours(double radius, std::uint64_t mean)
{
  return Failure(bad_k,
                 "--radius " + number(radius) + " would give about " + std::to_string(mean) +
                   " neighbours a point; at most " + std::to_string(max_radius_neighbours) +
                   " make sense (try -k instead).");
}

PipelineResult
runPipeline(const LoadedCloud& cloud, const PipelineOptions& o, Progress& progress, Timings& t)
{
  pcl::PointCloud<pcl_ribbons::Direction>::Ptr directions;
  if (o.field == "input") {
    // The user's field: dir_x, dir_y and dir_z of every point.
    if (!hasField(cloud.fields, "dir_x") || !hasField(cloud.fields, "dir_y") ||
        !hasField(cloud.fields, "dir_z"))
      throw noDirectionField(cloud.path);
    directions = pcl::make_shared<pcl::PointCloud<pcl_ribbons::Direction>>();
    pcl::fromPCLPointCloud2(cloud.fields, *directions);
  }
  auto run = [&](auto pts) {
    using PointT = typename std::decay_t<decltype(*pts)>::PointType;
    // --remove-outliers first, its time the estimation's.
    std::size_t outliers = 0;
    const double t0 = now();
    pts = withoutOutliers<PointT>(pts, o, progress, outliers);
    const double filtering = now() - t0;
    if (o.radius > 0.0)
      checkRadius(*pts, o.radius);
    else
      checkMemory(pts->size(), 0, static_cast<std::size_t>(std::max(o.k, o.wide_k)));
    PipelineResult r = estimateAndLink<PointT>(pts, directions, cloud.origin, o, progress, t);
    t.estimation += filtering;
    r.origin = cloud.origin;
    r.outliers = outliers;
    return r;
  };
  if (cloud.has_normals && o.use_normals)
    return run(pointsOf<pcl::PointNormal>(cloud));
  return run(pointsOf<pcl::PointXYZ>(cloud));
}

Ribbons
decimate(const Ribbons& full,
         int levels,
         pcl_ribbons::thread_count threads,
         Progress& progress,
         Timings& t)
{
  progress.stage("reverse subdivision, " + std::to_string(levels) + " level(s)");
  const double t0 = now();
  auto graph = std::make_shared<pcl_ribbons::RibbonGraph>();
  Ribbons r;
  auto add = [&](const std::shared_ptr<const pcl_ribbons::RibbonSet>& set) {
    pcl_ribbons::RibbonDecimator dec;
    dec.setInput(full.graph, set);
    dec.setLevels(levels);
    dec.setNumberOfThreads(threads);
    pcl_ribbons::DecimationLevel level = dec.computeCoarsest();
    const auto offset = static_cast<pcl_ribbons::index_t>(graph->size());
    if (graph->empty())
      *graph = std::move(level.graph); // the first (or only) set: no copy
    else
      append(*graph, level.graph);
    auto out = std::make_shared<pcl_ribbons::RibbonSet>(std::move(level.ribbons));
    for (auto& p : out->points)
      p += offset;
    return out;
  };
  std::shared_ptr<pcl_ribbons::RibbonSet> u, v;
  if (full.u)
    u = add(full.u);
  if (full.v)
    v = add(full.v);
  if (u)
    u->indexPoints(graph->size());
  if (v)
    v->indexPoints(graph->size());
  r.graph = std::move(graph);
  r.sets_share_nodes = false;
  r.u = std::move(u);
  r.v = std::move(v);
  t.decimation = now() - t0;
  progress.done();
  return r;
}

std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>>
Ribbons::sets() const
{
  std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>> s;
  if (u)
    s.push_back(u);
  if (v)
    s.push_back(v);
  return s;
}

std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>>
Ribbons::drawn(pcl_ribbons::StrokeStyle style, bool hatch_v) const
{
  if (style != pcl_ribbons::StrokeStyle::hatching)
    return sets();
  if ((hatch_v && v) || !u)
    return { v };
  return { u };
}

RibbonFigures
figures(const Ribbons& r, pcl_ribbons::thread_count threads)
{
  RibbonFigures f;
  f.has_u = r.u != nullptr;
  f.has_v = r.v != nullptr;
  if (f.has_u)
    f.u = pcl_ribbons::computeRibbonStatistics(*r.u, *r.graph, threads);
  if (f.has_v)
    f.v = pcl_ribbons::computeRibbonStatistics(*r.v, *r.graph, threads);
  // After --lod the u- and v-ribbons lie on different clouds: they cross at no common point.
  f.crossing = f.has_u && f.has_v && r.sets_share_nodes;
  if (f.crossing)
    f.uv_abs_cos = pcl_ribbons::meanUVAbsCos(*r.u, *r.v, *r.graph, threads);
  return f;
}

} // namespace ribbons_app
