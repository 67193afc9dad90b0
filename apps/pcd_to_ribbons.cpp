// pcd_to_ribbons: a point cloud (.pcd or .ply) in; ribbons, frames, pictures and statistics out.
//
//   pcd_to_ribbons INPUT [-o ribbons.ply|.vtp] [--frames frames.pcd] [--png picture.png]
//                  [--svg picture.svg] [--stats stats.json] [options]
//
// Run with --help for every option, its default, and the exit codes.
#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#ifdef PCL_RIBBONS_MPI
#include <mpi.h>
#endif

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <pcl/common/io.h>
#include <pcl/console/print.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>

#include <pcl_ribbons/detail/estimation_stages.h>
#include <pcl_ribbons/detail/files.h>
#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_render.h>
#include <pcl_ribbons/svg_export.h>
#include <pcl_ribbons/tiled_ribbons.h>

#include "app_common.h"
#include "input_check.h"
#include "output_files.h"

using namespace ribbons_app;

namespace {

struct Outputs
{
  std::string ribbons, frames, png, svg, stats;
};

/** What the command line asks for. */
struct Request
{
  std::string input;
  SharedOptions shared;
  std::string ribbons = "both";
  float distance = 0.f;
  bool quiet = false, verbose = false;
  Outputs out;
  int width = 800, height = 800;
  /** Tiles (docs/design.md, "Tiles"): < 0 one piece; 0 a size from `memory_gb`; > 0 the edge. */
  double tile_size = -1.0;
  double memory_gb = 0.0; ///< 0: half the memory available
  std::string temp_dir;
  /** INPUT is a ribbons PLY (`-o` of an earlier run, tiled or not): drawn as it is. */
  bool ribbons_input = false;
  /** pcd_to_ribbons_mpi: the tiles shared among processes; only rank 0 writes. */
  pcl_ribbons::TileExchange* exchange = nullptr;
  bool writes() const { return !exchange || exchange->rank() == 0; }
};

/** What a run made, for the report. */
struct Made
{
  std::size_t points = 0, valid = 0, lod_points = 0;
  std::size_t duplicates = 0; ///< rows repeating an earlier row's point (one node a point)
  std::size_t outliers = 0;   ///< rows --remove-outliers took out
  InputCautions cautions;     ///< what the estimation found wrong with the input
  int threads_used = 0;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero(); ///< the input's coordinates less the outputs'
  RibbonFigures figures;
  Timings t;
  double total = 0.0;
  std::vector<std::string> written;
};

/** The input's fields minus those the frames carry, then the frame fields. */
pcl::PCLPointCloud2
inputWithFrames(const pcl::PCLPointCloud2& input,
                const pcl::PointCloud<pcl_ribbons::RibbonFrame>& frames)
{
  pcl::PCLPointCloud2 f;
  pcl::toPCLPointCloud2(frames, f);
  f.width = input.width;
  f.height = input.height;
  pcl::PCLPointCloud2 kept;
  kept.header = input.header;
  kept.width = input.width;
  kept.height = input.height;
  kept.is_bigendian = input.is_bigendian;
  kept.is_dense = input.is_dense;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> copies; // offset in input, bytes
  for (const auto& field : input.fields) {
    bool taken = false;
    for (const auto& ff : f.fields)
      taken = taken || ff.name == field.name;
    if (taken)
      continue;
    pcl::PCLPointField k = field;
    k.offset = kept.point_step;
    const std::uint32_t bytes =
      pcl::getFieldSize(field.datatype) * std::max<std::uint32_t>(1, field.count);
    kept.fields.push_back(k);
    copies.emplace_back(field.offset, bytes);
    kept.point_step += bytes;
  }
  const std::size_t n = static_cast<std::size_t>(input.width) * input.height;
  kept.row_step = kept.point_step * kept.width;
  kept.data.resize(n * kept.point_step);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint32_t at = 0;
    for (const auto& [offset, bytes] : copies) {
      std::copy_n(
        &input.data[i * input.point_step + offset], bytes, &kept.data[i * kept.point_step + at]);
      at += bytes;
    }
  }
  pcl::PCLPointCloud2 out;
  if (!pcl::concatenateFields(kept, f, out))
    throw Failure(internal, "cannot combine the input fields with the frame fields.");
  out.is_dense = frames.is_dense && input.is_dense;
  return out;
}

/**
 * The input with the frames, VIEWPOINT kept, as a binary PCD: the cloud's fields packed point by
 * point without the padding between them, written in blocks of about 8 MB as they are packed,
 * whole or not at all (PCL's file writer maps the file and dies by SIGBUS on a full disk). Not
 * compressed: PCL's LZF took 1.4 s at a million points and saved 8%.
 */
