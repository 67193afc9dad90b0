#include "app_common.h"
#include "input_check.h"
#include "output_files.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>

#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <pcl/common/point_tests.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>

#include <pcl_ribbons/detail/estimation_stages.h>
#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_decimator.h>
#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_statistics.h>

namespace ribbons_app {

namespace {

double
now()
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::string
lowerExtension(const std::string& path)
{
  const auto slash = path.find_last_of('/');
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash))
    return "";
  std::string ext = path.substr(dot);
  std::transform(
    ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

/** The field called `name`, or null. */
const pcl::PCLPointField*
field(const pcl::PCLPointCloud2& c, const char* name)
{
  for (const auto& f : c.fields)
    if (f.name == name)
      return &f;
  return nullptr;
}

bool
hasField(const pcl::PCLPointCloud2& c, const char* name)
{
  return field(c, name) != nullptr;
}

/** Field f of the point whose data start at byte `point`, as a double (exact for every type). */
double
readAsDouble(const pcl::PCLPointCloud2& c, std::size_t point, const pcl::PCLPointField& f)
{
  const std::uint8_t* b = c.data.data() + point + f.offset;
  auto get = [b](auto v) {
    std::memcpy(&v, b, sizeof(v));
    return static_cast<double>(v);
  };
  switch (f.datatype) {
    case pcl::PCLPointField::FLOAT64:
      return get(double{});
    case pcl::PCLPointField::INT8:
      return get(std::int8_t{});
    case pcl::PCLPointField::UINT8:
      return get(std::uint8_t{});
    case pcl::PCLPointField::INT16:
      return get(std::int16_t{});
    case pcl::PCLPointField::UINT16:
      return get(std::uint16_t{});
    case pcl::PCLPointField::INT32:
      return get(std::int32_t{});
    case pcl::PCLPointField::UINT32:
      return get(std::uint32_t{});
    default:
      return get(float{});
  }
}

/** As readAsDouble, as a float (the same as the stored value cast to float directly). */
float
readAsFloat(const pcl::PCLPointCloud2& c, std::size_t point, const pcl::PCLPointField& f)
{
  return static_cast<float>(readAsDouble(c, point, f));
}

pcl_ribbons::DirectionField
parseField(const std::string& name)
{
  if (name == "curvature")
    return pcl_ribbons::DirectionField::curvature;
  if (name == "input")
    return pcl_ribbons::DirectionField::input;
  return pcl_ribbons::DirectionField::paper;
}

/** Rows with a frame: of a node with one (a point's later rows count, with its frame). */
std::size_t
validRows(const pcl_ribbons::RibbonGraph& g)
{
  std::size_t valid = 0;
  for (const pcl_ribbons::index_t node : g.node)
    valid += node >= 0 && g.valid[node] ? 1 : 0;
  return valid;
}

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
  if (o.radius > 0.0)
    est.setRadiusSearch(o.radius);
  else
    est.setKSearch(o.k);
  est.setWideK(o.wide_k);
  est.setNumberOfThreads(o.threads);
  est.setSeed(o.seed);
  est.setUseInputNormals(o.use_normals);
  est.setMutualLinks(o.mutual_links);
  est.setDirectionField(parseField(o.field));
  est.setStrayRejection(!o.keep_strays);
  est.setDepthStepMending(!o.keep_depth_steps);
  if (directions)
    est.setInputDirections(directions);
  if (o.viewpoint == "sensor")
    est.useSensorOriginAsViewPoint();
  else if (!o.viewpoint.empty()) {
    // Given in the input's coordinates: relative to the origin, as the points are.
    const Eigen::Vector3f vp = (parseViewpoint(o.viewpoint).cast<double>() - origin).cast<float>();
    est.setViewPoint(vp.x(), vp.y(), vp.z());
  }
  pcl_ribbons::reserveFrameCloud(r.frames, cloud->size());
  est.compute(r.frames);
  t.estimation = now() - t0;
  r.threads_used = est.getNumberOfThreadsUsed();
  progress.done();
  if (r.frames.size() != cloud->size() || !est.getGraph())
    throw Failure(internal, "the frame estimation failed (see the messages above).");
  r.valid = validRows(*est.getGraph());
  r.duplicates = est.getGraph()->duplicateRows();
  InputCautions& c = r.cautions;
  c.linear = est.getLinearNeighbourhoods();
  c.framed = r.valid - std::min(r.valid, r.duplicates);
  c.searched = searchedNeighbours(o);
  c.float_step = est.getFloatStepOverSpacing();
  c.normals_opposite = est.getInputNormalsOppositeShare();
  c.normal_signs_dropped = est.getInputNormalSignsDropped();
  c.strays = est.getStrayPoints();
  c.two_layers = est.getTwoLayerShare();
  c.two_layer_separation = est.getTwoLayerSeparation();
  c.depth_step_share = est.getDepthStepShare();
  c.depth_step = est.getDepthStep();
  c.depth_step_roughness = est.getDepthStepRoughness();
  c.depth_step_mended = est.getDepthStepMended();
  if (r.valid == 0)
    throw Failure(no_finite_point,
                  "no point has a frame: the cloud is degenerate (all points identical or on one "
                  "line) or too sparse for k = " +
                    std::to_string(o.k) + ".");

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

} // namespace

int
runTool(const char* tool, const std::function<int()>& body)
{
  installSignalCleanup(); // a run stopped by Ctrl-C leaves no temporary beside its outputs
  try {
    return body();
  } catch (const Failure& f) {
    std::fprintf(stderr, "%s: %s\n", tool, f.what());
    return f.code;
  } catch (const pcl_ribbons::RibbonFileError& e) {
    std::fprintf(stderr, "%s: %s\n", tool, e.what());
    return unwritable_output;
  } catch (const pcl_ribbons::RenderError& e) {
    std::fprintf(stderr, "%s: %s\n", tool, e.what());
    return no_display;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "%s: not enough memory for %zu points.\n", tool, current_points);
    return out_of_memory;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: unexpected failure: %s\n", tool, e.what());
    return internal;
  }
}

