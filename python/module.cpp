// The Python module pcl_ribbons: pcd_to_ribbons' stages, statistics and pictures on numpy arrays
// (docs/python.md). The options go through the tool's own command-line definitions
// (SharedOptions), so that defaults, checks and sentences are the tool's; the stages, figures and
// pictures are the tool's functions (apps/), so that results are the tool's too.
#include <algorithm>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <tuple>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <CLI/CLI.hpp>
#include <pcl/PCLPointField.h>
#include <pcl/console/print.h>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_frame.h>
#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_render.h>
#include <pcl_ribbons/ribbon_statistics.h>

#include "app_common.h"
#include "output_files.h"
#include "picture.h"

namespace py = pybind11;
namespace ra = ribbons_app;

namespace {

/**
 * What estimate(), load() and decimate() give: ribbons over a graph, the graph's rows as a
 * RibbonFrame cloud (the rows of the input for estimate()), and what the run found. The arrays
 * handed to Python point into `frames` and `rows`, and keep this object alive.
 */
struct Ribbons
{
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  ra::Ribbons ribbons;
  std::size_t points = 0, valid = 0, duplicates = 0, outliers = 0, lod_points = 0;
  int threads_used = 0;
  int lod = 0;
  pcl_ribbons::EstimationReport cautions;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  ra::Timings timings;
  py::dict parameters; ///< the options that made it (estimate()), as the stats' "parameters"
  /** Rows of the u- and the v-ribbons, back to back as the sets hold their nodes (on first use). */
  std::vector<std::int64_t> rows[2];
  bool rows_made[2] = { false, false };

  const std::shared_ptr<const pcl_ribbons::RibbonSet>& set(int d) const
  {
    return d == 0 ? ribbons.u : ribbons.v;
  }
};

using RibbonsPtr = std::shared_ptr<Ribbons>;

// --- Options: the tool's command line, fed from keywords -------------------------------------

/** The tool's options: the shared ones, and pcd_to_ribbons' own that the module takes. */
struct ToolOptions
{
  CLI::App app{ "pcl_ribbons" };
  ra::SharedOptions shared;
  std::string ribbons = "both";
  float distance = 0.f;

  ToolOptions()
  {
    shared.add(app, false);
    // As request.cpp defines them for pcd_to_ribbons.
    app.add_option("--ribbons", ribbons)->check(CLI::IsMember({ "u", "v", "both" }));
    app.add_flag("--ignore-normals");
    app.add_option("--distance", distance)->check(ra::finiteRange(0, 1e30));
  }

