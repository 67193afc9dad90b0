#include "app_common.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>

#include <sys/stat.h>
#include <unistd.h>

#include <pcl/common/point_tests.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>

#include <pcl_ribbons/ribbon_decimator.h>
#include <pcl_ribbons/ribbon_estimation.h>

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

bool
hasField(const pcl::PCLPointCloud2& c, const char* name)
{
  for (const auto& f : c.fields)
    if (f.name == name)
      return true;
  return false;
}

template<typename PointT>
PipelineResult
estimateAndLink(const typename pcl::PointCloud<PointT>::Ptr& cloud,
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
  est.setNumberOfThreads(o.threads);
  est.setSeed(o.seed);
  est.setUseInputNormals(o.use_normals);
  est.setMutualLinks(o.mutual_links);
  if (o.viewpoint == "sensor")
    est.useSensorOriginAsViewPoint();
  else if (!o.viewpoint.empty()) {
    const Eigen::Vector3f vp = parseViewpoint(o.viewpoint);
    est.setViewPoint(vp.x(), vp.y(), vp.z());
  }
  est.setKeepOrderedGraph(true);
  est.compute(r.frames);
  t.estimation = now() - t0;
  r.threads_used = est.getNumberOfThreadsUsed();
  progress.done();
  if (r.frames.size() != cloud->size())
    throw Failure(internal, "the frame estimation failed (see the messages above).");
  for (const auto& f : r.frames)
    r.valid += f.valid;
  if (r.valid == 0)
    throw Failure(no_finite_point,
                  "no point has a frame: the cloud is degenerate (all points identical or on one "
                  "line) or too sparse for k = " +
                    std::to_string(o.k) + ".");

  progress.stage("linking ribbons");
  t0 = now();
  r.graph = pcl_ribbons::makeRibbonGraph(*cloud, r.frames);
  pcl_ribbons::RibbonLinker linker;
  linker.setOrderedGraph(est.takeOrderedGraph());
  linker.setSeed(o.seed);
  linker.setNumberOfThreads(o.threads);
  if (o.want_u && o.want_v)
    linker.compute(r.u, r.v);
  else if (o.want_u)
    r.u = linker.compute(pcl_ribbons::RibbonDirection::u);
  else
    r.v = linker.compute(pcl_ribbons::RibbonDirection::v);
  r.has_u = o.want_u;
  r.has_v = o.want_v;
  t.linking = now() - t0;
  progress.done();
  return r;
}

} // namespace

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

LoadedCloud
loadCloud(const std::string& path)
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

  LoadedCloud c;
  int rc;
  if (ext == ".pcd") {
    // PCL 1.13's reader can crash on a file whose header it cannot parse: check the header first.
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
  pcl::PointCloud<pcl::PointXYZ> xyz;
  pcl::fromPCLPointCloud2(c.fields, xyz);
  for (const auto& p : xyz)
    c.finite += pcl::isXYZFinite(p);
  if (c.finite == 0)
    throw Failure(no_finite_point,
                  path + " holds " + std::to_string(xyz.size()) +
                    " points but none with finite coordinates.");
  return c;
}

void
checkPipelineOptions(const PipelineOptions& o)
{
  if (o.radius < 0.0 || !std::isfinite(o.radius))
    throw Failure(bad_k, "--radius must be a positive distance.");
  if (o.radius == 0.0 && o.k < 3)
    throw Failure(bad_k,
                  "-k must be at least 3 (a frame needs two neighbours, a link a third); got " +
                    std::to_string(o.k) + ".");
  if (o.lod < 0 || o.lod > 8)
    throw Failure(usage, "--lod must be between 0 and 8; got " + std::to_string(o.lod) + ".");
  if (!o.viewpoint.empty() && o.viewpoint != "sensor")
    parseViewpoint(o.viewpoint);
}

Eigen::Vector3f
parseViewpoint(const std::string& text)
{
  Eigen::Vector3f v;
  char comma1 = 0, comma2 = 0, rest = 0;
  if (std::sscanf(
        text.c_str(), "%f %c %f %c %f %c", &v.x(), &comma1, &v.y(), &comma2, &v.z(), &rest) != 5 ||
      comma1 != ',' || comma2 != ',' || !v.allFinite())
    throw Failure(usage,
                  "--viewpoint must be sensor or three numbers X,Y,Z (such as 0,0,0); got " + text +
                    ".");
  return v;
}

