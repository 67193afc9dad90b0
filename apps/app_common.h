// What pcd_to_ribbons and ribbons_viewer share: loading a cloud, running the stages, and errors
// that carry their own exit code. Defined in app_common.cpp (running a tool), load_input.cpp,
// pipeline.cpp, camera_style.cpp and shared_options.cpp.
#pragma once

#include "input_check.h"

#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Geometry>
#include <pcl/PCLPointCloud2.h>

#include <pcl_ribbons/estimation_params.h>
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
  internal = 12,
  out_of_memory = 13
};

/** The points of the cloud being worked on, for the out-of-memory sentence (0: none yet). */
extern std::size_t current_points;

/**
 * Refuses up front (Failure(out_of_memory)) a run that would need more memory than the machine
 * has available (or the process may use): `points` points, `file_bytes` of loaded file and
 * `neighbours` neighbour slots a point.
 */
void checkMemory(std::size_t points, std::size_t file_bytes, std::size_t neighbours);

/**
 * The memory there is: MemAvailable (or the machine's), and no more than `address_share` of the
 * address-space limit where one is set.
 */
long double availableMemory(long double address_share);

/**
 * What a tiled run of `points` points needs at its peak whatever its tiles: the whole cloud's
 * arrays while the ribbons are linked.
 */
double tiledFloorBytes(std::uint64_t points);

/**
 * Refuses up front (Failure(out_of_memory)) a tiled run whose tiledFloorBytes exceed the memory
 * there is (checkMemory's rule), rather than failing after its rounds.
 */
void checkTiledMemory(std::uint64_t points);

/**
 * Refuses up front (Failure(out_of_memory)) a picture of `width` x `height` pixels that the
 * off-screen render (its colour and depth buffers and the copies read back) could not get.
 */
void checkPictureMemory(int width, int height);

struct PipelineOptions;
/**
 * What a run in one piece of `points` points of `point_bytes` each needs at its peak: the loaded
 * cloud and the estimation over max(k, wide k) neighbours (checkMemory's rule).
 */
double onePieceBytes(std::uint64_t points, std::uint64_t point_bytes, const PipelineOptions& po);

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

/**
 * `text` safe for a terminal: control bytes (escape sequences among them), C1 controls and bytes
 * that are not UTF-8 are shown as `\xNN`, so text taken from a file can never drive the terminal.
 */
std::string printable(const std::string& text);

/** What a file that is not a regular file is, for a sentence: "a FIFO", "a device", ... */
std::string kindOfFile(unsigned mode);

/** `v` for a sentence: up to 6 significant digits, in exponent form where small or large. */
std::string number(double v);

/**
 * The failure of a run where no point got a frame (exit 7), naming the reason: all points
 * identical, a cloud too small for float arithmetic (`extent`: its box's largest side), or a
 * degenerate or too sparse one for the neighbourhood (`k`, or `radius` where it is above 0).
 */
Failure noFrameFailure(double extent, int k, double radius);

/**
 * Runs a tool's body and turns every failure into one line on stderr and its exit code:
 * Failure's own, 10 for files, 11 for pictures, 13 for memory, 12 for anything unexpected.
 */
int runTool(const char* tool, const std::function<int()>& body);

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
  std::string path;
  pcl::PCLPointCloud2 fields;
  bool has_normals = false;
  std::size_t finite = 0;
  Eigen::Vector3f sensor_origin = Eigen::Vector3f::Zero(); ///< a PCD's VIEWPOINT; 0 for PLY
  Eigen::Quaternionf sensor_orientation = Eigen::Quaternionf::Identity();
  bool double_xyz = false; ///< x, y, z were stored as double: converted to float on use
  /**
   * What is subtracted from x, y, z stored as double before they become floats
   * (pcl_ribbons::doubleCoordinatesOrigin); sensor_origin is relative to it too. Zero otherwise.
   */
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
};

/**
 * Checks that `path` is a readable .pcd or .ply with points and a sound header (input_check.h);
 * throws Failure.
 */