void
writeFrames(const std::string& path, const LoadedCloud& cloud, const PipelineResult& r)
{
  const pcl::PCLPointCloud2 merged = inputWithFrames(cloud.fields, r.frames);
  std::vector<pcl::PCLPointField> fields = merged.fields;
  std::sort(
    fields.begin(), fields.end(), [](const auto& a, const auto& b) { return a.offset < b.offset; });
  std::ostringstream h;
  h << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS";
  for (const auto& f : fields)
    h << " " << f.name;
  h << "\nSIZE";
  for (const auto& f : fields)
    h << " " << pcl::getFieldSize(f.datatype);
  h << "\nTYPE";
  for (const auto& f : fields)
    h << " " << pcl::getFieldType(f.datatype);
  h << "\nCOUNT";
  for (const auto& f : fields)
    h << " " << std::max<std::uint32_t>(1, f.count);
  const Eigen::Quaternionf& q = cloud.sensor_orientation;
  // The input's x, y, z are kept as they are (not less the origin), and so is its viewpoint.
  const Eigen::Vector3f sensor = (cloud.sensor_origin.cast<double>() + cloud.origin).cast<float>();
  h.precision(std::numeric_limits<float>::max_digits10); // the viewpoint to the bit
  h << "\nWIDTH " << merged.width << "\nHEIGHT " << merged.height << "\nVIEWPOINT " << sensor.x()
    << " " << sensor.y() << " " << sensor.z() << " " << q.w() << " " << q.x() << " " << q.y() << " "
    << q.z() << "\nPOINTS " << static_cast<std::size_t>(merged.width) * merged.height
    << "\nDATA binary\n";
  pcl_ribbons::detail::AtomicFile file(path);
  file.write(h.str());
  std::vector<std::pair<std::size_t, std::size_t>> copies; // offset, bytes
  std::size_t packed = 0;
  for (const auto& f : fields) {
    const std::size_t bytes = pcl::getFieldSize(f.datatype) * std::max<std::uint32_t>(1, f.count);
    copies.emplace_back(f.offset, bytes);
    packed += bytes;
  }
  const std::size_t points = static_cast<std::size_t>(merged.width) * merged.height;
  const std::size_t per_block = std::max<std::size_t>(1, (std::size_t{ 8 } << 20) / packed);
  std::vector<std::uint8_t> block(per_block * packed);
  for (std::size_t first = 0; first < points; first += per_block) {
    const std::size_t last = std::min(points, first + per_block);
    std::uint8_t* out = block.data();
    for (std::size_t i = first; i < last; ++i) {
      const std::uint8_t* row = merged.data.data() + i * merged.point_step;
      for (const auto& [offset, bytes] : copies) {
        std::memcpy(out, row + offset, bytes);
        out += bytes;
      }
    }
    file.write(block.data(), static_cast<std::size_t>(out - block.data()));
  }
  file.commit();
}

double
seconds(const std::chrono::steady_clock::time_point& t0)
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

nlohmann::ordered_json
statsJson(const pcl_ribbons::RibbonStatistics& s)
{
  nlohmann::ordered_json j;
  j["ribbons"] = s.ribbons;
  j["mean_length"] = s.mean_length;
  j["weighted_mean_length"] = s.weighted_mean_length;
  j["singleton_fraction"] = s.singleton_fraction;
  j["step_over_h_median"] = s.step_over_h_median;
  j["step_over_h_p95"] = s.step_over_h_p95;
  j["turning_angle_deg_mean"] = s.turning_angle_deg_mean;
  return j;
}

/** Every option that changes a result, so that a run can be repeated from its stats. */
nlohmann::ordered_json
parametersJson(const Request& q)
{
  const PipelineOptions& po = q.shared.pipeline;
  nlohmann::ordered_json p;
  p["k"] = po.radius > 0.0 ? 0 : po.k;
  p["wide_k"] = po.radius > 0.0 ? 0 : po.wide_k;
  p["radius"] = po.radius;
  p["seed"] = po.seed;
  p["threads"] = po.threads;
  p["ribbons"] = q.ribbons;
  p["links"] = po.mutual_links ? "mutual" : "one-sided";
  p["viewpoint"] = po.viewpoint.empty() ? nullptr : nlohmann::ordered_json(po.viewpoint);
  p["use_normals"] = po.use_normals;
  p["field"] = po.field;
  p["remove_outliers"] = po.remove_outliers;
  p["keep_strays"] = po.keep_strays;
  p["keep_depth_steps"] = po.keep_depth_steps;
  p["lod"] = po.lod;
  p["style"] = q.shared.style_name;
  p["wmax"] = q.shared.style.wmax;
  p["tau"] = q.shared.style.tau;
  p["spacing"] = q.shared.style.spacing;
  p["size"] = std::to_string(q.width) + "x" + std::to_string(q.height);
  p["azimuth"] = q.shared.azimuth;
  p["elevation"] = q.shared.elevation;
  p["distance"] = q.distance;
  p["fit"] = q.shared.fit;
  p["camera"] = q.shared.camera;
  p["up"] = q.shared.up.empty() ? nullptr : nlohmann::ordered_json(q.shared.up);
  return p;
}