PipelineResult
runPipeline(const LoadedCloud& cloud, const PipelineOptions& o, Progress& progress, Timings& t)
{
  if (cloud.has_normals && o.use_normals) {
    auto pts = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
    pcl::fromPCLPointCloud2(cloud.fields, *pts);
    pts->sensor_origin_.head<3>() = cloud.sensor_origin;
    return estimateAndLink<pcl::PointNormal>(pts, o, progress, t);
  }
  auto pts = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  pcl::fromPCLPointCloud2(cloud.fields, *pts);
  pts->sensor_origin_.head<3>() = cloud.sensor_origin;
  return estimateAndLink<pcl::PointXYZ>(pts, o, progress, t);
}

PipelineResult
decimate(const PipelineResult& full, int levels, unsigned threads, Progress& progress, Timings& t)
{
  progress.stage("reverse subdivision, " + std::to_string(levels) + " level(s)");
  const double t0 = now();
  PipelineResult r;
  r.threads_used = full.threads_used;
  std::vector<Eigen::Vector3f> xyz;
  auto add = [&](const pcl_ribbons::RibbonSet& set, pcl_ribbons::RibbonSet& out) {
    pcl_ribbons::RibbonDecimator dec;
    dec.setInput(full.graph.xyz, full.frames, set);
    dec.setLevels(levels);
    dec.setNumberOfThreads(threads);
    pcl_ribbons::DecimationLevel level = dec.compute().back();
    const auto offset = static_cast<pcl_ribbons::index_t>(xyz.size());
    for (auto& f : level.frames) {
      f.left += offset;
      f.right += offset;
      f.up += offset;
      f.down += offset;
    }
    xyz.insert(xyz.end(), level.xyz.begin(), level.xyz.end());
    r.frames += level.frames;
    out = std::move(level.ribbons);
    for (auto& p : out.points)
      p += offset;
  };
  if (full.has_u)
    add(full.u, r.u);
  if (full.has_v)
    add(full.v, r.v);
  r.has_u = full.has_u;
  r.has_v = full.has_v;
  if (r.has_u)
    r.u.indexPoints(xyz.size());
  if (r.has_v)
    r.v.indexPoints(xyz.size());
  r.valid = xyz.size();
  r.graph = pcl_ribbons::makeRibbonGraph(std::move(xyz), r.frames);
  t.decimation = now() - t0;
  progress.done();
  return r;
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
applyStyleDefaults(pcl_ribbons::StrokeParams& style, bool wmax_given, bool tau_given)
{
  // Shaded strips must cover the surface; silhouette fins are seen edge on and need more width.
  if (!wmax_given && style.style == pcl_ribbons::StrokeStyle::shaded)
    style.wmax = 1.5f;
  if (!wmax_given && style.style == pcl_ribbons::StrokeStyle::silhouette)
    style.wmax = 3.0f;
  if (!tau_given && style.style == pcl_ribbons::StrokeStyle::silhouette)
    style.tau = 0.6f;
}

void
checkStyle(const pcl_ribbons::StrokeParams& s)
{
  if (!(s.wmax > 0.f) || !(s.wmax <= 20.f))
    throw Failure(bad_style_value,
                  "--wmax must be above 0 and at most 20 (times the local spacing H_p); got " +
                    std::to_string(s.wmax) + ".");
  if (!(s.tau >= 0.f) || !(s.tau < 1.f))
    throw Failure(bad_style_value,
                  "--tau must be at least 0 and below 1; got " + std::to_string(s.tau) + ".");
}

pcl_ribbons::Camera
fittedCamera(const PipelineResult& r, float azimuth, float elevation, float distance)
{
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (std::size_t i = 0; i < r.graph.size(); ++i)
    if (r.graph.valid[i]) {
      lo = lo.cwiseMin(r.graph.xyz[i]);
      hi = hi.cwiseMax(r.graph.xyz[i]);
    }
  const Eigen::Vector3f centre = 0.5f * (lo + hi);
  float radius = 1e-6f;
  for (std::size_t i = 0; i < r.graph.size(); ++i)
    if (r.graph.valid[i])
      radius = std::max(radius, (r.graph.xyz[i] - centre).norm());
  return pcl_ribbons::Camera::fit(centre, radius, azimuth, elevation, distance);
}

std::pair<int, int>
parseSize(const std::string& text)
{
  int w = 0, h = 0;
  char x = 0, extra = 0;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &w, &x, &h, &extra) != 3 || (x != 'x' && x != 'X') ||
      w < 16 || h < 16 || w > 16384 || h > 16384)
    throw Failure(usage,
                  "--size must be WIDTHxHEIGHT with each side 16 to 16384 pixels, like "
                  "800x600; got \"" +
                    text + "\".");
  return { w, h };
}

} // namespace ribbons_app