  /** Parses `args` (options and values, as on the command line); throws ValueError. */
  void parse(std::vector<std::string> args)
  {
    std::reverse(args.begin(), args.end()); // CLI11 takes a vector last argument first
    try {
      app.parse(args);
    } catch (const CLI::ParseError& e) {
      throw py::value_error(e.what());
    }
    ra::PipelineOptions& po = shared.pipeline;
    po.use_normals = app.count("--ignore-normals") == 0;
    po.want_u = ribbons != "v";
    po.want_v = ribbons != "u";
    shared.finish(app);
  }
};

/** A number as the user would type it for the tool: Python's own shortest form. */
std::string
text(double v)
{
  return py::str(py::float_(v));
}

/** "X,Y,Z" from three numbers, or a string as it is. */
std::string
triple(const py::handle& value, const char* name)
{
  if (py::isinstance<py::str>(value))
    return value.cast<std::string>();
  if (!py::isinstance<py::sequence>(value) || py::len(value) != 3)
    throw py::value_error(std::string(name) +
                          " must be three numbers (x, y, z) or a string X,Y,Z.");
  const py::sequence s = py::reinterpret_borrow<py::sequence>(value);
  std::string out;
  for (std::size_t i = 0; i < 3; ++i) {
    const py::object x = s[i];
    // A whole number as written (0, not 0.0), so that sentences read as the tool's.
    const bool whole = py::isinstance<py::int_>(x) && !py::isinstance<py::bool_>(x);
    out += (i ? "," : "") + (whole ? std::string(py::str(x)) : text(x.cast<double>()));
  }
  return out;
}

// --- Arrays in ---------------------------------------------------------------------------------

/** `value` as a numpy array (lists too), checked to be (n, 3) floats; n < 0: any n. */
py::array
xyzArray(const py::handle& value, const char* name, py::ssize_t n)
{
  const py::array a = py::module_::import("numpy").attr("asarray")(value);
  const py::dtype dt = a.dtype();
  const bool floats = dt.kind() == 'f' && (dt.itemsize() == 4 || dt.itemsize() == 8) &&
                      dt.attr("isnative").cast<bool>();
  std::string shape = "(";
  for (py::ssize_t d = 0; d < a.ndim(); ++d)
    shape += (d ? ", " : "") + std::to_string(a.shape(d));
  shape += a.ndim() == 1 ? ",)" : ")";
  if (a.ndim() != 2 || a.shape(1) != 3 || (n >= 0 && a.shape(0) != n))
    throw py::value_error(std::string(name) + " must be an (N, 3) array of x, y, z" +
                          (n >= 0 ? " with N = " + std::to_string(n) + ", as points" : "") +
                          "; got shape " + shape + ".");
  if (!floats)
    throw py::value_error(std::string(name) +
                          " must hold float32 or float64 numbers (in the machine's byte order); "
                          "got " +
                          py::str(py::handle(dt)).cast<std::string>() + ".");
  return a;
}

/** Element (i, c) of an (n, 3) float32 or float64 array with any strides, as double. */
double
element(const py::array& a, py::ssize_t i, py::ssize_t c)
{
  const char* p = static_cast<const char*>(a.data()) + i * a.strides(0) + c * a.strides(1);
  if (a.itemsize() == 4) {
    float f;
    std::memcpy(&f, p, sizeof f);
    return f;
  }
  double d;
  std::memcpy(&d, p, sizeof d);
  return d;
}

/**
 * The arrays as the cloud the tool reads from a file: x, y, z (float64 stays float64, so that
 * coordinates far from zero are taken relative to an origin as the tool takes a double PLY's),
 * normals and directions as float32 fields.
 */
ra::LoadedCloud
cloudOf(const py::array& points, const py::array* normals, const py::array* directions)
{
  ra::LoadedCloud c;
  c.path = "the points array";
  const bool doubles = points.itemsize() == 8;
  c.double_xyz = doubles;
  pcl::PCLPointCloud2& f = c.fields;
  const auto n = static_cast<std::size_t>(points.shape(0));
  f.height = 1;
  f.width = static_cast<std::uint32_t>(n);
  auto add = [&f](const char* name, std::uint8_t type, std::uint32_t bytes) {
    pcl::PCLPointField field;
    field.name = name;
    field.offset = f.point_step;
    field.datatype = type;
    field.count = 1;
    f.fields.push_back(field);
    f.point_step += bytes;
  };
  for (const char* name : { "x", "y", "z" })
    add(name, doubles ? pcl::PCLPointField::FLOAT64 : pcl::PCLPointField::FLOAT32, doubles ? 8 : 4);
  if (normals)
    for (const char* name : { "normal_x", "normal_y", "normal_z" })
      add(name, pcl::PCLPointField::FLOAT32, 4);
  if (directions)
    for (const char* name : { "dir_x", "dir_y", "dir_z" })
      add(name, pcl::PCLPointField::FLOAT32, 4);
  f.row_step = f.point_step * f.width;
  f.data.resize(static_cast<std::size_t>(f.row_step));
  for (std::size_t i = 0; i < n; ++i) {
    std::uint8_t* out = f.data.data() + i * f.point_step;
    const auto row = static_cast<py::ssize_t>(i);
    for (py::ssize_t a = 0; a < 3; ++a) {
      const double v = element(points, row, a);
      if (doubles)
        std::memcpy(out + 8 * a, &v, 8);
      else {
        const auto s = static_cast<float>(v);
        std::memcpy(out + 4 * a, &s, 4);
      }
    }
    std::size_t at = doubles ? 24 : 12;
    for (const py::array* extra : { normals, directions }) {
      if (!extra)
        continue;
      for (py::ssize_t a = 0; a < 3; ++a, at += 4) {
        const auto s = static_cast<float>(element(*extra, row, a));
        std::memcpy(out + at, &s, 4);
      }
    }
  }
  return c;
}

// --- Arrays out --------------------------------------------------------------------------------

/** A read-only array over memory `owner` holds; the array keeps `owner` alive. */
template<typename T>
py::array
view(const py::handle& owner,
     const void* first,
     std::vector<py::ssize_t> shape,
     std::vector<py::ssize_t> strides,
     py::dtype dt = py::dtype::of<T>())
{
  static const T none{};
  py::array a(dt, std::move(shape), std::move(strides), first ? first : &none, owner);
  a.attr("setflags")(py::arg("write") = false);
  return a;
}

/** A column of the frame rows: `n` rows of `columns` values from the member at `member`. */
template<typename T>
py::array
frameColumn(const py::handle& self,
            const Ribbons& r,
            const void* member,
            py::ssize_t columns,
            py::dtype dt = py::dtype::of<T>())
{
  const auto rows = static_cast<py::ssize_t>(r.frames.size());
  const auto stride = static_cast<py::ssize_t>(sizeof(pcl_ribbons::RibbonFrame));
  std::vector<py::ssize_t> shape{ rows }, strides{ stride };
  if (columns > 1) {
    shape.push_back(columns);
    strides.push_back(sizeof(T));
  }
  return view<T>(self, rows ? member : nullptr, shape, strides, dt);
}

/** The ribbons of one set as row numbers, one int64 array a ribbon (None without the set). */
py::object
ribbonRows(const py::handle& self, int d)
{
  Ribbons& r = self.cast<Ribbons&>();
  const std::shared_ptr<const pcl_ribbons::RibbonSet>& set = r.set(d);
  if (!set)
    return py::none();
  std::vector<std::int64_t>& rows = r.rows[d];
  if (!r.rows_made[d]) {
    const pcl_ribbons::RibbonGraph& g = *r.ribbons.graph;
    rows.resize(set->points.size());
    for (std::size_t i = 0; i < rows.size(); ++i)
      rows[i] = g.row[static_cast<std::size_t>(set->points[i])];
    r.rows_made[d] = true;
  }
  py::list out;
  for (std::size_t i = 0; i < set->size(); ++i) {
    const std::size_t first = set->offsets[i], length = set->offsets[i + 1] - first;
    out.append(view<std::int64_t>(self,
                                  rows.data() + first,
                                  { static_cast<py::ssize_t>(length) },
                                  { static_cast<py::ssize_t>(sizeof(std::int64_t)) }));
  }
  return std::move(out);
}

/** The stats' entry of one set, with the keys and in the order of pcd_to_ribbons --stats. */
py::dict
statsDict(const pcl_ribbons::RibbonStatistics& s)
{
  py::dict j;
  j["ribbons"] = s.ribbons;
  j["mean_length"] = s.mean_length;
  j["weighted_mean_length"] = s.weighted_mean_length;
  j["singleton_fraction"] = s.singleton_fraction;
  j["step_over_h_median"] = s.step_over_h_median;
  j["step_over_h_p95"] = s.step_over_h_p95;
  j["turning_angle_deg_mean"] = s.turning_angle_deg_mean;
  return j;
}

/** The report: the keys of the stats file's head (stats_report.cpp), and the cautions. */
py::dict
reportDict(const Ribbons& r)
{
  const pcl_ribbons::EstimationReport& c = r.cautions;
  py::dict j;
  j["points"] = r.points;
  j["valid_points"] = r.valid;
  j["duplicate_points"] = r.duplicates;
  j["outliers_removed"] = r.outliers;
  j["strays"] = c.strays;
  py::dict two_layers, depth_steps, input_normals, timings;
  two_layers["share"] = c.two_layer_share;
  two_layers["separation"] = c.two_layer_separation;
  j["two_layers"] = two_layers;
  depth_steps["share"] = c.depth_step_share;
  depth_steps["step"] = c.depth_step;
  depth_steps["roughness"] = c.depth_step_roughness;
  depth_steps["mended"] = c.depth_steps_mended;
  j["depth_steps"] = depth_steps;
  j["linear_neighbourhoods"] = c.linear;
  j["float_step_over_spacing"] = c.float_step;
  input_normals["opposite_pairs"] = c.normals_opposite_share;
  input_normals["signs_used"] = !c.normal_signs_dropped;
  j["input_normals"] = input_normals;
  j["origin"] = py::make_tuple(r.origin.x(), r.origin.y(), r.origin.z());
  j["threads"] = r.threads_used;
  j["lod"] = r.lod;
  if (r.lod > 0)
    j["lod_points"] = r.lod_points;
  j["parameters"] = r.parameters;
  j["cautions"] = pcl_ribbons::estimationCautions(c, pcl_ribbons::RemedyStyle::tool);
  timings["estimation"] = r.timings.estimation;
  timings["linking"] = r.timings.linking;
  timings["decimation"] = r.timings.decimation;
  j["timings_s"] = timings;
  return j;
}

/** The positions of the rows (a copy: the graph holds them by node); NaN for rows without one. */
py::array
rowPositions(const Ribbons& r)
{
  const pcl_ribbons::RibbonGraph& g = *r.ribbons.graph;
  const auto rows = static_cast<py::ssize_t>(g.rows());
  py::array_t<float> out({ rows, static_cast<py::ssize_t>(3) });
  auto o = out.mutable_unchecked<2>();
  for (py::ssize_t i = 0; i < rows; ++i) {
    const pcl_ribbons::index_t node = g.node[static_cast<std::size_t>(i)];
    for (py::ssize_t a = 0; a < 3; ++a)
      o(i, a) = node >= 0 ? g.xyz[static_cast<std::size_t>(node)][a]
                          : std::numeric_limits<float>::quiet_NaN();
  }
  return std::move(out);
}

// --- The functions -----------------------------------------------------------------------------

/** Each caution of the report as a RuntimeWarning, as the tool prints them. */
void
warnCautions(const pcl_ribbons::EstimationReport& report)
{
  for (const std::string& line :
       pcl_ribbons::estimationCautions(report, pcl_ribbons::RemedyStyle::tool))
    if (PyErr_WarnEx(PyExc_RuntimeWarning, line.c_str(), 1) != 0)
      throw py::error_already_set();
}

RibbonsPtr
estimate(const py::object& points_in,
         const py::object& normals_in,
         int k,
         int wide_k,
         double radius,
         const std::string& field,
         const py::object& viewpoint,
         long long threads,
         const py::int_& seed,
         bool one_sided_links,
         double remove_outliers,
         bool keep_strays,
         bool keep_depth_steps,
         bool ignore_normals,
         const std::string& ribbons,
         const py::object& directions_in)
{
  const py::array points = xyzArray(points_in, "points", -1);
  const py::ssize_t n = points.shape(0);
  const bool has_normals = !normals_in.is_none(), has_directions = !directions_in.is_none();
  py::array normals, directions;
  if (has_normals)
    normals = xyzArray(normals_in, "normals", n);
  if (has_directions)
    directions = xyzArray(directions_in, "directions", n);

  std::vector<std::string> args{ "-k",
                                 std::to_string(k),
                                 "--wide-k",
                                 std::to_string(wide_k),
                                 "--radius",
                                 text(radius),
                                 "--field",
                                 field,
                                 "--threads",
                                 std::to_string(threads),
                                 "--seed",
                                 py::str(py::handle(seed)).cast<std::string>(),
                                 "--remove-outliers",
                                 text(remove_outliers),
                                 "--ribbons",
                                 ribbons };
  if (!viewpoint.is_none())
    args.insert(args.end(), { "--viewpoint", triple(viewpoint, "viewpoint") });
  for (const auto& [on, flag] : { std::pair{ one_sided_links, "--one-sided-links" },
                                  std::pair{ keep_strays, "--keep-strays" },
                                  std::pair{ keep_depth_steps, "--keep-depth-steps" },
                                  std::pair{ ignore_normals, "--ignore-normals" } })
    if (on)
      args.emplace_back(flag);
  ToolOptions options;
  options.parse(args);
  const ra::PipelineOptions& po = options.shared.pipeline;

  ra::LoadedCloud cloud =
    cloudOf(points, has_normals ? &normals : nullptr, has_directions ? &directions : nullptr);
  auto r = std::make_shared<Ribbons>();
  {
    py::gil_scoped_release release;
    ra::examinePoints(cloud);
    cloud.fields.is_dense = cloud.finite == static_cast<std::size_t>(n);
    ra::current_points = static_cast<std::size_t>(n);
    ra::Progress quiet(true, false);
    ra::PipelineResult result = ra::runPipeline(cloud, po, quiet, r->timings);
    r->frames = std::move(result.frames);
    r->ribbons = std::move(result.full);
    r->points = r->frames.size();
    r->valid = result.valid;
    r->duplicates = result.duplicates;
    r->outliers = result.outliers;
    r->threads_used = result.threads_used;
    r->cautions = result.cautions;
    r->origin = result.origin;
  }
  // The estimation options of the stats' "parameters" (stats_report.cpp), by the same rules.
  py::dict& p = r->parameters;
  p["k"] = po.radius > 0.0 ? 0 : po.k;
  p["wide_k"] = po.radius > 0.0 ? 0 : po.wide_k;
  p["radius"] = po.radius;
  p["seed"] = po.seed;
  p["threads"] = po.threads;
  p["ribbons"] = options.ribbons;
  p["links"] = po.mutual_links ? "mutual" : "one-sided";
  p["viewpoint"] = po.viewpoint.empty() ? py::object(py::none()) : py::str(po.viewpoint);
  p["use_normals"] = po.use_normals;
  p["field"] = po.field;
  p["remove_outliers"] = po.remove_outliers;
  p["keep_strays"] = po.keep_strays;
  p["keep_depth_steps"] = po.keep_depth_steps;
  warnCautions(r->cautions);
  return r;
}

RibbonsPtr
load(const std::filesystem::path& file, const std::string& ribbons)
{
  const std::string path = file.string();
  ToolOptions options;
  options.parse({ "--ribbons", ribbons });
  auto r = std::make_shared<Ribbons>();
  {
    py::gil_scoped_release release;
    ra::PipelineResult result = ra::loadRibbons(path, options.shared.pipeline);
    r->ribbons = std::move(result.full);
    r->frames = pcl_ribbons::toFrameCloud(*r->ribbons.graph);
    r->points = r->frames.size();
    r->valid = result.valid;
    r->duplicates = result.duplicates;
    r->threads_used = result.threads_used;
    r->cautions = result.cautions;
    r->origin = result.origin;
  }
  return r;
}

RibbonsPtr
decimate(const RibbonsPtr& in, int levels, long long threads)
{
  if (levels < 1 || levels > 8)
    throw py::value_error("levels must be 1 to 8 (the tool's --lod); got " +
                          std::to_string(levels) + ".");
  ToolOptions options;
  options.parse({ "--threads", std::to_string(threads) });
  auto r = std::make_shared<Ribbons>();
  // The report of the ribbons decimated; the rows are the coarse points.
  r->points = in->points;
  r->valid = in->valid;
  r->duplicates = in->duplicates;
  r->outliers = in->outliers;
  r->threads_used = in->threads_used;
  r->cautions = in->cautions;
  r->origin = in->origin;
  r->timings = in->timings;
  r->parameters = py::dict(in->parameters);
  {
    py::gil_scoped_release release;
    ra::Progress quiet(true, false);
    r->ribbons =
      ra::decimate(in->ribbons, levels, options.shared.pipeline.threads, quiet, r->timings);
    r->frames = pcl_ribbons::toFrameCloud(*r->ribbons.graph);
    r->lod = in->lod + levels;
    r->lod_points = r->ribbons.graph->size();
  }
  return r;
}

py::dict
stats(const Ribbons& r)
{
  ra::RibbonFigures f;
  {
    py::gil_scoped_release release;
    f = ra::figures(r.ribbons, static_cast<pcl_ribbons::thread_count>(r.threads_used));
  }
  py::dict j;
  if (f.has_u)
    j["u"] = statsDict(f.u);
  if (f.has_v)
    j["v"] = statsDict(f.v);
  j["uv_abs_cos_mean"] = f.crossing ? py::object(py::float_(f.uv_abs_cos)) : py::none();
  return j;
}

py::array
draw(const Ribbons& r,
     const std::string& style,
     const py::object& size,
     double azimuth,
     double elevation,
     double distance,
     const std::string& fit,
     const std::string& camera,
     const py::object& up,
     const py::object& wmax,
     const py::object& tau,
     const py::object& spacing,
     const std::string& silhouettes,
     long long threads)
{
  std::string size_text;
  if (py::isinstance<py::str>(size))
    size_text = size.cast<std::string>();
  else {
    const auto wh = size.cast<std::vector<long long>>();
    if (wh.size() != 2)
      throw py::value_error("size must be (width, height) or a string WIDTHxHEIGHT.");
    size_text = std::to_string(wh[0]) + "x" + std::to_string(wh[1]);
  }
  std::vector<std::string> args{ "--style", style, "--size",    size_text,
                                 "--fit",   fit,   "--threads", std::to_string(threads) };
  // As on the command line: a turned or moved camera is a fitted one, and the camera is the
  // tool's default unless named.
  for (const auto& [value, option] : { std::pair{ azimuth, "--azimuth" },
                                       std::pair{ elevation, "--elevation" },
                                       std::pair{ distance, "--distance" } })
    if (value != 0.0)
      args.insert(args.end(), { option, text(value) });
  if (!camera.empty())
    args.insert(args.end(), { "--camera", camera });
  if (!up.is_none())
    args.insert(args.end(), { "--up", triple(up, "up") });
  for (const auto& [value, option] : { std::pair{ &wmax, "--wmax" },
                                       std::pair{ &tau, "--tau" },
                                       std::pair{ &spacing, "--spacing" } })
    if (!value->is_none())
      args.insert(args.end(), { option, text(value->cast<double>()) });
  if (silhouettes == "contours" || silhouettes == "fins")
    args.push_back("--" + silhouettes);
  else if (silhouettes != "auto")
    throw py::value_error("silhouettes must be \"auto\", \"contours\" or \"fins\", not \"" +
                          silhouettes + "\".");
  ToolOptions options;
  options.parse(args);
  const ra::SharedOptions& shared = options.shared;
  int width = 0, height = 0;
  std::tie(width, height) = ra::parseSize(shared.size, shared.max_size);
  std::string why;
  if (!pcl_ribbons::displayAvailable(&why))
    throw ra::Failure(ra::no_display, "cannot draw: " + why);

  auto image = std::make_unique<pcl_ribbons::Image>();
  {
    py::gil_scoped_release release;
    const pcl_ribbons::thread_count t = shared.pipeline.threads;
    const pcl_ribbons::StrokeSource source(r.ribbons.graph, r.ribbons.drawn(shared.style.style), t);
    ra::CameraOptions c = shared.cameraFor(options.distance);
    c.origin = r.origin;
    ra::CameraChoice choice;
    const pcl_ribbons::Camera cam = ra::pictureCamera(*r.ribbons.graph, c, width, height, &choice);
    // One picture at a time: Xlib, under VTK's window, is not made for several threads at once.
    static std::mutex rendering;
    const std::lock_guard<std::mutex> one_at_a_time(rendering);
    *image = ra::renderPicture(source, cam, ra::drawnStyle(shared.style, shared.lines, choice), t);
  }
  pcl_ribbons::Image* img = image.release();
  const py::capsule owner(img, [](void* p) { delete static_cast<pcl_ribbons::Image*>(p); });
  return py::array_t<std::uint8_t>({ static_cast<py::ssize_t>(img->height),
                                     static_cast<py::ssize_t>(img->width),
                                     static_cast<py::ssize_t>(3) },
                                   img->rgb.data(),
                                   owner);
}

void
save(const Ribbons& r, const std::filesystem::path& file)
{
  const std::string path = file.string();
  ra::OutputFiles files({});
  files.add("save", path, { ".ply", ".vtp" });
  py::gil_scoped_release release;
  try {
    const std::string tmp = files.temporaryFor(path);
    const std::string lower = [&] {
      std::string s = path;
      std::transform(
        s.begin(), s.end(), s.begin(), [](unsigned char ch) { return std::tolower(ch); });
      return s;
    }();
    if (lower.size() >= 4 && lower.compare(lower.size() - 4, 4, ".vtp") == 0)
      pcl_ribbons::saveRibbonsVTP(tmp, *r.ribbons.graph, r.ribbons.sets(), {}, r.origin);
    else
      pcl_ribbons::saveRibbonsPLY(tmp, *r.ribbons.graph, r.ribbons.sets(), r.origin);
    files.commit();
  } catch (const pcl_ribbons::RibbonFileError& e) {
    throw ra::Failure(ra::unwritable_output, files.withTargetNames(e.what()));
  }
}

/** The Python exception for a tool failure's exit code. */
PyObject*
exceptionFor(ra::Exit code)
{
  switch (code) {
    case ra::missing_input:
      return PyExc_FileNotFoundError;
    case ra::unwritable_output:
      return PyExc_OSError;
    case ra::no_display:
    case ra::internal:
      return PyExc_RuntimeError;
    case ra::out_of_memory:
      return PyExc_MemoryError;
    default: // usage, bad values, an input that is empty, unreadable or without a finite point
      return PyExc_ValueError;
  }
}

} // namespace