HeaderFacts checkInput(const std::string& path);

/** Reads a .pcd or .ply (a mesh's vertices count as a cloud); throws Failure. */
LoadedCloud loadCloud(const std::string& path);

/**
 * The refusals that both readers (loadCloud and the tiles' source) make in the same words: a
 * finite coordinate beyond pcl_ribbons::max_coordinate at row `row`, and a cloud of `rows` rows
 * none of which is finite.
 */
Failure hugeCoordinate(const std::string& path, const char* axis, double value, std::uint64_t row);
Failure noFinitePoint(const std::string& path, std::uint64_t rows);
/** --field input on a cloud without dir_x, dir_y and dir_z (exit 2). */
Failure noDirectionField(const std::string& path);

/** The most neighbours a point a --radius may give (more are refused, exit 8). */
constexpr std::uint64_t max_radius_neighbours = 10000;
/** --radius `radius` that gives about `mean` neighbours a point, more than max_radius_neighbours. */
Failure tooManyRadiusNeighbours(double radius, std::uint64_t mean);

/**
 * What loadCloud checks once a cloud's fields are read (they must hold x, y and z): that it has
 * points and their data, no coordinate beyond pcl_ribbons::max_coordinate and at least one finite
 * point; sets `has_normals`, `finite` and, for x, y, z stored as double, `origin`. The sentences
 * name the cloud by `path`. Throws Failure.
 */
void examinePoints(LoadedCloud& cloud);

/** Three bytes per point where the input has rgb or rgba fields; empty otherwise. */
std::vector<std::uint8_t> inputColours(const LoadedCloud& cloud);

/** What the stages are asked to do. */
struct PipelineOptions
{
  int k = 12;
  /** EstimationParams::wide_k: the frame's PCA and the links look at this many (0 = k). */
  int wide_k = pcl_ribbons::default_wide_k_search;
  double radius = 0.0;
  pcl_ribbons::thread_count threads = 0;
  std::uint64_t seed = 0x5eedULL;
  bool use_normals = true;
  bool mutual_links = true;
  /** "" (unoriented normals), "sensor" (the input's VIEWPOINT) or "X,Y,Z". */
  std::string viewpoint;
  bool want_u = true;
  bool want_v = true;
  int lod = 0;
  /** EstimationParams::field: "paper", "curvature" or "input" (dir_x dir_y dir_z). */
  std::string field = "paper";
  /**
   * Above 0: points whose mean distance to their k nearest exceeds the cloud's mean by more than
   * this many standard deviations lose their frame first (PCL's StatisticalOutlierRemoval rule).
   */
  double remove_outliers = 0.0;
  /** EstimationParams::reject_strays = false: strays keep their frames. */
  bool keep_strays = false;
  /** EstimationParams::mend_depth_steps = false: terraced depths estimated as they are. */
  bool keep_depth_steps = false;
};

/** Seconds per stage. */
struct Timings
{
  double load = 0, estimation = 0, linking = 0, decimation = 0, rendering = 0, writing = 0;
  /** The estimation's stages by name, in the order run (one piece only; empty from tiles). */
  std::vector<std::pair<std::string, double>> estimation_stages;
  double total() const { return load + estimation + linking + decimation + rendering + writing; }
};

/** Ribbons: a graph and the sets grown on it (null where not made). Shared, never copied. */
struct Ribbons
{
  std::shared_ptr<const pcl_ribbons::RibbonGraph> graph;
  std::shared_ptr<const pcl_ribbons::RibbonSet> u, v;
  /** False after --lod: each set then lies on a cloud of its own within the graph. */
  bool sets_share_nodes = true;

  /** The sets there are, u first. */
  std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>> sets() const;
  /**
   * The sets a picture draws: hatching one (v where there is a v-set, as the paper's Fig. 7a, or
   * the one `hatch_v` asks for), every other style all of them.
   */
  std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>> drawn(pcl_ribbons::StrokeStyle style,
                                                                   bool hatch_v = true) const;
};

