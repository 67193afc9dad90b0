// Loading the input: a cloud (.pcd or .ply) checked and read, or a ribbons PLY as a result.
#include "app_common.h"
#include "app_internal.h"
#include "input_check.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

#include <sys/stat.h>
#include <unistd.h>

#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_statistics.h>
#include <pcl_ribbons/tiled_ribbons.h>

namespace ribbons_app {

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

namespace {

/** As readAsDouble, as a float (the same as the stored value cast to float directly). */
float
readAsFloat(const pcl::PCLPointCloud2& c, std::size_t point, const pcl::PCLPointField& f)
{
  return static_cast<float>(readAsDouble(c, point, f));
}

} // namespace

HeaderFacts
checkInput(const std::string& path)
{
  struct stat st;
  if (::stat(path.c_str(), &st) != 0)
    throw Failure(missing_input, "cannot read " + path + ": there is no such file.");
  if (S_ISDIR(st.st_mode))
    throw Failure(missing_input, "cannot read " + path + ": it is a directory, not a cloud file.");
  // A FIFO with no writer would block the read forever, and a device never ends.
  if (!S_ISREG(st.st_mode))
    throw Failure(unreadable_input,
                  "cannot read " + path + ": it is " + kindOfFile(st.st_mode) +
                    ", not a regular file.");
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

Failure
hugeCoordinate(const std::string& path, const char* axis, double value, std::uint64_t row)
{
  char b[200];
  std::snprintf(b,
                sizeof b,
                " has the coordinate %s = %g at point %llu: coordinates beyond 1e18 in magnitude "
                "overflow the squared distances of the neighbour search.",
                axis,
                value,
                static_cast<unsigned long long>(row));
  return Failure(unreadable_input, "cannot use " + path + ": it" + b);
}

Failure
noDirectionField(const std::string& path)
{
  return Failure(usage,
                 "--field input follows the direction fields dir_x, dir_y and dir_z of the "
                 "input, and " +
                   path + " has none of them (or not all three).");
}

Failure
noFinitePoint(const std::string& path, std::uint64_t rows)
{
  return Failure(no_finite_point,
                 path + " holds " + std::to_string(rows) +
                   " points but none with finite coordinates.");
}

/**
 * Why PCL's reader refused `path`: the tiles' reader, which reads binary files itself, names the
 * cause where it finds one (compressed data that do not decode, a truncated block), so that both
 * readers refuse a file in the same words; otherwise the general sentence.
 */
std::string
whyUnreadable(const std::string& path, const std::string& ext)
{
  try {
    if (pcl_ribbons::FilePointSource::canRead(path)) {
      pcl_ribbons::FilePointSource source(path);
      std::vector<float> xyz(3 * 65536);
      while (source.read(xyz.data(), 65536) > 0) {
      }
    }
  } catch (const pcl_ribbons::RibbonFileError& e) {
    return e.what();
  }
  return "cannot read " + path + ": it is not a valid " + ext.substr(1) + " file.";
}

void
examinePoints(LoadedCloud& c)
{
  if (c.fields.width * c.fields.height == 0 || c.fields.data.empty())
    throw Failure(empty_cloud, c.path + " holds no points.");
  c.has_normals = hasField(c.fields, "normal_x") && hasField(c.fields, "normal_y") &&
                  hasField(c.fields, "normal_z");
  // Finite points, read in place (no copy of the cloud): x, y, z as PCL converts them.
  const std::size_t n = static_cast<std::size_t>(c.fields.width) * c.fields.height;
  if (c.fields.data.size() < n * c.fields.point_step)
    throw Failure(unreadable_input,
                  c.path + " is truncated: it holds less data than its " + std::to_string(n) +
                    " points need.");
  const pcl::PCLPointField* axis[3] = { field(c.fields, "x"),
                                        field(c.fields, "y"),
                                        field(c.fields, "z") };
  for (std::size_t i = 0; i < n; ++i) {
    bool finite = true;
    for (const pcl::PCLPointField* f : axis) {
      const float v = readAsFloat(c.fields, i * c.fields.point_step, *f);
      finite = finite && std::isfinite(v);
      if (std::isfinite(v) && std::abs(v) > pcl_ribbons::max_coordinate)
        throw hugeCoordinate(c.path, f->name.c_str(), v, i);
    }
    c.finite += finite;
  }
  if (c.finite == 0)
    throw noFinitePoint(c.path, n);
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
    throw Failure(unreadable_input, whyUnreadable(path, ext));
  if (!hasField(c.fields, "x") || !hasField(c.fields, "y") || !hasField(c.fields, "z"))
    throw Failure(unreadable_input,
                  path + " has no x, y and z fields: it holds no point positions.");
  examinePoints(c);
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

/**
 * A ribbons PLY (`-o` of an earlier run) as the pipeline's result: its graph and the sets that
 * --ribbons asks for. Throws Failure.
 */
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
  r.threads_used = pcl_ribbons::resolveThreadCount(po.threads);
  r.origin = c.origin;
  return r;
}

} // namespace ribbons_app