/** The stats file's head: version, input, parameters, points, the sets' figures, lod. */
nlohmann::ordered_json
statsHead(const Request& q, const Made& m, nlohmann::ordered_json parameters)
{
  const RibbonFigures& f = m.figures;
  nlohmann::ordered_json j;
  j["version"] = PCL_RIBBONS_VERSION;
  j["input"] = { { "path", q.input }, { "points", m.points } };
  j["parameters"] = std::move(parameters);
  j["points"] = m.points;
  j["valid_points"] = m.valid;
  j["duplicate_points"] = m.duplicates;
  j["outliers_removed"] = m.outliers;
  // Points far off the surface their neighbours sample: no frame (RibbonEstimation's strays).
  j["strays"] = m.cautions.strays;
  // Neighbourhoods holding two surfaces a little apart (getTwoLayerShare).
  j["two_layers"] = { { "share", m.cautions.two_layers },
                      { "separation", m.cautions.two_layer_separation } };
  // Depth quantised in steps along the sensor's axis (getDepthStepShare): the share of terraced
  // neighbourhoods, their median step over H_p and roughness (detail::depth_step_roughness), the
  // points whose frames were mended.
  j["depth_steps"] = { { "share", m.cautions.depth_step_share },
                       { "step", m.cautions.depth_step },
                       { "roughness", m.cautions.depth_step_roughness },
                       { "mended", m.cautions.depth_step_mended } };
  // Points whose frame's neighbourhood lies along one line even over the wide one (scan lines
  // farther apart than it reaches): their normals are the noise's.
  j["linear_neighbourhoods"] = m.cautions.linear;
  // A float's step at the largest coordinate over the median H_p: from 0.25 up the positions
  // were rounded to a lattice a good part of their spacing wide when stored as float.
  j["float_step_over_spacing"] = m.cautions.float_step;
  // The input normals (if any): the share of neighbouring pairs facing opposite ways, and whether
  // their signs were therefore not used (turned towards a viewpoint, or at random).
  j["input_normals"] = { { "opposite_pairs", m.cautions.normals_opposite },
                         { "signs_used", !m.cautions.normal_signs_dropped } };
  // What the outputs' coordinates are relative to (x, y, z stored as double far from zero keep
  // their precision as floats): the input's own are theirs plus this.
  j["origin"] = { m.origin.x(), m.origin.y(), m.origin.z() };
  j["threads"] = m.threads_used;
  if (f.has_u)
    j["u"] = statsJson(f.u);
  if (f.has_v)
    j["v"] = statsJson(f.v);
  j["uv_abs_cos_mean"] = f.crossing ? nlohmann::ordered_json(f.uv_abs_cos) : nullptr;
  j["lod"] = q.shared.pipeline.lod;
  if (q.shared.pipeline.lod > 0)
    j["lod_points"] = m.lod_points;
  return j;
}

/**
 * Every second of the run: the stages, the statistics (the figures and the file), and what none
 * of them covers (`other`), so that `total` is their sum.
 */
nlohmann::ordered_json
timingsJson(const Timings& t, double statistics, double total)
{
  const double staged =
    t.load + t.estimation + t.linking + t.decimation + t.rendering + t.writing + statistics;
  nlohmann::ordered_json timings;
  timings["load"] = t.load;
  timings["estimation"] = t.estimation;
  timings["linking"] = t.linking;
  timings["decimation"] = t.decimation;
  timings["rendering"] = t.rendering;
  timings["writing"] = t.writing;
  timings["statistics"] = statistics;
  timings["other"] = std::max(0.0, total - staged);
  timings["total"] = std::max(total, staged);
  return timings;
}

