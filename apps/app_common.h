// What pcd_to_ribbons and ribbons_viewer share: loading a cloud, running the stages, and errors
// that carry their own exit code.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include <pcl/PCLPointCloud2.h>

#include <pcl_ribbons/ribbon_frame.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/ribbon_statistics.h>
#include <pcl_ribbons/stroke_geometry.h>

namespace ribbons_app {

/** Exit codes: one for each kind of failure, documented in --help. */
enum Exit : int {
  ok = 0,
  usage = 2,
  missing_input = 3,
  unreadable_input = 4,
  unknown_extension = 5,
  empty_cloud = 6,
  no_finite_point = 7,
  bad_k = 8,
  bad_style_value = 9,
  unwritable_output = 10,
  no_display = 11,
  internal = 12
};

/** A failure the user can act on: one sentence, and the exit code to leave with. */
class Failure : public std::runtime_error
{
public:
  Failure(Exit code, const std::string& sentence)
    : std::runtime_error(sentence)
    , code(code)
  {
  }
  Exit code;
};

/** Prints progress on stderr when it is a terminal (and not --quiet). */
class Progress
{
public:
  Progress(bool quiet, bool verbose);
  void stage(const std::string& what);
  void done();
  void detail(const std::string& what) const;
  bool verbose() const { return verbose_; }

private:
  bool show_;
  bool verbose_;
  std::string current_;
  double started_ = 0.0;
};

/** The cloud as loaded: all its fields, and its positions (and normals where it has them). */
struct LoadedCloud
{
  pcl::PCLPointCloud2 fields;
  bool has_normals = false;
  std::size_t finite = 0;
  Eigen::Vector3f sensor_origin = Eigen::Vector3f::Zero(); ///< a PCD's VIEWPOINT; 0 for PLY
};

/** Reads a .pcd or .ply (a mesh's vertices count as a cloud); throws Failure. */
LoadedCloud loadCloud(const std::string& path);

/** What the stages are asked to do. */
struct PipelineOptions
{
  int k = 12;
  double radius = 0.0;
  unsigned threads = 0;
  std::uint64_t seed = 0x5eedULL;
  bool use_normals = true;
  bool mutual_links = true;
  /** "" (unoriented normals), "sensor" (the input's VIEWPOINT) or "X,Y,Z". */
  std::string viewpoint;
  bool want_u = true;
  bool want_v = true;
  int lod = 0;
};

/** Seconds per stage. */
struct Timings
{
  double load = 0, estimation = 0, linking = 0, decimation = 0, rendering = 0, writing = 0;
  double total() const { return load + estimation + linking + decimation + rendering + writing; }
};

/** Everything the stages produce. */
struct PipelineResult
{
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  pcl_ribbons::RibbonGraph graph;
  pcl_ribbons::RibbonSet u, v;
  bool has_u = false, has_v = false;
  int threads_used = 0;
  std::size_t valid = 0;
};

/**
 * `levels` of reverse subdivision of each set (§5.3). The u- and v-sets are different partitions,
 * so each gives a cloud of its own: the result holds both clouds one after the other, each set
 * over its own part.
 */
PipelineResult decimate(const PipelineResult& full,
                        int levels,
                        unsigned threads,
                        Progress& progress,
                        Timings& t);

/** Checks the options that do not need the cloud; throws Failure. */
void checkPipelineOptions(const PipelineOptions& options);

/** "X,Y,Z" as a point; throws Failure (usage) on anything else. */
Eigen::Vector3f parseViewpoint(const std::string& text);

/** Estimation and linking; throws Failure. */
PipelineResult runPipeline(const LoadedCloud& cloud,
                           const PipelineOptions& options,
                           Progress& progress,
                           Timings& t);

/** Style names of --style: shaded, hatching, cross, silhouette. */
pcl_ribbons::StrokeStyle parseStyle(const std::string& name);

/** The defaults that depend on the style, where --wmax / --tau were not given. */
void applyStyleDefaults(pcl_ribbons::StrokeParams& style, bool wmax_given, bool tau_given);

/** Range checks of --wmax and --tau; throws Failure(bad_style_value). */
void checkStyle(const pcl_ribbons::StrokeParams& style);

/** The camera of --azimuth / --elevation / --distance, fitted to the valid points. */
pcl_ribbons::Camera fittedCamera(const PipelineResult& result,
                                 float azimuth,
                                 float elevation,
                                 float distance);

/** Parses "WxH"; throws Failure(usage). */
std::pair<int, int> parseSize(const std::string& text);

} // namespace ribbons_app