PYBIND11_MODULE(pcl_ribbons, m)
{
  m.doc() = "Ribbons for point clouds (Runions, Samavati, Prusinkiewicz): the stages, statistics "
            "and pictures of pcd_to_ribbons on numpy arrays. See docs/python.md.";
  m.attr("__version__") = PCL_RIBBONS_VERSION;
  // As pcd_to_ribbons: PCL's own messages stay quiet; the cautions come as RuntimeWarnings.
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);

  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p)
        std::rethrow_exception(p);
    } catch (const ra::Failure& f) {
      PyErr_SetString(exceptionFor(f.code), f.what());
    } catch (const pcl_ribbons::InvalidInputError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const pcl_ribbons::RibbonFileError& e) {
      PyErr_SetString(PyExc_OSError, e.what());
    } catch (const pcl_ribbons::RenderError& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
    } catch (const pcl::PCLException& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
    }
  });

  py::class_<Ribbons, RibbonsPtr>(m,
                                  "Ribbons",
                                  "Ribbons over a cloud: frames by row (read-only arrays over the "
                                  "library's memory), the u- and v-ribbons, the report.")
    .def_property_readonly(
      "normals",
      [](py::object self) {
        const Ribbons& r = self.cast<const Ribbons&>();
        return frameColumn<float>(self, r, r.frames.empty() ? nullptr : &r.frames[0].normal_x, 3);
      },
      "(N, 3) float32: alpha3, the unit normal of each row (NaN without a frame)")
    .def_property_readonly(
      "u",
      [](py::object self) {
        const Ribbons& r = self.cast<const Ribbons&>();
        return frameColumn<float>(self, r, r.frames.empty() ? nullptr : &r.frames[0].u_x, 3);
      },
      "(N, 3) float32: alpha1, the direction u-ribbons follow")
    .def_property_readonly(
      "v",
      [](py::object self) {
        const Ribbons& r = self.cast<const Ribbons&>();
        return frameColumn<float>(self, r, r.frames.empty() ? nullptr : &r.frames[0].v_x, 3);
      },
      "(N, 3) float32: alpha2, the direction v-ribbons follow")
    .def_property_readonly(
      "scale",
      [](py::object self) {
        const Ribbons& r = self.cast<const Ribbons&>();
        return frameColumn<float>(self, r, r.frames.empty() ? nullptr : &r.frames[0].scale, 1);
      },
      "(N,) float32: H_p, the local spacing")
    .def_property_readonly(
      "curvature",
      [](py::object self) {
        const Ribbons& r = self.cast<const Ribbons&>();
        return frameColumn<float>(self, r, r.frames.empty() ? nullptr : &r.frames[0].curvature, 1);
      },
      "(N,) float32: surface variation")
    .def_property_readonly(
      "valid",
      [](py::object self) {
        const Ribbons& r = self.cast<const Ribbons&>();
        return frameColumn<std::uint8_t>(
          self, r, r.frames.empty() ? nullptr : &r.frames[0].valid, 1, py::dtype("bool"));
      },
      "(N,) bool: rows with a frame")
    .def_property_readonly(
      "links",
      [](py::object self) {
        const Ribbons& r = self.cast<const Ribbons&>();
        return frameColumn<std::int32_t>(
          self, r, r.frames.empty() ? nullptr : &r.frames[0].left, 4);
      },
      "(N, 4) int32: the Left, Right, Up and Down rows of each row (itself where none)")
    .def_property_readonly(
      "points",
      [](const Ribbons& r) { return rowPositions(r); },
      "(N, 3) float32: the rows' positions (a copy), relative to `origin`")
    .def_property_readonly(
      "origin",
      [](const Ribbons& r) { return py::make_tuple(r.origin.x(), r.origin.y(), r.origin.z()); },
      "what the positions are relative to: (0, 0, 0), or for float64 points far from zero the "
      "first point rounded, as the tool does")
    .def_property_readonly(
      "u_ribbons",
      [](py::object self) { return ribbonRows(self, 0); },
      "the u-ribbons: a list of int64 arrays of rows, in ribbon order (None without u-ribbons)")
    .def_property_readonly(
      "v_ribbons",
      [](py::object self) { return ribbonRows(self, 1); },
      "the v-ribbons: a list of int64 arrays of rows, in ribbon order (None without v-ribbons)")
    .def_property_readonly(
      "report", &reportDict, "what the run found: the keys of the tool's --stats head, cautions")
    .def("stats", &stats, "the tool's --stats \"u\", \"v\" and \"uv_abs_cos_mean\" entries")
    .def("__len__", [](const Ribbons& r) { return r.frames.size(); })
    .def("__repr__", [](const Ribbons& r) {
      std::string s = "<pcl_ribbons.Ribbons: " + std::to_string(r.frames.size()) + " rows";
      if (r.ribbons.u)
        s += ", " + std::to_string(r.ribbons.u->size()) + " u-ribbons";
      if (r.ribbons.v)
        s += ", " + std::to_string(r.ribbons.v->size()) + " v-ribbons";
      return s + ">";
    });

  const ra::PipelineOptions po;
  m.def("estimate",
        &estimate,
        "Frames, links and ribbons of an (N, 3) float32 or float64 array of points, as "
        "pcd_to_ribbons makes them; keywords are the tool's long options (docs/python.md).",
        py::arg("points"),
        py::arg("normals") = py::none(),
        py::kw_only(),
        py::arg("k") = po.k,
        py::arg("wide_k") = po.wide_k,
        py::arg("radius") = po.radius,
        py::arg("field") = po.field,
        py::arg("viewpoint") = py::none(),
        py::arg("threads") = po.threads,
        py::arg("seed") = py::int_(po.seed),
        py::arg("one_sided_links") = false,
        py::arg("remove_outliers") = po.remove_outliers,
        py::arg("keep_strays") = po.keep_strays,
        py::arg("keep_depth_steps") = po.keep_depth_steps,
        py::arg("ignore_normals") = false,
        py::arg("ribbons") = "both",
        py::arg("directions") = py::none());
  const ra::SharedOptions so;
  m.def("draw",
        &draw,
        "The picture pcd_to_ribbons --png draws: an (H, W, 3) uint8 array, top row first. "
        "wmax, tau and spacing default by style as the tool's do.",
        py::arg("ribbons"),
        py::kw_only(),
        py::arg("style") = so.style_name,
        py::arg("size") = py::make_tuple(800, 800),
        py::arg("azimuth") = so.azimuth,
        py::arg("elevation") = so.elevation,
        py::arg("distance") = 0.0,
        py::arg("fit") = so.fit,
        py::arg("camera") = so.camera,
        py::arg("up") = py::none(),
        py::arg("wmax") = py::none(),
        py::arg("tau") = py::none(),
        py::arg("spacing") = py::none(),
        py::arg("silhouettes") = "auto",
        py::arg("threads") = po.threads);
  m.def("save",
        &save,
        "Writes the ribbons as pcd_to_ribbons -o does: .ply (reloads exactly) or .vtp (ParaView).",
        py::arg("ribbons"),
        py::arg("path"));
  m.def("load",
        &load,
        "Reads a ribbons .ply (save(), or pcd_to_ribbons -o), as --ribbons-input does.",
        py::arg("path"),
        py::kw_only(),
        py::arg("ribbons") = "both");
  m.def("decimate",
        &decimate,
        "`levels` of reverse subdivision of each set (the tool's --lod): new Ribbons whose rows "
        "are the coarse points, the u-set's and then the v-set's.",
        py::arg("ribbons"),
        py::arg("levels") = 1,
        py::kw_only(),
        py::arg("threads") = po.threads);
}