bool
endsWith(const std::string& s, const std::string& tail)
{
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

/** Parses and checks the command line; returns -1 to go on, or the exit code. */
int
parse(int argc, char** argv, Request& q, OutputFiles& files)
{
  CLI::App app{ "pcd_to_ribbons: turns a point cloud (.pcd or .ply; a mesh's vertices count as a "
                "cloud) into ribbons (Runions, Samavati, Prusinkiewicz), and draws them.\n" };
  app.add_option("INPUT", q.input, "the cloud, .pcd or .ply")->required();
  q.shared.add(app, false);
  app
    .add_option("--lod",
                q.shared.pipeline.lod,
                "levels of reverse subdivision applied to the ribbons before drawing and writing; "
                "each set gives a cloud of its own (--frames stays at full resolution)")
    ->check(CLI::Range(0, 8))
    ->capture_default_str();
  app
    .add_option("--ribbons",
                q.ribbons,
                "which ribbons to make and write (hatching draws v, or u where there is no v; "
                "cross draws both)")
    ->check(CLI::IsMember({ "u", "v", "both" }))
    ->capture_default_str();
  app.add_flag("--ignore-normals", "ignore normal_x/y/z fields of the input (default: use them)");
  app.add_option("--distance", q.distance, "camera distance, 0 = fit the cloud")
    ->check(finiteRange(0, 1e30))
    ->capture_default_str();
  app.add_option(
    "-o,--output", q.out.ribbons, "write the ribbons: .ply (reloadable) or .vtp (ParaView)");
  app.add_option("--frames", q.out.frames, "write the input with the frame fields added, .pcd");
  app.add_option("--png", q.out.png, "write a picture, .png (needs an X display; use xvfb-run)");
  app.add_option("--svg", q.out.svg, "write the visible strokes as vector paths, .svg");
  app.add_option("--stats", q.out.stats, "write ribbon statistics, parameters and timings, .json");
  app
    .add_option("--tile-size",
                q.tile_size,
                "cut the cloud into cubic tiles this wide (in its units), estimated one after "
                "the other in bounded memory; 0 = a size from --memory (docs/design.md, "
                "\"Tiles\"); default: one piece")
    ->check(finiteRange(0, 1e30));
  app
    .add_option("--memory",
                q.memory_gb,
                "GB the tiled run may use to choose --tile-size 0 (default: half the memory "
                "available)")
    ->check(finiteRange(0.01, 1e6));
  app.add_option("--temp-dir",
                 q.temp_dir,
                 "where a tiled run keeps its temporary files (default: $TMPDIR or /tmp)");
  app.add_flag("--ribbons-input",
               q.ribbons_input,
               "INPUT is a ribbons .ply written by -o (a tiled run's too): its ribbons are drawn, "
               "decimated, written and measured as they are, without estimating again");
  app.add_flag("-q,--quiet", q.quiet, "print nothing but errors");
  app.add_flag("-v,--verbose", q.verbose, "print more about each stage");
  app.footer("Exit codes: 0 done; 2 bad usage; 3 no such input; 4 unreadable or corrupt input; "
             "5 unknown input extension; 6 empty cloud; 7 no finite point or no frame; 8 bad -k or "
             "--radius; 9 --wmax or --tau out of range; 10 an output cannot be written; 11 no "
             "display for --png; 12 an unexpected failure; 13 not enough memory.");
  const int code = parseCommandLine(app, argc, argv, "pcd_to_ribbons");
  if (code >= 0)
    return code;
  PipelineOptions& po = q.shared.pipeline;
  po.use_normals = app.count("--ignore-normals") == 0;
  po.want_u = q.ribbons != "v";
  po.want_v = q.ribbons != "u";
  q.shared.finish(app);
  std::tie(q.width, q.height) = parseSize(q.shared.size, q.shared.max_size);
  files.setInputs({ q.input });
  if (!q.out.ribbons.empty())
    files.add("-o", q.out.ribbons, { ".ply", ".vtp" });
  if (!q.out.frames.empty())
    files.add("--frames", q.out.frames, { ".pcd" });
  if (!q.out.png.empty())
    files.add("--png", q.out.png, { ".png" });
  if (!q.out.svg.empty())
    files.add("--svg", q.out.svg, { ".svg" });
  if (!q.out.stats.empty())
    files.add("--stats", q.out.stats, { ".json" });
  if (q.ribbons_input) {
    if (!q.out.frames.empty())
      throw Failure(
        usage,
        "--frames writes the input cloud with its frames; with --ribbons-input there is "
        "no input cloud (the ribbons file holds the frames: -o writes it again).");
    if (q.tile_size >= 0.0)
      throw Failure(usage,
                    "--ribbons-input draws ribbons made already: --tile-size has nothing to "
                    "cut.");
    refuseOutliersWithRibbonsInput(q.shared.pipeline);
    requireRibbonsPly(q.input);
  }
  if (q.tile_size >= 0.0) {
    const char* refused = !q.out.png.empty()         ? "--png"
                          : !q.out.svg.empty()       ? "--svg"
                          : !q.out.frames.empty()    ? "--frames"
                          : po.lod > 0               ? "--lod"
                          : po.radius > 0.0          ? "--radius"
                          : po.field != "paper"      ? "--field"
                          : po.remove_outliers > 0.0 ? "--remove-outliers"
                                                     : nullptr;
    if (refused)
      throw Failure(usage,
                    std::string(refused) +
                      " needs the whole cloud in memory: a tiled run (--tile-size) makes frames, "
                      "links and ribbons and writes the ribbons (-o, .ply) and --stats only.");
    if (!q.out.ribbons.empty() && !endsWith(q.out.ribbons, ".ply") &&
        !endsWith(q.out.ribbons, ".PLY"))
      throw Failure(usage,
                    "a tiled run (--tile-size) writes its ribbons as .ply only, not " +
                      q.out.ribbons + ".");
  }
  std::string why;
  if (!q.out.png.empty() && !pcl_ribbons::displayAvailable(&why))
    throw Failure(no_display, "cannot write --png " + q.out.png + ": " + why);
  return -1;
}

/** A source whose read failures are the input's (exit 4), not an output's. */
class InputSource : public pcl_ribbons::PointSource
{
public:
  InputSource(pcl_ribbons::PointSource& s)
    : s_(s)
  {
  }
  std::uint64_t rows() const override { return s_.rows(); }
  void rewind() override
  {
    guard([&] { s_.rewind(); });
  }
  std::size_t read(float* xyz, std::size_t max) override
  {
    std::size_t n = 0;
    guard([&] { n = s_.read(xyz, max); });
    return n;
  }
  Eigen::Vector3f sensorOrigin() const override { return s_.sensorOrigin(); }
  Eigen::Vector3f sensorAxis() const override { return s_.sensorAxis(); }
  Eigen::Vector3d origin() const override { return s_.origin(); }

private:
  template<class F>
  void guard(F f)
  {
    try {
      f();
    } catch (const pcl_ribbons::RibbonFileError& e) {
      throw Failure(unreadable_input, e.what());
    }
  }
  pcl_ribbons::PointSource& s_;
};

/** Half of MemAvailable (or of the machine's memory). */
double
defaultMemoryBytes()
{
  std::ifstream meminfo("/proc/meminfo");
  std::string key, unit;
  double kb = 0;
  while (meminfo >> key >> kb >> unit)
    if (key == "MemAvailable:")
      return 0.5 * kb * 1024.0;
  return 0.5 * static_cast<double>(::sysconf(_SC_PHYS_PAGES)) * ::sysconf(_SC_PAGESIZE);
}

/** computeTiledRibbons, its refusals turned into the tool's exit codes. */
pcl_ribbons::TiledResult
computeTiled(pcl_ribbons::PointSource& source,
             const pcl_ribbons::TiledParams& p,
             pcl_ribbons::TiledRibbonWriter& writer,
             const std::string& input)
{
  try {
    return pcl_ribbons::computeTiledRibbons(source, p, writer);
  } catch (const pcl_ribbons::InvalidInputError& e) {
    const std::string what = e.what();
    if (what.find("no finite point") != std::string::npos)
      throw Failure(no_finite_point, input + " holds no finite point.");
    throw Failure(usage, what); // a tile size that cuts the cloud into too many tiles
  }
}

/** The tiled run (docs/design.md, "Tiles"): ribbons PLY and statistics, in bounded memory. */
Made
runTiled(const Request& q, OutputFiles& files)
{
  const auto t_start = std::chrono::steady_clock::now();
  Made m;
  Timings& t = m.t;
  Progress progress(q.quiet, q.verbose);
  const PipelineOptions& po = q.shared.pipeline;
  checkInput(q.input);
  std::unique_ptr<pcl_ribbons::PointSource> file_source;
  LoadedCloud whole; // ASCII files are loaded whole
  try {
    if (pcl_ribbons::FilePointSource::canRead(q.input))
      file_source = std::make_unique<pcl_ribbons::FilePointSource>(q.input);
    else {
      progress.stage("reading " + q.input + " (whole: not a binary file)");
      auto t0 = std::chrono::steady_clock::now();
      whole = loadCloud(q.input);
      t.load = seconds(t0);
      progress.done();
      // The source finds the same origin itself, and takes the sensor in the input's coordinates.
      file_source = std::make_unique<pcl_ribbons::CloudPointSource>(
        whole.fields,
        (whole.sensor_origin.cast<double>() + whole.origin).cast<float>(),
        whole.sensor_orientation * Eigen::Vector3f::UnitZ());
    }
  } catch (const pcl_ribbons::RibbonFileError& e) {
    throw Failure(unreadable_input, e.what());
  }
  InputSource source(*file_source);
  pcl_ribbons::TiledParams p;
  p.k = po.k;
  p.wide_k = po.wide_k;
  p.links.seed = po.seed;
  p.links.mutual_links = po.mutual_links;
  p.linker.seed = po.seed;
  p.want_u = po.want_u;
  p.want_v = po.want_v;
  p.threads = po.threads;
  p.reject_strays = !po.keep_strays;
  p.mend_depth_steps = !po.keep_depth_steps;
  p.orient = !po.viewpoint.empty();
  p.sensor_viewpoint = po.viewpoint == "sensor";
  if (p.orient && !p.sensor_viewpoint) // relative to the origin, as the rows are
    p.viewpoint = (parseViewpoint(po.viewpoint).cast<double>() - source.origin()).cast<float>();
  const char* tmp = std::getenv("TMPDIR");
  p.work_dir = !q.temp_dir.empty() ? q.temp_dir : tmp && *tmp ? tmp : "/tmp";
  double tile = q.tile_size;
  pcl_ribbons::SourceBounds bounds; // the automatic size's first pass, the tiled run's too
  if (tile == 0.0) {
    progress.stage("choosing the tile size");
    const auto t0 = std::chrono::steady_clock::now();
    const double memory = q.memory_gb > 0 ? q.memory_gb * 1e9 : defaultMemoryBytes();
    tile = pcl_ribbons::automaticTileSize(source, memory, bounds);
    p.bounds = &bounds;
    t.load += seconds(t0); // two reads of the input, one of them the tiled run's first
    if (tile == 0.0)
      throw Failure(no_finite_point, q.input + " holds no finite point.");
    progress.done();
  }
  p.tile_size = tile;
  p.exchange = q.exchange;
  std::string shown;
  p.progress = [&](const std::string& stage, double) {
    if (stage == shown)
      return;
    if (!shown.empty())
      progress.done();
    shown = stage;
    progress.stage(stage);
  };
  pcl_ribbons::TiledResult r;
  if (!q.out.ribbons.empty() && q.writes()) {
    // The temporary is made when the rows come, after every tile: a run stopped before (a rank
    // that dies and takes the others with it) leaves no file at all.
    struct LateWriter : pcl_ribbons::TiledRibbonWriter
    {
      OutputFiles& files;
      const std::string& path;
      Eigen::Vector3d origin;
      std::unique_ptr<pcl_ribbons::RibbonPlyWriter> w;
      LateWriter(OutputFiles& f, const std::string& p, const Eigen::Vector3d& o)
        : files(f)
        , path(p)
        , origin(o)
      {
      }
      void begin(std::uint64_t rows, std::uint64_t ribbons) override
      {
        w = std::make_unique<pcl_ribbons::RibbonPlyWriter>(files.temporaryFor(path), origin);
        w->begin(rows, ribbons);
      }
      void frames(const pcl_ribbons::FrameRow* f, std::size_t n) override { w->frames(f, n); }
      void ribbon(pcl_ribbons::RibbonDirection d,
                  const pcl_ribbons::index_t* rib,
                  std::size_t n) override
      {
        w->ribbon(d, rib, n);
      }
      void commit() override { w->commit(); }
    } writer(files, q.out.ribbons, source.origin());
    r = computeTiled(source, p, writer, q.input);
  }
  else {
    struct Nothing : pcl_ribbons::TiledRibbonWriter
    {
      void begin(std::uint64_t, std::uint64_t) override {}
      void frames(const pcl_ribbons::FrameRow*, std::size_t) override {}
      void ribbon(pcl_ribbons::RibbonDirection, const pcl_ribbons::index_t*, std::size_t) override
      {
      }
      void commit() override {}
    } nothing;
    r = computeTiled(source, p, nothing, q.input);
  }
  if (!shown.empty())
    progress.done();
  if (!q.writes())
    return m; // rank 0 writes and reports
  if (r.valid == 0)
    throw Failure(no_finite_point,
                  "no point has a frame: the cloud is degenerate (all points identical or on one "
                  "line) or too sparse for k = " +
                    std::to_string(po.k) + ".");
  t.load += r.seconds_binning;
  t.estimation = r.seconds_estimation;
  t.linking = r.seconds_linking;
  t.writing = r.seconds_writing;
  m.points = r.rows;
  m.origin = source.origin();
  m.valid = r.valid;
  m.duplicates = r.duplicates;
  m.cautions.linear = r.linear_points;
  m.cautions.strays = r.strays;
  m.cautions.two_layers = r.two_layer_share;
  m.cautions.two_layer_separation = r.two_layer_separation;
  m.cautions.depth_step_share = r.depth_step_share;
  m.cautions.depth_step = r.depth_step;
  m.cautions.depth_step_roughness = r.depth_step_roughness;
  m.cautions.depth_step_mended = r.depth_steps_mended;
  m.cautions.framed = r.valid - std::min(r.valid, r.duplicates);
  m.cautions.searched = searchedNeighbours(po);
  m.cautions.float_step = r.float_step_over_spacing;
  m.threads_used = pcl_ribbons::detail::resolveThreadCount(po.threads);
  RibbonFigures& f = m.figures;
  f.has_u = r.has_u;
  f.has_v = r.has_v;
  f.u = r.u;
  f.v = r.v;
  f.crossing = r.has_u && r.has_v;
  f.uv_abs_cos = r.uv_abs_cos;
  progress.detail(std::to_string(r.tiles) + " tiles of " + std::to_string(tile) + ", " +
                  std::to_string(r.halo_points) + " halo points, " +
                  std::to_string(r.cross_tile_links) + " links across tiles");
  const auto t0 = std::chrono::steady_clock::now();
  if (!q.out.stats.empty()) {
    nlohmann::ordered_json params = parametersJson(q);
    params["tile_size"] = tile;
    nlohmann::ordered_json j = statsHead(q, m, std::move(params));
    j["tiles"] = { { "tiles", r.tiles },
                   { "halo_points", r.halo_points },
                   { "halo_widenings", r.halo_widenings },
                   { "claimed_links", r.claimed_links },
                   { "cross_tile_links", r.cross_tile_links },
                   { "inexact_points", r.inexact_points },
                   { "links_to_strays", r.links_to_strays } };
    j["timings_s"] = timingsJson(t, seconds(t0), seconds(t_start));
    pcl_ribbons::detail::writeFileAtomically(files.temporaryFor(q.out.stats), j.dump(2) + "\n");
  }
  m.written = files.commit();
  m.total = seconds(t_start);
  return m;
}

/**
 * Reads, estimates, links, decimates, draws and writes; every output goes to its temporary in
 * `files`, and all are put in place at the end.
 */
[[maybe_unused]] Made
run(const Request& q, OutputFiles& files)
{
  const auto t_start = std::chrono::steady_clock::now();
  Made m;
  Timings& t = m.t;
  Progress progress(q.quiet, q.verbose);
  progress.stage("reading " + q.input);
  auto t0 = std::chrono::steady_clock::now();
  LoadedCloud cloud;
  PipelineResult full;
  const PipelineOptions& po = q.shared.pipeline;
  if (q.ribbons_input) {
    full = loadRibbons(q.input, po);
    t.load = seconds(t0);
    progress.done();
  }
  else {
    cloud = loadCloud(q.input);
    t.load = seconds(t0);
    progress.done();
    progress.detail(std::to_string(cloud.fields.width * cloud.fields.height) + " points, " +
                    std::to_string(cloud.finite) + " finite" +
                    (cloud.has_normals ? ", with normals" : ""));
    full = runPipeline(cloud, po, progress, t);
  }
  const Ribbons r = po.lod > 0 ? decimate(full.full, po.lod, po.threads, progress, t) : full.full;
  m.points = q.ribbons_input ? full.full.graph->rows() : full.frames.size();
  m.valid = full.valid;
  m.duplicates = full.duplicates;
  m.cautions = full.cautions;
  m.outliers = full.outliers;
  m.threads_used = full.threads_used;
  m.origin = full.origin;
  m.lod_points = r.graph->size();

  t0 = std::chrono::steady_clock::now();
  if (!q.out.ribbons.empty()) {
    progress.stage("writing " + q.out.ribbons);
    if (endsWith(q.out.ribbons, ".vtp") || endsWith(q.out.ribbons, ".VTP"))
      pcl_ribbons::saveRibbonsVTP(files.temporaryFor(q.out.ribbons),
                                  *r.graph,
                                  r.sets(),
                                  po.lod == 0 ? inputColours(cloud) : std::vector<std::uint8_t>{},
                                  full.origin);
    else
      pcl_ribbons::saveRibbonsPLY(
        files.temporaryFor(q.out.ribbons), *r.graph, r.sets(), full.origin);
    progress.done();
  }
  if (!q.out.frames.empty()) {
    progress.stage("writing " + q.out.frames);
    writeFrames(files.temporaryFor(q.out.frames), cloud, full);
    progress.done();
  }
  t.writing += seconds(t0);

  if (!q.out.png.empty() || !q.out.svg.empty()) {
    progress.stage("drawing");
    t0 = std::chrono::steady_clock::now();
    const pcl_ribbons::StrokeParams& style = q.shared.style;
    const pcl_ribbons::StrokeSource source(r.graph, r.drawn(style.style), po.threads);
    pcl_ribbons::Camera camera = fittedCamera(
      *r.graph,
      [&] {
        CameraOptions c = q.shared.cameraFor(q.distance);
        c.origin = full.origin;
        return c;
      }(),
      static_cast<float>(q.width) / static_cast<float>(q.height));
    camera.width_px = q.width;
    camera.height_px = q.height;
    if (!q.out.png.empty()) {
      pcl_ribbons::StrokeGeometry geometry;
      pcl_ribbons::buildStrokes(source, camera, style, geometry, po.threads);
      geometry.scratch.release(); // one picture: its working buffers are not kept for a redraw
      pcl_ribbons::RenderOptions ro;
      ro.width = q.width;
      ro.height = q.height;
      ro.lit = style.style == pcl_ribbons::StrokeStyle::shaded;
      const Eigen::Vector3f ink =
        ro.lit ? Eigen::Vector3f(0.55f, 0.6f, 0.7f) : Eigen::Vector3f::Zero();
      pcl_ribbons::savePNG(files.temporaryFor(q.out.png),
                           pcl_ribbons::renderImage({ { &geometry, ink } }, camera, ro));
    }
    if (!q.out.svg.empty()) {
      pcl_ribbons::SvgOptions so;
      so.width = q.width;
      so.height = q.height;
      pcl_ribbons::saveSVG(files.temporaryFor(q.out.svg), source, camera, style, so);
    }
    t.rendering = seconds(t0);
    progress.done();
  }

  t0 = std::chrono::steady_clock::now();
  m.figures = figures(r);
  if (!q.out.stats.empty()) {
    nlohmann::ordered_json j = statsHead(q, m, parametersJson(q));
    j["timings_s"] = timingsJson(t, seconds(t0), seconds(t_start));
    pcl_ribbons::detail::writeFileAtomically(files.temporaryFor(q.out.stats), j.dump(2) + "\n");
  }
  m.written = files.commit();
  m.total = seconds(t_start);
  return m;
}

/** The summary on stdout. */
void
report(const Request& q, const Made& m)
{
  if (q.quiet)
    return;
  const RibbonFigures& f = m.figures;
  std::printf("%s: %zu points, %zu with a frame, %d threads\n",
              q.input.c_str(),
              m.points,
              m.valid,
              m.threads_used);
  if (q.shared.pipeline.lod > 0)
    std::printf("  after %d level(s) of reverse subdivision: %s%s%s\n",
                q.shared.pipeline.lod,
                f.has_u ? ("u-ribbons on " + std::to_string(f.u.points) + " points").c_str() : "",
                f.has_u && f.has_v ? ", " : "",
                f.has_v ? ("v-ribbons on " + std::to_string(f.v.points) + " points").c_str() : "");
  if (f.has_u)
    std::printf("  u: %zu ribbons, mean length %.1f, weighted mean length %.1f\n",
                f.u.ribbons,
                f.u.mean_length,
                f.u.weighted_mean_length);
  if (f.has_v)
    std::printf("  v: %zu ribbons, mean length %.1f, weighted mean length %.1f\n",
                f.v.ribbons,
                f.v.mean_length,
                f.v.weighted_mean_length);
  std::printf("  time: read %.2f s, estimation %.2f s, linking %.2f s, decimation %.2f s, "
              "drawing %.2f s, total %.2f s\n",
              m.t.load,
              m.t.estimation,
              m.t.linking,
              m.t.decimation,
              m.t.rendering,
              m.total);
  if (m.outliers > 0)
    std::printf("  %zu outliers taken out (--remove-outliers): no frame\n", m.outliers);
  if (m.duplicates > 0)
    std::printf("  %zu rows repeat an earlier row's point (counted once; they take its frame)\n",
                m.duplicates);
  for (const std::string& line : inputCautions(m.cautions))
    std::printf("  %s\n", line.c_str());
  if (m.origin != Eigen::Vector3d::Zero())
    std::printf("  coordinates relative to the origin %.17g %.17g %.17g (the input's are far from "
                "zero, stored as double: add it back for them)\n",
                m.origin.x(),
                m.origin.y(),
                m.origin.z());
  for (const auto& p : m.written)
    std::printf("  wrote %s\n", p.c_str());
}

} // namespace