Progress::Progress(bool quiet, bool verbose)
  : show_(!quiet && ::isatty(STDERR_FILENO))
  , verbose_(verbose && !quiet)
{
}

void
Progress::stage(const std::string& what)
{
  current_ = what;
  started_ = now();
  if (show_)
    std::fprintf(stderr, "  %s ...", what.c_str());
  else if (verbose_)
    std::fprintf(stderr, "%s\n", what.c_str());
  std::fflush(stderr);
}

void
Progress::done()
{
  if (show_)
    std::fprintf(stderr, " %.2f s\n", now() - started_);
}

void
Progress::detail(const std::string& what) const
{
  if (verbose_)
    std::fprintf(stderr, "  %s\n", what.c_str());
}

HeaderFacts
checkInput(const std::string& path)
{
  struct stat st;
  if (::stat(path.c_str(), &st) != 0)
    throw Failure(missing_input, "cannot read " + path + ": there is no such file.");
  if (S_ISDIR(st.st_mode))
    throw Failure(missing_input, "cannot read " + path + ": it is a directory, not a cloud file.");
  const std::string ext = lowerExtension(path);
  if (ext != ".pcd" && ext != ".ply")
    throw Failure(unknown_extension,
                  path + " has " + (ext.empty() ? "no extension" : "the extension " + ext) +
                    "; clouds are read from .pcd and .ply files.");
  if (::access(path.c_str(), R_OK) != 0)
    throw Failure(unreadable_input, "cannot read " + path + ": permission denied.");

  // PCL 1.13's readers crash or allocate without bound on some corrupt headers: ours checks every
  // header completely, and every size against the file's length, first.
  const HeaderFacts facts = checkCloudFile(path, ext);
  if (facts.points == 0)
    throw Failure(empty_cloud, path + " holds no points.");
  return facts;
}

LoadedCloud
loadCloud(const std::string& path)
{
  const HeaderFacts facts = checkInput(path);
  const std::string ext = lowerExtension(path);
  current_points = facts.points;
  checkMemory(facts.points, facts.points * facts.point_bytes, 0);
  LoadedCloud c;
  c.path = path;
  c.double_xyz = facts.double_xyz;
  int rc;
  if (ext == ".pcd") {
    pcl::PCDReader reader;
    Eigen::Vector4f origin;
    Eigen::Quaternionf orientation;
    int version, data_type;
    unsigned int data_idx;
    rc = reader.readHeader(path, c.fields, origin, orientation, version, data_type, data_idx);
    if (rc >= 0 && c.fields.fields.empty())
      rc = -1;
    if (rc >= 0)
      rc = reader.read(path, c.fields);
    c.sensor_origin = origin.head<3>();
    c.sensor_orientation = orientation;
  }
  else {
    pcl::PLYReader reader;
    rc = reader.read(path, c.fields);
  }
  if (rc < 0)
    throw Failure(unreadable_input,
                  "cannot read " + path + ": it is not a valid " + ext.substr(1) + " file.");
  if (!hasField(c.fields, "x") || !hasField(c.fields, "y") || !hasField(c.fields, "z"))
    throw Failure(unreadable_input,
                  path + " has no x, y and z fields: it holds no point positions.");
  if (c.fields.width * c.fields.height == 0 || c.fields.data.empty())
    throw Failure(empty_cloud, path + " holds no points.");
  c.has_normals = hasField(c.fields, "normal_x") && hasField(c.fields, "normal_y") &&
                  hasField(c.fields, "normal_z");
  // Finite points, read in place (no copy of the cloud): x, y, z as PCL converts them.
  const std::size_t n = static_cast<std::size_t>(c.fields.width) * c.fields.height;
  if (c.fields.data.size() < n * c.fields.point_step)
    throw Failure(unreadable_input,
                  path + " is truncated: it holds less data than its " + std::to_string(n) +
                    " points need.");
  const pcl::PCLPointField* axis[3] = { field(c.fields, "x"),
                                        field(c.fields, "y"),
                                        field(c.fields, "z") };
  for (std::size_t i = 0; i < n; ++i) {
    bool finite = true;
    for (const pcl::PCLPointField* f : axis) {
      const float v = readAsFloat(c.fields, i * c.fields.point_step, *f);
      finite = finite && std::isfinite(v);
      if (std::isfinite(v) && std::abs(v) > pcl_ribbons::detail::max_coordinate) {
        char b[200];
        std::snprintf(b,
                      sizeof b,
                      " has the coordinate %s = %g at point %zu: coordinates beyond 1e18 in "
                      "magnitude overflow the squared distances of the neighbour search.",
                      f->name.c_str(),
                      v,
                      i);
        throw Failure(unreadable_input, "cannot use " + path + ": it" + b);
      }
    }
    c.finite += finite;
  }
  if (c.finite == 0)
    throw Failure(no_finite_point,
                  path + " holds " + std::to_string(n) +
                    " points but none with finite coordinates.");
  if (c.double_xyz)
    for (std::size_t i = 0; i < n; ++i) {
      Eigen::Vector3d p;
      for (int a = 0; a < 3; ++a)
        p[a] = readAsDouble(c.fields, i * c.fields.point_step, *axis[a]);
      if (p.allFinite()) {
        c.origin = pcl_ribbons::doubleCoordinatesOrigin(p);
        c.sensor_origin = (c.sensor_origin.cast<double>() - c.origin).cast<float>();
        break;
      }
    }
  return c;
}