/**
 * The stages' parameters the options ask for; a viewpoint given as X,Y,Z is in the input's
 * coordinates, `origin` what the points are relative to.
 */
pcl_ribbons::EstimationParams estimationParams(const PipelineOptions& po,
                                               const Eigen::Vector3d& origin);

/** Everything the stages produce. */
struct PipelineResult
{
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames; ///< full resolution, rows of the input
  Ribbons full;                                     ///< the ribbons of the input
  int threads_used = 0;
  std::size_t valid = 0;      ///< rows with a frame
  std::size_t duplicates = 0; ///< rows that repeat an earlier row's point (RibbonGraph)
  std::size_t outliers = 0;   ///< rows --remove-outliers took out
  pcl_ribbons::EstimationReport cautions;
  /** The input's coordinates are the frames' plus this (LoadedCloud::origin). */
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
};

/** Refuses (unknown_extension) an INPUT for --ribbons-input that is not a .ply. */
void requireRibbonsPly(const std::string& path);

/** Refuses (usage) --remove-outliers with --ribbons-input: there is no cloud to filter. */
void refuseOutliersWithRibbonsInput(const PipelineOptions& po);

/**
 * A ribbons PLY (`-o` of an earlier run, tiled or not) as the pipeline's result, for
 * --ribbons-input: its graph and the sets that --ribbons asks for. Throws Failure.
 */
PipelineResult loadRibbons(const std::string& path, const PipelineOptions& po);

/**
 * `levels` of reverse subdivision of each set (§5.3). The u- and v-sets are different partitions,
 * so each gives a cloud of its own: the result's graph holds both clouds one after the other,
 * each set over its own part.
 */
Ribbons decimate(const Ribbons& full,
                 int levels,
                 pcl_ribbons::thread_count threads,
                 Progress& progress,
                 Timings& t);

/** The statistics block of the stats JSON and the summary: per set and the u/v crossing. */
struct RibbonFigures
{
  bool has_u = false, has_v = false, crossing = false;
  pcl_ribbons::RibbonStatistics u, v;
  double uv_abs_cos = 0.0;
};
RibbonFigures figures(const Ribbons& r, pcl_ribbons::thread_count threads);

/** "X,Y,Z" as a point; throws Failure (usage) on anything else. */
Eigen::Vector3f parseViewpoint(const std::string& text);

/** Estimation and linking; throws Failure. */
PipelineResult runPipeline(const LoadedCloud& cloud,
                           const PipelineOptions& options,
                           Progress& progress,
                           Timings& t);

/** Style names of --style: shaded, hatching, cross, silhouette. */
pcl_ribbons::StrokeStyle parseStyle(const std::string& name);

/**
 * The defaults that depend on the style, where --wmax / --tau / --spacing / --pen were not given
 * (the pen's after the others: the width of strokes `spacing` apart for hatching and cross).
 */
void applyStyleDefaults(pcl_ribbons::StrokeParams& style,
                        bool wmax_given,
                        bool tau_given,
                        bool spacing_given = false,
                        bool pen_given = false);

/** The pen the tools draw a style with by default (StrokeParams::pen; 0: none). */
float defaultPen(const pcl_ribbons::StrokeParams& style);

/** "AZ,EL" of --light: degrees, azimuth in [-360, 360], elevation in [-90, 90]; throws Failure. */
std::pair<float, float> parseLight(const std::string& text);

/**
 * What the default camera is chosen from (docs/design.md, "Framing"): the input cloud's grid and
 * its sensor's pose (a PCD's VIEWPOINT), which is also the pose pcl_viewer draws the points in.
 */
struct SensorFacts
{
  bool known = false; ///< false: no cloud was read (a ribbons .ply), nothing to go by
  std::uint32_t width = 0, height = 0;
  /** VIEWPOINT's translation, in the input's coordinates (not relative to LoadedCloud::origin). */
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();