#ifdef PCL_RIBBONS_MPI
/** The tiles of a round shared over MPI_COMM_WORLD, in pieces that MPI's int counts can take. */
class MpiExchange : public pcl_ribbons::TileExchange
{
public:
  MpiExchange()
  {
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
  }
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  std::vector<char> allGather(const std::vector<char>& mine) override
  {
    // For the tests: a rank that dies after its first round, while the others wait for it.
    static const char* fail = std::getenv("PCL_RIBBONS_MPI_TEST_FAIL_RANK");
    if (fail && std::atoi(fail) == rank_ && ++rounds_ == 2)
      throw Failure(internal,
                    "this rank was told to fail in its second round "
                    "(PCL_RIBBONS_MPI_TEST_FAIL_RANK).");
    std::uint64_t n = mine.size();
    std::vector<std::uint64_t> sizes(static_cast<std::size_t>(size_));
    MPI_Allgather(&n, 1, MPI_UINT64_T, sizes.data(), 1, MPI_UINT64_T, MPI_COMM_WORLD);
    std::vector<std::uint64_t> offset(sizes.size() + 1, 0);
    for (std::size_t r = 0; r < sizes.size(); ++r)
      offset[r + 1] = offset[r] + sizes[r];
    std::vector<char> all(offset.back());
    const std::uint64_t piece = (std::uint64_t{ 1 } << 30) / static_cast<std::uint64_t>(size_);
    std::vector<int> counts(sizes.size()), displs(sizes.size());
    std::vector<char> buffer;
    for (std::uint64_t done = 0;; done += piece) {
      int total = 0;
      for (std::size_t r = 0; r < sizes.size(); ++r) {
        counts[r] = static_cast<int>(std::min(piece, sizes[r] > done ? sizes[r] - done : 0));
        displs[r] = total;
        total += counts[r];
      }
      if (total == 0)
        break;
      buffer.resize(static_cast<std::size_t>(total));
      MPI_Allgatherv(mine.data() + std::min<std::uint64_t>(done, n),
                     counts[static_cast<std::size_t>(rank_)],
                     MPI_BYTE,
                     buffer.data(),
                     counts.data(),
                     displs.data(),
                     MPI_BYTE,
                     MPI_COMM_WORLD);
      for (std::size_t r = 0; r < sizes.size(); ++r)
        std::memcpy(all.data() + offset[r] + done,
                    buffer.data() + displs[r],
                    static_cast<std::size_t>(counts[r]));
    }
    return all;
  }

private:
  int rank_ = 0, size_ = 1;
  int rounds_ = 0;
};