std::vector<std::uint8_t>
inputColours(const LoadedCloud& c)
{
  std::vector<std::uint8_t> rgb;
  if (!hasField(c.fields, "rgb") && !hasField(c.fields, "rgba"))
    return rgb;
  pcl::PointCloud<pcl::PointXYZRGB> coloured;
  pcl::fromPCLPointCloud2(c.fields, coloured);
  rgb.resize(3 * coloured.size());
  for (std::size_t i = 0; i < coloured.size(); ++i) {
    rgb[3 * i] = coloured[i].r;
    rgb[3 * i + 1] = coloured[i].g;
    rgb[3 * i + 2] = coloured[i].b;
  }
  return rgb;
}

namespace {

/** "X,Y,Z" into v; false for anything else or a non-finite number. */
bool
readTriple(const std::string& text, Eigen::Vector3f& v)
{
  char comma1 = 0, comma2 = 0, rest = 0;
  return std::sscanf(
           text.c_str(), "%f %c %f %c %f %c", &v.x(), &comma1, &v.y(), &comma2, &v.z(), &rest) ==
           5 &&
         comma1 == ',' && comma2 == ',' && v.allFinite();
}

} // namespace

Eigen::Vector3f
parseTriple(const std::string& text, const std::string& option)
{
  Eigen::Vector3f v;
  if (!readTriple(text, v) || v.norm() == 0.f)
    throw Failure(
      usage, option + " must be three numbers X,Y,Z, not all 0 (such as 0,1,0); got " + text + ".");
  return v;
}

Eigen::Vector3f
parseViewpoint(const std::string& text)
{
  Eigen::Vector3f v;
  if (!readTriple(text, v))
    throw Failure(usage,
                  "--viewpoint must be sensor or three numbers X,Y,Z (such as 0,0,0); got " + text +
                    ".");
  return v;
}

namespace {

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
 * PCL's StatisticalOutlierRemoval rule, found with the library's own exact search (the grid: a
 * fraction of the time PCL's FLANN search takes), made non-finite so that they get no frame and
 * the rows stay as they are; `removed` counts them.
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
  pcl_ribbons::detail::PointRows all;
  all.xyz.resize(pts->size());
  all.finite.resize(pts->size());
  for (std::size_t r = 0; r < pts->size(); ++r) {
    const PointT& p = (*pts)[r];
    all.finite[r] = pcl_ribbons::detail::usablePoint(p.x, p.y, p.z) ? 1 : 0;
    all.xyz[r] = p.getVector3fMap();
  }
  const std::vector<pcl_ribbons::index_t> order = pcl_ribbons::detail::spatialOrder(all);
  pcl_ribbons::detail::PointRows rows;
  rows.xyz.resize(order.size());
  rows.finite.assign(order.size(), 1);
  for (std::size_t i = 0; i < order.size(); ++i)
    rows.xyz[i] = all.xyz[order[i]];
  const pcl_ribbons::detail::NeighbourTable table =
    pcl_ribbons::detail::searchNeighbours(rows, { o.k, 0.0 }, o.threads);
  std::vector<double> mean(order.size(), 0.0);
  double sum = 0.0, sum2 = 0.0;
  std::size_t counted = 0;
  for (std::size_t i = 0; i < order.size(); ++i) {
    const std::size_t c = table.count(i);
    if (c == 0)
      continue;
    double d = 0.0;
    for (std::size_t j = table.offsets[i]; j < table.offsets[i + 1]; ++j)
      d += std::sqrt(static_cast<double>(table.sqr_distances[j]));
    mean[i] = d / static_cast<double>(c);
    sum += mean[i];
    sum2 += mean[i] * mean[i];
    ++counted;
  }
  if (counted < 2) {
    progress.done();
    return pts;
  }
  const double mu = sum / static_cast<double>(counted);
  const double sigma = std::sqrt(std::max(
    0.0, (sum2 - sum * sum / static_cast<double>(counted)) / static_cast<double>(counted - 1)));
  const double limit = mu + o.remove_outliers * sigma;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < order.size(); ++i)
    if (mean[i] > limit) {
      PointT& p = (*pts)[order[i]];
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
  constexpr std::size_t max_radius_neighbours = 10000;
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
    throw Failure(bad_k,
                  "--radius " + std::to_string(radius) + " would give about " +
                    std::to_string(mean) + " neighbours a point; at most " +
                    std::to_string(max_radius_neighbours) + " make sense (try -k instead).");
  checkMemory(n, 0, mean);
}

} // namespace