  bool organized() const { return height > 1; }
  /** Translation zero and rotation none (-0 and +0 alike; q and -q alike). */
  bool identityPose() const;
};

/** The sensor facts of a cloud as loaded. */
SensorFacts sensorFacts(const LoadedCloud& cloud);

/**
 * A camera file in pcl_viewer's format (PCLVisualizer::saveCameraParameters, PCL 1.13): one line
 * `near,far/focal x,y,z/position x,y,z/view-up x,y,z/vertical view angle in radians/window
 * width,height/window x,y`, in pcl_viewer's coordinates (the points moved by their VIEWPOINT).
 */
struct CameraFile
{
  double clip[2] = { 0.01, 1000.01 };
  Eigen::Vector3d focal = Eigen::Vector3d::Zero(), eye = Eigen::Vector3d::UnitZ(),
                  up = Eigen::Vector3d::UnitY();
  double view_angle_rad = 30.0 * M_PI / 180.0;
  int width = 0, height = 0, x = 0, y = 0;
};

/**
 * Reads a camera file (ours or pcl_viewer's); throws Failure: missing_input where there is no
 * such file, unreadable_input where it is not one such line (one sentence naming what is wrong).
 */
CameraFile readCameraFile(const std::string& path);

/** The line of a camera file, every number to the bits of its double. */
std::string cameraFileText(const CameraFile& file);

/** Where the camera goes: --azimuth, --elevation, --distance, --fit, --camera, --up. */
struct CameraOptions
{
  float azimuth = 0.f, elevation = 0.f, distance = 0.f;
  std::string fit = "bulk"; ///< bulk: leave stray points out of the framing; all: every point
  /**
   * fit: around the cloud; sensor: as the sensor saw it; "" (the default): the sensor's where the
   * cloud is organized or has a VIEWPOINT other than identity, else fitted (chooseCamera).
   */
  std::string camera;
  std::string up; ///< "" or X,Y,Z
  /** What the graph's coordinates are relative to (PipelineResult::origin): the sensor's frame
   * is the input's, so its origin lies at -origin in the graph's. */
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  SensorFacts sensor;
  /** --camera-file: the view to draw, as it was saved (with the path, for the first line). */
  std::shared_ptr<const CameraFile> file;
  std::string file_path;
};

/** The camera a picture is drawn with, and why, for the tools' first line. */
struct CameraChoice
{
  std::string camera; ///< "fit", "sensor" or "file"
  std::string why;    ///< "organized 640x480 cloud", "--camera", ...
  /** `camera: sensor (organized 640x480 cloud)` */
  std::string line() const { return "camera: " + camera + " (" + why + ")"; }
};

/**
 * The camera the options ask for: a --camera-file, then --camera, then a fitted one where
 * --azimuth, --elevation or --distance turn it; otherwise the sensor's for an organized cloud or
 * one with a VIEWPOINT other than identity, and a fitted one for the rest.
 */
CameraChoice chooseCamera(const CameraOptions& options);

/**
 * The camera for a graph's valid points (chooseCamera): fitted to their bulk (or all of them)
 * from an azimuth and elevation, the sensor's own (its view angle fitted to the points in front
 * of it, for a picture of `aspect` = width / height), or the camera file's moved into the graph's
 * coordinates. `choice`, if given, gets what was chosen and why (a default sensor camera with no
 * point in front of it gives way to a fitted one). Throws Failure(usage).
 */
pcl_ribbons::Camera fittedCamera(const pcl_ribbons::RibbonGraph& graph,
                                 const CameraOptions& options,
                                 float aspect,
                                 CameraChoice* choice = nullptr);

/** A camera file's view in the graph's coordinates: cameraFileOf undone. */
pcl_ribbons::Camera cameraOfFile(const CameraFile& file, const CameraOptions& options);