int
main(int argc, char** argv)
{
  MPI_Init(&argc, &argv);
  MpiExchange exchange;
  Request q;
  q.exchange = &exchange;
  const std::string name = exchange.rank() == 0
                             ? "pcd_to_ribbons_mpi"
                             : "pcd_to_ribbons_mpi (rank " + std::to_string(exchange.rank()) + ")";
  OutputFiles files({});
  // Every rank parses the same line: only rank 0 says what is wrong with it.
  int saved_err = -1;
  if (exchange.rank() != 0) {
    std::fflush(stderr);
    saved_err = ::dup(STDERR_FILENO);
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, STDERR_FILENO);
    ::close(null);
  }
  const int parsed = runTool(name.c_str(), [&] { return parse(argc, argv, q, files); });
  if (saved_err >= 0) {
    std::fflush(stderr);
    ::dup2(saved_err, STDERR_FILENO);
    ::close(saved_err);
  }
  if (parsed >= 0) {
    MPI_Finalize();
    return parsed;
  }
  if (q.tile_size < 0.0)
    q.tile_size = 0.0; // tiles are the point of this tool: sized from --memory
  if (exchange.rank() != 0)
    q.quiet = true;
  const int code = runTool(name.c_str(), [&] {
    pcl::console::setVerbosityLevel(q.verbose ? pcl::console::L_WARN : pcl::console::L_ALWAYS);
    try {
      const Made m = runTiled(q, files);
      if (q.writes())
        report(q, m);
    } catch (const pcl_ribbons::RibbonFileError& e) {
      throw Failure(unwritable_output, files.withTargetNames(e.what()));
    }
    return static_cast<int>(ok);
  });
  if (code != 0) {
    // The others wait in a collective call: stop them all, with this rank's code.
    std::fprintf(stderr, "%s: stopping every rank.\n", name.c_str());
    std::fflush(stderr);
    MPI_Abort(MPI_COMM_WORLD, code);
  }
  MPI_Finalize();
  return 0;
}
#else
int
main(int argc, char** argv)
{
  Request q;
  OutputFiles files({});
  // Whatever fails, the temporaries go (OutputFiles' destructor) and older files stay.
  return runTool("pcd_to_ribbons", [&] {
    const int code = parse(argc, argv, q, files);
    if (code >= 0)
      return code;
    pcl::console::setVerbosityLevel(q.verbose ? pcl::console::L_WARN : pcl::console::L_ALWAYS);
    try {
      report(q, q.tile_size >= 0.0 ? runTiled(q, files) : run(q, files));
    } catch (const pcl_ribbons::RibbonFileError& e) {
      // A file that could not be written is named as the user named it, not by its temporary.
      throw Failure(unwritable_output, files.withTargetNames(e.what()));
    }
    return static_cast<int>(ok);
  });
}
#endif