PipelineResult
runPipeline(const LoadedCloud& cloud, const PipelineOptions& o, Progress& progress, Timings& t)
{
  pcl::PointCloud<pcl_ribbons::Direction>::Ptr directions;
  if (o.field == "input") {
    // The user's field: dir_x, dir_y and dir_z of every point.
    if (!hasField(cloud.fields, "dir_x") || !hasField(cloud.fields, "dir_y") ||
        !hasField(cloud.fields, "dir_z"))
      throw Failure(usage,
                    "--field input follows the direction fields dir_x, dir_y and dir_z of the "
                    "input, and " +
                      cloud.path + " has none of them (or not all three).");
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

/**
 * A ribbons PLY (`-o` of an earlier run) as the pipeline's result: its graph and the sets that
 * --ribbons asks for. Throws Failure.
 */
void
refuseOutliersWithRibbonsInput(const PipelineOptions& po)
{
  if (po.remove_outliers > 0.0)
    throw Failure(usage,
                  "--remove-outliers filters a cloud before its frames are made; --ribbons-input "
                  "reads ribbons made already (filter the cloud they were made from).");
}

void
requireRibbonsPly(const std::string& path)
{
  if (lowerExtension(path) != ".ply")
    throw Failure(unknown_extension,
                  "--ribbons-input reads a ribbons .ply (pcd_to_ribbons -o), not " + path + ".");
}

PipelineResult
loadRibbons(const std::string& path, const PipelineOptions& po)
{
  requireRibbonsPly(path);
  checkInput(path);
  pcl_ribbons::RibbonFileContents c;
  try {
    c = pcl_ribbons::loadRibbonsPLY(path);
  } catch (const pcl_ribbons::RibbonFileError& e) {
    throw Failure(unreadable_input, e.what());
  }
  PipelineResult r;
  r.valid = validRows(c.graph);
  r.duplicates = c.graph.duplicateRows();
  r.cautions.framed = r.valid - std::min(r.valid, r.duplicates);
  r.cautions.float_step = pcl_ribbons::floatStepOverSpacing(c.graph);
  if (r.valid == 0)
    throw Failure(no_finite_point, path + " holds no point with a frame.");
  r.full.graph = std::make_shared<const pcl_ribbons::RibbonGraph>(std::move(c.graph));
  for (auto& set : c.sets) {
    auto kept = std::make_shared<const pcl_ribbons::RibbonSet>(std::move(set));
    if (kept->direction == pcl_ribbons::RibbonDirection::u && po.want_u)
      r.full.u = std::move(kept);
    else if (kept->direction == pcl_ribbons::RibbonDirection::v && po.want_v)
      r.full.v = std::move(kept);
  }
  if (!r.full.u && !r.full.v)
    throw Failure(usage,
                  path + " holds none of the ribbons --ribbons asks for (" +
                    std::string(po.want_u && po.want_v ? "both"
                                : po.want_u            ? "u"
                                                       : "v") +
                    ").");
  // A file written after --lod holds the u- and the v-cloud one after the other.
  bool shared = false;
  if (r.full.u && r.full.v)
    for (std::size_t p = 0; p < r.full.graph->size() && !shared; ++p)
      shared = r.full.u->ribbon_of[p] >= 0 && r.full.v->ribbon_of[p] >= 0;
  r.full.sets_share_nodes = shared || !(r.full.u && r.full.v);
  r.threads_used = pcl_ribbons::detail::resolveThreadCount(po.threads);
  r.origin = c.origin;
  return r;
}

std::size_t current_points = 0;

void
checkMemory(std::size_t points, std::size_t file_bytes, std::size_t neighbours)
{
  // Measured peak of pcd_to_ribbons -o out.ply: about 560 bytes a point at k = 12, of which 8 a
  // neighbour slot; with a margin.
  const long double need = static_cast<long double>(points) * (600.0L + 8.0L * neighbours) +
                           static_cast<long double>(file_bytes);
  long double available = 0;
  std::ifstream meminfo("/proc/meminfo");
  std::string key;
  long double kb = 0;
  std::string unit;
  while (meminfo >> key >> kb >> unit)
    if (key == "MemAvailable:")
      available = kb * 1024.0L;
  if (available == 0)
    available = static_cast<long double>(::sysconf(_SC_PHYS_PAGES)) * ::sysconf(_SC_PAGESIZE);
  struct rlimit lim;
  if (::getrlimit(RLIMIT_AS, &lim) == 0 && lim.rlim_cur != RLIM_INFINITY)
    available = std::min(available, static_cast<long double>(lim.rlim_cur) * 0.8L);
  if (available > 0 && need > available) {
    char b[320];
    std::snprintf(b,
                  sizeof b,
                  "not enough memory for %zu points: about %.1f GB needed, %.1f GB available "
                  "(pcd_to_ribbons --tile-size 0 makes ribbons in the memory there is).",
                  points,
                  static_cast<double>(need / 1e9L),
                  static_cast<double>(available / 1e9L));
    throw Failure(out_of_memory, b);
  }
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
figures(const Ribbons& r)
{
  RibbonFigures f;
  f.has_u = r.u != nullptr;
  f.has_v = r.v != nullptr;
  if (f.has_u)
    f.u = pcl_ribbons::computeRibbonStatistics(*r.u, *r.graph);
  if (f.has_v)
    f.v = pcl_ribbons::computeRibbonStatistics(*r.v, *r.graph);
  // After --lod the u- and v-ribbons lie on different clouds: they cross at no common point.
  f.crossing = f.has_u && f.has_v && r.sets_share_nodes;
  if (f.crossing)
    f.uv_abs_cos = pcl_ribbons::meanUVAbsCos(*r.u, *r.v, *r.graph);
  return f;
}

pcl_ribbons::StrokeStyle
parseStyle(const std::string& name)
{
  if (name == "shaded")
    return pcl_ribbons::StrokeStyle::shaded;
  if (name == "hatching")
    return pcl_ribbons::StrokeStyle::hatching;
  if (name == "cross")
    return pcl_ribbons::StrokeStyle::cross_hatching;
  if (name == "silhouette")
    return pcl_ribbons::StrokeStyle::silhouette;
  throw Failure(usage,
                "--style must be shaded, hatching, cross or silhouette; got \"" + name + "\".");
}

void
applyStyleDefaults(pcl_ribbons::StrokeParams& style,
                   bool wmax_given,
                   bool tau_given,
                   bool spacing_given)
{
  // Hatching is thinned to 3 px between strokes by default (docs/design.md "Stroke density": on
  // 1M random points the share of the ink in specks 0.21 -> 0.01). Shaded strips must cover the
  // surface, and silhouettes are lines along the outline, not a texture to thin: both draw every
  // ribbon unless --spacing says otherwise (thinned, bun_zipper's silhouette recall fell 0.99 ->
  // 0.85 and the noisy scan's shaded coverage 0.92 -> 0.73).
  if (!spacing_given)
    style.spacing = style.style == pcl_ribbons::StrokeStyle::hatching ||
                        style.style == pcl_ribbons::StrokeStyle::cross_hatching
                      ? 3.f
                      : 0.f;
  // Shaded strips must cover the surface; silhouette fins are seen edge on and need more width.
  if (!wmax_given && style.style == pcl_ribbons::StrokeStyle::shaded)
    style.wmax = 1.5f;
  if (!wmax_given && style.style == pcl_ribbons::StrokeStyle::silhouette)
    style.wmax = 3.0f;
  // tau 0.7 measured against bun_zipper's true outline (800 x 800, two views): precision 0.54 ->
  // 0.78 / 0.71 for recall 0.99 -> 0.98 / 0.92 (F1 0.70 -> 0.86 / 0.80); 0.6 drew the sides of
  // bumps facing away a little, 0.8 starts to lose the outline.
  if (!tau_given && style.style == pcl_ribbons::StrokeStyle::silhouette)
    style.tau = 0.7f;
}

namespace {

/**
 * The valid nodes that make up the bulk of the cloud: inside the box of the 1st to 99th
 * percentile of each coordinate, grown by a quarter of its size on every side. A clean cloud
 * keeps every point; stray points far out (outliers, a wall behind a scan) are left out.
 */
std::vector<Eigen::Vector3f>
bulkOf(const pcl_ribbons::RibbonGraph& g, bool all)
{
  std::vector<Eigen::Vector3f> pts;
  for (std::size_t i = 0; i < g.size(); ++i)
    if (g.valid[i])
      pts.push_back(g.xyz[i]);
  if (all || pts.size() < 100)
    return pts;
  Eigen::Vector3f lo, hi;
  std::vector<float> c(pts.size());
  for (int a = 0; a < 3; ++a) {
    for (std::size_t i = 0; i < pts.size(); ++i)
      c[i] = pts[i][a];
    const std::size_t k1 = c.size() / 100, k99 = c.size() - 1 - c.size() / 100;
    std::nth_element(c.begin(), c.begin() + static_cast<std::ptrdiff_t>(k1), c.end());
    lo[a] = c[k1];
    std::nth_element(c.begin(), c.begin() + static_cast<std::ptrdiff_t>(k99), c.end());
    hi[a] = c[k99];
  }
  const Eigen::Vector3f margin = 0.25f * (hi - lo);
  lo -= margin;
  hi += margin;
  std::vector<Eigen::Vector3f> bulk;
  for (const auto& p : pts)
    if ((p.array() >= lo.array()).all() && (p.array() <= hi.array()).all())
      bulk.push_back(p);
  return bulk;
}

} // namespace

pcl_ribbons::Camera
fittedCamera(const pcl_ribbons::RibbonGraph& g, const CameraOptions& o, float aspect)
{
  const std::vector<Eigen::Vector3f> pts = bulkOf(g, o.fit == "all");
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (const auto& p : pts) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Eigen::Vector3f centre =
    pts.empty() ? Eigen::Vector3f::Zero() : Eigen::Vector3f(0.5f * (lo + hi));
  pcl_ribbons::Camera cam;
  if (o.camera == "sensor") {
    // PCL's convention, as pcl_viewer applies it: the points are in the sensor's own frame and
    // VIEWPOINT is the sensor's pose in the world (pcl_viewer draws pose * points). Seen from the
    // sensor, that is from its origin along its +z, +x to the right and +y down, in the points'
    // own coordinates, whatever the pose: a Kinect or stereo scan comes out as the sensor saw it.
    const Eigen::Vector3f eye = (-o.origin).cast<float>(); // (0, 0, 0) in the input's coordinates
    const Eigen::Vector3f dir = Eigen::Vector3f::UnitZ(), up = -Eigen::Vector3f::UnitY();
    const Eigen::Vector3f right = dir.cross(up);
    double depth_sum = 0.0;
    std::size_t in_front = 0;
    float half = 0.f;
    for (const auto& p : pts) {
      const Eigen::Vector3f d = p - eye;
      const float depth = d.dot(dir);
      if (!(depth > 0.f))
        continue;
      ++in_front;
      depth_sum += depth;
      half =
        std::max({ half, std::abs(d.dot(up)) / depth, std::abs(d.dot(right)) / depth / aspect });
    }
    if (in_front == 0)
      throw Failure(usage,
                    "--camera sensor: no point lies in front of the sensor (it looks along the "
                    "points' +z axis; the cloud is not a scan in its sensor's frame).");
    cam.eye = eye;
    cam.focal = eye + static_cast<float>(depth_sum / in_front) * dir;
    cam.up = up;
    cam.view_angle_deg =
      std::clamp(2.f * std::atan(1.05f * half) * 180.f / static_cast<float>(M_PI), 1.f, 150.f);
  }
  else if (o.fit == "all" || o.distance > 0.f) {
    // The bounding sphere of every point (or a given distance): the framing of earlier versions.
    float radius = 1e-6f;
    for (const auto& p : pts)
      radius = std::max(radius, (p - centre).norm());
    cam = pcl_ribbons::Camera::fit(centre, radius, o.azimuth, o.elevation, o.distance);
  }
  else
    cam = pcl_ribbons::Camera::fitPoints(pts, o.azimuth, o.elevation, aspect);
  if (!o.up.empty()) {
    const Eigen::Vector3f want = parseTriple(o.up, "--up");
    const Eigen::Vector3f dir = (cam.focal - cam.eye).normalized();
    const Eigen::Vector3f up = want - want.dot(dir) * dir;
    if (!(up.norm() > 1e-3f * want.norm()))
      throw Failure(usage, "--up " + o.up + " points along the view direction; choose another.");
    cam.up = up.normalized();
  }
  return cam;
}

std::pair<int, int>
parseSize(const std::string& text, int most)
{
  int w = 0, h = 0;
  char x = 0, extra = 0;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &w, &x, &h, &extra) != 3 || (x != 'x' && x != 'X') ||
      w < 16 || h < 16 || w > most || h > most)
    throw Failure(usage,
                  "--size must be WIDTHxHEIGHT with each side 16 to " + std::to_string(most) +
                    " pixels, like 800x600; got \"" + text + "\".");
  return { w, h };
}

} // namespace ribbons_app