/** The depths along a camera's view of the points in front of its eye: the clipping range. */
struct DepthSpan
{
  float near = std::numeric_limits<float>::max(), far = 0.f;
  /** Takes point `p` (in the graph's coordinates) into the span. */
  void add(const pcl_ribbons::Camera& camera, const Eigen::Vector3f& p);
};

/**
 * `camera` (in the graph's coordinates) as a camera file in pcl_viewer's coordinates, the
 * clipping range around the graph's valid points (or `span`), for a window of `width` x `height`
 * at `x`, `y`.
 */
CameraFile cameraFileOf(const pcl_ribbons::Camera& camera,
                        const pcl_ribbons::RibbonGraph& graph,
                        const CameraOptions& options,
                        int width,
                        int height,
                        int x = 0,
                        int y = 0);
CameraFile cameraFileOf(const pcl_ribbons::Camera& camera,
                        const DepthSpan& span,
                        const CameraOptions& options,
                        int width,
                        int height,
                        int x = 0,
                        int y = 0);

/** "X,Y,Z" as a vector, not zero; throws Failure(usage) naming `option`. */
Eigen::Vector3f parseTriple(const std::string& text, const std::string& option);

/** Parses "WxH" with each side 16 to `most` pixels; throws Failure(usage). */
std::pair<int, int> parseSize(const std::string& text, int most = 16384);

/** What silhouettes are drawn as: --contours, --fins, or by the camera (the default). */
enum class SilhouetteLines
{
  by_camera, ///< contour lines where the picture is seen from the cloud's sensor, fins otherwise
  contours,  ///< --contours
  fins       ///< --fins: the paper's fins (section 5.2)
};

/**
 * The style a picture drawn by `camera` takes: `style` with StrokeParams::contours set as `lines`
 * says. By default a scan seen from its sensor gets contour lines, which follow its outline where
 * the fins break up, and any other cloud the fins, which win on irregular sampling
 * (docs/design.md, "Contour lines").
 */
pcl_ribbons::StrokeParams drawnStyle(pcl_ribbons::StrokeParams style,
                                     SilhouetteLines lines,
                                     const CameraChoice& camera);

/** The command-line options both tools share (the pipeline's and the style's), with checks. */
struct SharedOptions
{
  PipelineOptions pipeline;
  std::string style_name = "hatching";
  bool contours = false, fins = false; ///< --contours, --fins
  SilhouetteLines lines = SilhouetteLines::by_camera;
  pcl_ribbons::StrokeParams style;
  CLI::Option* wmax = nullptr;
  CLI::Option* spacing = nullptr;
  CLI::Option* tau = nullptr;
  float azimuth = 0.f, elevation = 0.f;
  std::string fit = "bulk", camera, up;
  std::string camera_file, save_camera; ///< --camera-file, --save-camera ("" where not given)
  std::shared_ptr<const CameraFile> file; ///< --camera-file read (finish)
  /** --light AZ,EL in degrees (StrokeParams::light_azimuth_deg, light_elevation_deg). */
  std::string light;
  CLI::Option* pen = nullptr;
  std::string size;
  int max_size = 16384; ///< pixels a side (the viewer's window: 4096)

  bool viewer_ = false;

  /** Adds the options to `app`; `viewer` leaves out what only pcd_to_ribbons has. */
  void add(CLI::App& app, bool viewer);
  /** After parsing: flags into the pipeline options, style defaults, checks. Throws Failure. */
  void finish(const CLI::App& app);
  /** The camera options, with the distance of --distance (0: fit). */
  CameraOptions cameraFor(float distance) const;
};

/**
 * Parses the command line. On --help prints it and returns 0; on a parse error prints one line
 * (with the nearest known option for an unknown one) and returns the exit code; otherwise -1.
 */
int parseCommandLine(CLI::App& app, int argc, char** argv, const char* tool);

/** A validator for a finite number in [lo, hi] (or [lo, hi) with `open_high`). */
CLI::Validator finiteRange(double lo, double hi, bool open_high = false);

} // namespace ribbons_app