namespace ribbons_app {

namespace {

/** Edit distance, for "did you mean". */
std::size_t
editDistance(const std::string& a, const std::string& b)
{
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j)
    row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({ row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1) });
      diag = up;
    }
  }
  return row[b.size()];
}

/** The exit code for a value an option's validator refused. */
Exit
codeOf(const std::string& option)
{
  if (option == "-k" || option == "--radius")
    return bad_k;
  if (option == "--wmax" || option == "--tau")
    return bad_style_value;
  return usage;
}

} // namespace

namespace {

/** A validator that accepts what `parse` accepts and says what it says otherwise. */
CLI::Validator
parsedBy(std::function<void(const std::string&)> parse, const std::string& description)
{
  return CLI::Validator(
    [parse](std::string& text) -> std::string {
      try {
        parse(text);
      } catch (const Failure& f) {
        return f.what();
      }
      return {};
    },
    description);
}

} // namespace

CLI::Validator
finiteRange(double lo, double hi, bool open_high)
{
  const std::string range =
    "[" + CLI::detail::to_string(lo) + ", " + CLI::detail::to_string(hi) + (open_high ? ")" : "]");
  return CLI::Validator(
    [=](std::string& text) -> std::string {
      double v = 0.0;
      std::size_t used = 0;
      try {
        v = std::stod(text, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != text.size() || text.empty() || !std::isfinite(v))
        return "expected a finite number in " + range + "; got \"" + text + "\"";
      if (v < lo || v > hi || (open_high && v >= hi))
        return "expected a number in " + range + "; got " + text;
      return {};
    },
    "NUMBER in " + range);
}

void
SharedOptions::add(CLI::App& app, bool viewer)
{
  PipelineOptions& po = pipeline;
  app.add_option("-k", po.k, "neighbours per point (H_p, the local spacing)")
    ->check(finiteRange(3, 1000))
    ->capture_default_str();
  app
    .add_option("--wide-k",
                po.wide_k,
                "neighbours of the frame's PCA and the link candidates when above -k "
                "(0 = the paper's single k; docs/design.md, \"The wide neighbourhood\")")
    ->check(finiteRange(0, 1000))
    ->capture_default_str();
  if (!viewer)
    app.add_option("--radius", po.radius, "use every neighbour within this distance instead of k")
      ->check(finiteRange(0, 1e30))
      ->capture_default_str();
  app.add_option("--threads", po.threads, "threads, 0 = all cores (results do not depend on it)")
    ->check(CLI::Range(0u, 1024u))
    ->capture_default_str();
  app.add_option("--seed", po.seed, "seed of the pseudo-random start orders")
    ->check(CLI::Validator(
      [](std::string& text) -> std::string {
        const bool digits =
          !text.empty() && text.size() <= 20 &&
          std::all_of(text.begin(), text.end(), [](unsigned char c) { return std::isdigit(c); });
        return digits ? std::string() : "expected a whole number from 0 to 2^64 - 1; got " + text;
      },
      "UINT64"))
    ->capture_default_str();
  app
    .add_option("--viewpoint",
                po.viewpoint,
                "orient the normals towards X,Y,Z, or towards the input's own VIEWPOINT with "
                "'sensor' (a scan's sensor), and draw one shaded strip a ribbon "
                "(default: unoriented normals, two strips)")
    ->check(parsedBy(
      [](const std::string& text) {
        if (text != "sensor")
          parseViewpoint(text);
      },
      "sensor|X,Y,Z"));
  app
    .add_option("--field",
                po.field,
                "what u-ribbons follow: the paper's aligned frames, the directions of largest "
                "curvature (v: smallest), or the input's dir_x dir_y dir_z fields "
                "(docs/design.md, \"Direction fields\")")
    ->check(CLI::IsMember({ "paper", "curvature", "input" }))
    ->capture_default_str();
  app.add_flag("--one-sided-links",
               "the paper's links: each point's nearest neighbour in its cones, not made mutual "
               "(default: mutual where they can be, for longer ribbons)");
  app
    .add_option("--remove-outliers",
                po.remove_outliers,
                "first take out the points whose mean distance to their k nearest exceeds the "
                "cloud's mean by more than this many standard deviations (PCL's "
                "StatisticalOutlierRemoval rule; 0: keep every point; 1 takes out nearly every "
                "stray but also the sparsest sixth of a randomly sampled surface, 2 three "
                "quarters of the strays and 3% of it); they get no frame, as non-finite points")
    ->check(finiteRange(0, 100))
    ->capture_default_str();
  app.add_flag("--keep-strays",
               po.keep_strays,
               "give a frame to every point, strays too: by default points far off the surface "
               "their neighbours sample (3 times their neighbours' spacing, or 4 times the "
               "cloud's median in a volume rather than on a surface) have none, as their "
               "ribbons draw wide wedges (docs/design.md, \"Input\")");
  app.add_flag("--keep-depth-steps",
               po.keep_depth_steps,
               "estimate depths quantised in steps as they are: by default, where the depths "
               "along the sensor's axis come in steps coarser than the points' spacing (a Kinect "
               "or stereo camera at range), the frames are estimated on the points moved onto "
               "their neighbourhood's plane within their step, as the terraces' own normals face "
               "the sensor (docs/design.md, \"Input\")");
  app.add_option("--style", style_name, "picture style")
    ->check(CLI::IsMember({ "shaded", "hatching", "cross", "silhouette" }))
    ->capture_default_str();
  wmax = app
           .add_option("--wmax",
                       style.wmax,
                       "maximum stroke width, times the local spacing H_p (default 0.6; 1.5 for "
                       "shaded, 3 for silhouette)")
           ->check(finiteRange(1e-3, 20));
  tau = app.add_option("--tau", style.tau, "width threshold (default 0.1; 0.7 for silhouette)")
          ->check(finiteRange(0, 1, true));
  spacing =
    app
      .add_option("--spacing",
                  style.spacing,
                  "strokes about this many pixels apart on screen, whatever the point density "
                  "(0: every ribbon, as the paper draws them; default 3 for hatching and cross, 0 "
                  "for shaded and silhouette)")
      ->check(finiteRange(0, 1000));
  size = viewer ? "1000x800" : "800x800";
  // A window larger than the screen's frame buffer hangs the X server's software renderer.
  max_size = viewer ? 4096 : 16384;
  app.add_option("--size", size, viewer ? "window size WIDTHxHEIGHT" : "picture size WIDTHxHEIGHT")
    ->check(parsedBy([most = max_size](const std::string& text) { parseSize(text, most); },
                     "WIDTHxHEIGHT"))
    ->capture_default_str();
  app.add_option("--azimuth", azimuth, "camera azimuth about +y in degrees, 0 = from +z")
    ->check(finiteRange(-3600, 3600))
    ->capture_default_str();
  app.add_option("--elevation", elevation, "camera elevation in degrees")
    ->check(finiteRange(-90, 90))
    ->capture_default_str();
  app
    .add_option("--fit",
                fit,
                "bulk: the camera frames the bulk of the points tightly (stray points far out are "
                "left out); all: the bounding sphere of every point (earlier versions' framing)")
    ->check(CLI::IsMember({ "bulk", "all" }))
    ->capture_default_str();
  app
    .add_option("--camera",
                camera,
                "fit: look at the cloud from --azimuth/--elevation; sensor: as the scan's sensor "
                "saw it (PCL's convention: from the origin of the points' frame along +z, +y "
                "down in the picture; the PCD's VIEWPOINT is the sensor's pose in the world)")
    ->check(CLI::IsMember({ "fit", "sensor" }))
    ->capture_default_str();
  app.add_option("--up", up, "the picture's up direction X,Y,Z (default +y, or the sensor's)")
    ->check(parsedBy([](const std::string& text) { parseTriple(text, "--up"); }, "X,Y,Z"));
}

CameraOptions
SharedOptions::cameraFor(float distance) const
{
  CameraOptions c;
  c.azimuth = azimuth;
  c.elevation = elevation;
  c.distance = distance;
  c.fit = fit;
  c.camera = camera;
  c.up = up;
  return c;
}

void
SharedOptions::finish(const CLI::App& app)
{
  if (camera == "sensor" && (azimuth != 0.f || elevation != 0.f))
    throw Failure(usage,
                  "--azimuth and --elevation turn the fitted camera; --camera sensor looks from "
                  "the sensor itself.");
  pipeline.mutual_links = app.count("--one-sided-links") == 0;
  style.style = parseStyle(style_name);
  if (style.style == pcl_ribbons::StrokeStyle::cross_hatching)
    pipeline.want_u = pipeline.want_v = true;
  applyStyleDefaults(style, wmax->count() > 0, tau->count() > 0, spacing->count() > 0);
}

int
parseCommandLine(CLI::App& app, int argc, char** argv, const char* tool)
{
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ExtrasError& e) {
    // An unknown option: name the nearest known one.
    std::string message = e.what();
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a.size() < 2 || a[0] != '-' || app.get_option_no_throw(a.substr(0, a.find('='))))
        continue;
      std::string best;
      std::size_t best_d = 4;
      for (const CLI::Option* o : app.get_options())
        for (const std::string& name : o->get_lnames()) {
          const std::size_t d = editDistance(a.substr(0, a.find('=')), "--" + name);
          if (d < best_d) {
            best_d = d;
            best = "--" + name;
          }
        }
      message = "unknown option " + a + (best.empty() ? "" : "; did you mean " + best + "?");
      break;
    }
    std::fprintf(stderr, "%s: %s (see --help)\n", tool, message.c_str());
    return usage;
  } catch (const CLI::ValidationError& e) {
    const std::string what = e.what();
    std::fprintf(stderr, "%s: %s (see --help)\n", tool, what.c_str());
    return codeOf(what.substr(0, what.find(':')));
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "%s: %s (see --help)\n", tool, e.what());
    return usage;
  }
  return -1;
}

std::size_t
searchedNeighbours(const PipelineOptions& po)
{
  return po.radius > 0.0 ? 0 : static_cast<std::size_t>(std::max(po.k, po.wide_k));
}

std::vector<std::string>
inputCautions(const InputCautions& c)
{
  std::vector<std::string> out;
  char b[1024];
  if (c.strays > 0) {
    std::snprintf(b,
                  sizeof b,
                  "%zu %s far off the surface their neighbours sample (strays: dust, flying "
                  "pixels): no frame, nothing drawn (--keep-strays frames them)",
                  c.strays,
                  c.strays == 1 ? "point lies" : "points lie");
    out.emplace_back(b);
  }
  if (c.two_layers >= pcl_ribbons::detail::two_layer_warning_share) {
    std::snprintf(b,
                  sizeof b,
                  "%.1f%% of the neighbourhoods hold two surfaces about %.1f point spacings apart "
                  "(overlapping scans not registered onto each other, or both sides of a sheet "
                  "thinner than the neighbourhood): the ribbons hop between them and come out "
                  "short; register the scans onto each other first (PCL's "
                  "IterativeClosestPoint), or make ribbons of each scan on its own",
                  100.0 * c.two_layers,
                  c.two_layer_separation);
    out.emplace_back(b);
  }
  if (c.depth_step_mended > 0) {
    std::snprintf(b,
                  sizeof b,
                  "the depths come in steps of about %.1f point spacings along the sensor's axis "
                  "(a Kinect or stereo camera at range) at %.0f%% of the neighbourhoods: the "
                  "frames of %zu points were estimated on them moved onto their neighbourhood's "
                  "plane, within their step (--keep-depth-steps estimates the steps as they are)",
                  c.depth_step,
                  100.0 * c.depth_step_share,
                  c.depth_step_mended);
    out.emplace_back(b);
  }
  if (c.normal_signs_dropped) {
    std::snprintf(b,
                  sizeof b,
                  "the input's normals face opposite ways between %.1f%% of neighbouring points "
                  "(at random, or turned towards the viewpoint on a surface seen from around, as "
                  "PCL's NormalEstimation does): their directions are used, their signs are not "
                  "(--ignore-normals estimates normals instead)",
                  100.0 * c.normals_opposite);
    out.emplace_back(b);
  }
  // Positions rounded by floats make a lattice whose planes would be taken for scan lines.
  if (c.float_step >= pcl_ribbons::float_step_warning) {
    std::snprintf(b,
                  sizeof b,
                  "the coordinates lie so far from zero that a float's step there is %.2g times "
                  "the points' median spacing: their positions were rounded to it when stored as "
                  "float, and the ribbons follow the rounding. Store them as double (read "
                  "relative to an origin), or shift the cloud near zero, before saving it.",
                  c.float_step);
    out.emplace_back(b);
  }
  else if (c.linear > 0 && static_cast<double>(c.linear) >
                             pcl_ribbons::linear_warning_share * static_cast<double>(c.framed)) {
    const std::string reach = c.searched > 0
                                ? "the " + std::to_string(c.searched) + " nearest reach"
                                : std::string("the radius reaches");
    const std::string remedy = c.searched > 0 ? "--wide-k " + std::to_string(2 * c.searched) +
                                                  " (lines twice as far apart) or --radius"
                                              : std::string("a larger --radius");
    std::snprintf(b,
                  sizeof b,
                  "%zu points have a neighbourhood along one line only: their normals are the "
                  "noise's. The scan lines are farther apart than %s; try %s.",
                  c.linear,
                  reach.c_str(),
                  remedy.c_str());
    out.emplace_back(b);
  }
  return out;
}

} // namespace ribbons_app
