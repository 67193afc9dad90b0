#include "tiled_writers.h"
#include "scratch.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <cstring>
#include <numeric>
#include <sstream>
#include <vector>

#include <pcl_ribbons/files.h>
#include <pcl_ribbons/ribbon_decimator.h>
#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/ribbon_io.h>

namespace ribbons_app {

namespace {

/** A scratch file fed through a buffer of 1 MB: for arrays that grow a few bytes at a time. */
class BufferedScratch
{
public:
  BufferedScratch(const std::string& dir, const std::string& what)
    : file_(dir, what)
  {
    buffer_.reserve(capacity);
  }
  template<typename T>
  void put(const T& value)
  {
    put(&value, sizeof value);
  }
  void put(const void* data, std::size_t bytes)
  {
    if (buffer_.size() + bytes > capacity)
      flush();
    if (bytes >= capacity) {
      file_.append(data, bytes);
      return;
    }
    const char* p = static_cast<const char*>(data);
    buffer_.insert(buffer_.end(), p, p + bytes);
  }
  void flush()
  {
    if (!buffer_.empty())
      file_.append(buffer_.data(), buffer_.size());
    buffer_.clear();
  }
  /** Bytes written (after flush()). */
  std::uint64_t size() const { return file_.size() + buffer_.size(); }
  const Scratch& file() const { return file_; }

private:
  static constexpr std::size_t capacity = std::size_t{ 1 } << 20;
  Scratch file_;
  std::vector<char> buffer_;
};

/** One DataArray of the VTP: its XML attributes and where its values wait. */
struct VtpArray
{
  const char* type; ///< Float32, UInt8, ...
  const char* name;
  int components;
  BufferedScratch* data; ///< null: an empty array
};

} // namespace

// ---------------------------------------------------------------------------------------------
// The PLY and the frames

TiledPlyWriter::TiledPlyWriter(OutputFiles& files,
                               const std::string& path,
                               const Eigen::Vector3d& origin)
  : files_(files)
  , path_(path)
  , origin_(origin)
{
}

TiledPlyWriter::~TiledPlyWriter() = default;

void
TiledPlyWriter::begin(std::uint64_t rows, std::uint64_t ribbons)
{
  w_ = std::make_unique<pcl_ribbons::RibbonPlyWriter>(files_.temporaryFor(path_), origin_);
  w_->begin(rows, ribbons);
}

void
TiledPlyWriter::frames(const pcl_ribbons::FrameRow* f, std::size_t n)
{
  w_->frames(f, n);
}

void
TiledPlyWriter::ribbon(pcl_ribbons::RibbonDirection d,
                       const pcl_ribbons::index_t* rib,
                       std::size_t n)
{
  w_->ribbon(d, rib, n);
}

void
TiledPlyWriter::commit()
{
  w_->commit();
}

TiledFramesWriter::TiledFramesWriter(OutputFiles& files,
                                     const std::string& path,
                                     const Eigen::Vector3d& origin,
                                     const Eigen::Vector3f& viewpoint)
  : files_(files)
  , path_(path)
  , origin_(origin)
  , viewpoint_(viewpoint)
{
}

TiledFramesWriter::~TiledFramesWriter() = default;

void
TiledFramesWriter::begin(std::uint64_t rows)
{
  file_ = std::make_unique<pcl_ribbons::AtomicFile>(files_.temporaryFor(path_));
  const bool doubles = origin_ != Eigen::Vector3d::Zero();
  std::ostringstream h;
  h.precision(std::numeric_limits<float>::max_digits10);
  h << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
    << "FIELDS x y z normal_x normal_y normal_z u_x u_y u_z v_x v_y v_z scale curvature k1 k2 "
       "left right up down valid oriented\n"
    << "SIZE " << (doubles ? "8 8 8" : "4 4 4") << " 4 4 4 4 4 4 4 4 4 4 4 4 4 4 4 4 4 1 1\n"
    << "TYPE F F F F F F F F F F F F F F F F I I I I U U\n"
    << "COUNT 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1\n"
    << "WIDTH " << rows << "\nHEIGHT 1\n"
    << "VIEWPOINT " << viewpoint_.x() << ' ' << viewpoint_.y() << ' ' << viewpoint_.z()
    << " 1 0 0 0\nPOINTS " << rows << "\nDATA binary\n";
  file_->write(h.str());
}

void
TiledFramesWriter::frames(const pcl_ribbons::FrameRow* f, std::size_t n)
{
  const bool doubles = origin_ != Eigen::Vector3d::Zero();
  const std::size_t row_bytes = (doubles ? 24 : 12) + 17 * 4 + 2;
  block_.resize(n * row_bytes);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < n; ++i) {
    char* at = block_.data() + i * row_bytes;
    const auto put = [&at](const auto& v) {
      std::memcpy(at, &v, sizeof v);
      at += sizeof v;
    };
    const pcl_ribbons::FrameRow& r = f[i];
    if (doubles) {
      put(double(r.x) + origin_.x());
      put(double(r.y) + origin_.y());
      put(double(r.z) + origin_.z());
    }
    else {
      put(r.x);
      put(r.y);
      put(r.z);
    }
    for (const float* v : { r.normal, r.u, r.v })
      for (int c = 0; c < 3; ++c)
        put(v[c]);
    put(r.scale);
    put(r.curvature);
    put(nan);
    put(nan);
    for (const pcl_ribbons::index_t l : { r.left, r.right, r.up, r.down })
      put(l);
    put(r.valid);
    put(r.oriented);
  }
  file_->write(block_.data(), block_.size());
}

void
TiledFramesWriter::commit()
{
  file_->commit();
}

// ---------------------------------------------------------------------------------------------
// The VTP

struct TiledVtpWriter::Impl
{
  OutputFiles& files;
  std::string path;
  Eigen::Vector3d origin;
  std::string dir;

  std::unique_ptr<BufferedScratch> points, normals, u, v, scale;
  std::unique_ptr<BufferedScratch> connectivity, offsets, direction, ribbon_id, length;
  std::uint64_t rows = 0, rows_in = 0, kept = 0, lines = 0, line_end = 0;
  std::int32_t ribbons_of[2] = { 0, 0 }; ///< ribbon_id counts per set, as one piece's
  /** Which rows have a point (a bit each) and, per 64 rows, the points before them. */
  std::vector<std::uint64_t> has_point, points_before;

  Impl(OutputFiles& f, const std::string& p, const Eigen::Vector3d& o, const std::string& d)
    : files(f)
    , path(p)
    , origin(o)
    , dir(d)
  {
  }
  /** The point of a row that has one. */
  std::int64_t pointOf(pcl_ribbons::index_t row) const
  {
    const auto r = static_cast<std::uint64_t>(row);
    const std::uint64_t below = has_point[r / 64] & ((std::uint64_t{ 1 } << (r % 64)) - 1);
    return static_cast<std::int64_t>(points_before[r / 64]) + __builtin_popcountll(below);
  }
};

TiledVtpWriter::TiledVtpWriter(OutputFiles& files,
                               const std::string& path,
                               const Eigen::Vector3d& origin,
                               const std::string& work_dir)
  : impl_(std::make_unique<Impl>(files, path, origin, work_dir))
{
}

TiledVtpWriter::~TiledVtpWriter() = default;

void
TiledVtpWriter::begin(std::uint64_t rows, std::uint64_t)
{
  Impl& m = *impl_;
  m.rows = rows;
  const std::string what = "the arrays of " + m.path;
  for (auto* a : { &m.points,
                   &m.normals,
                   &m.u,
                   &m.v,
                   &m.scale,
                   &m.connectivity,
                   &m.offsets,
                   &m.direction,
                   &m.ribbon_id,
                   &m.length })
    *a = std::make_unique<BufferedScratch>(m.dir, what);
  m.has_point.assign((rows + 63) / 64, 0);
  m.points_before.assign((rows + 63) / 64, 0);
}

void
TiledVtpWriter::frames(const pcl_ribbons::FrameRow* f, std::size_t n)
{
  Impl& m = *impl_;
  for (std::size_t i = 0; i < n; ++i, ++m.rows_in) {
    if (m.rows_in % 64 == 0)
      m.points_before[m.rows_in / 64] = m.kept;
    const pcl_ribbons::FrameRow& r = f[i];
    // One piece's nodes: the finite points, a point given in several rows once (at its first).
    if (!(std::isfinite(r.x) && std::isfinite(r.y) && std::isfinite(r.z)) || r.repeats)
      continue;
    m.has_point[m.rows_in / 64] |= std::uint64_t{ 1 } << (m.rows_in % 64);
    ++m.kept;
    const float xyz[3] = { r.x, r.y, r.z };
    m.points->put(xyz, sizeof xyz);
    m.normals->put(r.normal, sizeof r.normal);
    m.u->put(r.u, sizeof r.u);
    m.v->put(r.v, sizeof r.v);
    m.scale->put(r.scale);
  }
}

void
TiledVtpWriter::ribbon(pcl_ribbons::RibbonDirection d,
                       const pcl_ribbons::index_t* rows,
                       std::size_t n)
{
  Impl& m = *impl_;
  for (std::size_t i = 0; i < n; ++i)
    m.connectivity->put(m.pointOf(rows[i]));
  std::size_t ids = n;
  if (n == 1) { // a polyline needs two points: a single point is a line to itself
    m.connectivity->put(m.pointOf(rows[0]));
    ids = 2;
  }
  m.line_end += ids;
  m.offsets->put(static_cast<std::int64_t>(m.line_end));
  m.direction->put(static_cast<std::uint8_t>(d));
  m.ribbon_id->put(m.ribbons_of[d == pcl_ribbons::RibbonDirection::u ? 0 : 1]++);
  m.length->put(static_cast<std::int32_t>(n));
  ++m.lines;
}

void
TiledVtpWriter::commit()
{
  Impl& m = *impl_;
  // The layout of vtkXMLPolyDataWriter's appended, raw data (what saveRibbonsVTP writes, not
  // compressed): the XML with each array's offset into the appended data, then the arrays, each
  // after its size as a UInt64.
  std::unique_ptr<BufferedScratch> origin_array;
  if (m.origin != Eigen::Vector3d::Zero()) {
    origin_array = std::make_unique<BufferedScratch>(m.dir, "the origin of " + m.path);
    origin_array->put(m.origin.data(), 3 * sizeof(double));
  }
  std::vector<VtpArray> order;
  std::uint64_t offset = 0;
  std::ostringstream x;
  const auto array = [&](const VtpArray& a) {
    x << "        <DataArray type=\"" << a.type << "\" Name=\"" << a.name << '"';
    if (a.components > 1)
      x << " NumberOfComponents=\"" << a.components << '"';
    x << " format=\"appended\" offset=\"" << offset << "\"/>\n";
    if (a.data)
      a.data->flush();
    offset += 8 + (a.data ? a.data->size() : 0);
    order.push_back(a);
  };
  x << "<?xml version=\"1.0\"?>\n"
    << "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" "
       "header_type=\"UInt64\">\n"
    << "  <PolyData>\n";
  if (origin_array) {
    x << "    <FieldData>\n";
    x << "      <DataArray type=\"Float64\" Name=\"origin\" NumberOfComponents=\"3\" "
         "NumberOfTuples=\"1\" format=\"appended\" offset=\""
      << offset << "\"/>\n";
    origin_array->flush();
    offset += 8 + origin_array->size();
    order.push_back({ "Float64", "origin", 3, origin_array.get() });
    x << "    </FieldData>\n";
  }
  x << "    <Piece NumberOfPoints=\"" << m.kept << "\" NumberOfVerts=\"0\" NumberOfLines=\""
    << m.lines << "\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n"
    << "      <PointData Normals=\"Normals\">\n";
  array({ "Float32", "Normals", 3, m.normals.get() });
  array({ "Float32", "u", 3, m.u.get() });
  array({ "Float32", "v", 3, m.v.get() });
  array({ "Float32", "scale", 1, m.scale.get() });
  x << "      </PointData>\n      <CellData>\n";
  array({ "UInt8", "direction", 1, m.direction.get() });
  array({ "Int32", "ribbon_id", 1, m.ribbon_id.get() });
  array({ "Int32", "length", 1, m.length.get() });
  x << "      </CellData>\n      <Points>\n";
  array({ "Float32", "Points", 3, m.points.get() });
  x << "      </Points>\n";
  for (const std::string cells : { "Verts", "Lines", "Strips", "Polys" }) {
    x << "      <" << cells << ">\n";
    const bool lines = cells == "Lines";
    array({ "Int64", "connectivity", 1, lines ? m.connectivity.get() : nullptr });
    array({ "Int64", "offsets", 1, lines ? m.offsets.get() : nullptr });
    x << "      </" << cells << ">\n";
  }
  x << "    </Piece>\n  </PolyData>\n  <AppendedData encoding=\"raw\">\n   _";
  const std::string head = x.str();
  pcl_ribbons::AtomicFile out(m.files.temporaryFor(m.path));
  out.write(head);
  std::vector<char> block(std::size_t{ 4 } << 20);
  for (const VtpArray& a : order) {
    const std::uint64_t bytes = a.data ? a.data->size() : 0;
    out.write(&bytes, sizeof bytes);
    for (std::uint64_t at = 0; at < bytes;) {
      const std::size_t n =
        static_cast<std::size_t>(std::min<std::uint64_t>(block.size(), bytes - at));
      a.data->file().readAt(at, block.data(), n);
      out.write(block.data(), n);
      at += n;
    }
  }
  out.write(std::string("\n  </AppendedData>\n</VTKFile>\n"));
  out.commit();
}

// ---------------------------------------------------------------------------------------------
// The level of detail

struct TiledLevelOfDetail::Impl
{
  int levels;
  pcl_ribbons::thread_count threads;
  std::string dir;
  std::size_t batch_points;
  pcl_ribbons::TiledRibbonWriter& out;

  std::unique_ptr<Scratch> rows_file;   ///< the tiles' rows, in row order
  std::unique_ptr<Scratch> coarse_file; ///< the coarse points' rows, in ribbon order
  const pcl_ribbons::FrameRow* map = nullptr;
  std::uint64_t rows = 0, coarse = 0;
  std::vector<std::uint32_t> lengths;                   ///< coarse ribbons, in order
  std::vector<pcl_ribbons::RibbonDirection> directions; ///< theirs
  double seconds = 0.0;

  /**
   * computeRibbonStatistics' sums over one set's coarse ribbons, batch after batch, in its chunks
   * (detail::statistics_chunk ribbons), so that the figures are its own to the bit.
   */
  struct Sums
  {
    pcl_ribbons::detail::RibbonSums done, chunk; ///< the whole chunks; the one being summed
    std::vector<float> steps;
  } sums[2];

  // The batch: ribbons of one set back to back.
  std::vector<pcl_ribbons::index_t> pending;
  std::vector<std::size_t> offsets{ 0 };
  pcl_ribbons::RibbonDirection direction = pcl_ribbons::RibbonDirection::u;

  Impl(int l,
       pcl_ribbons::thread_count t,
       const std::string& d,
       std::size_t b,
       pcl_ribbons::TiledRibbonWriter& o)
    : levels(l)
    , threads(t)
    , dir(d)
    , batch_points(std::max<std::size_t>(1, b))
    , out(o)
  {
  }
  void decimateBatch();
};

/**
 * The batch's ribbons as a graph of their points (its nodes in the batch's order, read from the
 * rows' file in row order), reversed `levels` times as RibbonDecimator::computeCoarsest does, its
 * coarse points appended as rows.
 */
void
TiledLevelOfDetail::Impl::decimateBatch()
{
  if (offsets.size() < 2)
    return;
  const auto t0 = std::chrono::steady_clock::now();
  using pcl_ribbons::index_t;
  const std::size_t n = pending.size();
  std::vector<std::uint32_t> by_row(n);
  std::iota(by_row.begin(), by_row.end(), 0u);
  std::sort(by_row.begin(), by_row.end(), [&](std::uint32_t a, std::uint32_t b) {
    return pending[a] < pending[b];
  });
  pcl_ribbons::RibbonGraph g;
  g.resizeIdentity(n);
  PageRelease release{ map, static_cast<std::size_t>(rows) * sizeof(pcl_ribbons::FrameRow) };
  for (const std::uint32_t i : by_row) {
    nodeFromRow(g, i, map[pending[i]]);
    release.upTo(pending[i]);
  }
  release.all();
  pcl_ribbons::RibbonSet set;
  set.reset(direction, n);
  std::vector<index_t> ribbon;
  for (std::size_t k = 0; k + 1 < offsets.size(); ++k) {
    ribbon.resize(offsets[k + 1] - offsets[k]);
    std::iota(ribbon.begin(), ribbon.end(), static_cast<index_t>(offsets[k]));
    set.append(ribbon.data(), ribbon.size());
  }
  pcl_ribbons::DecimationLevel level = pcl_ribbons::decimateOnce(g, set, threads);
  for (int l = 1; l < levels; ++l)
    level = pcl_ribbons::decimateOnce(level.graph, level.ribbons, threads);
  const pcl_ribbons::RibbonGraph& c = level.graph;
  std::vector<pcl_ribbons::FrameRow> block(c.size());
  const auto at = static_cast<index_t>(coarse);
  for (std::size_t i = 0; i < c.size(); ++i) {
    pcl_ribbons::FrameRow& f = block[i];
    f = pcl_ribbons::FrameRow{};
    f.x = c.xyz[i].x();
    f.y = c.xyz[i].y();
    f.z = c.xyz[i].z();
    for (int a = 0; a < 3; ++a) {
      f.normal[a] = c.normal[i][a];
      f.u[a] = c.u[i][a];
      f.v[a] = c.v[i][a];
    }
    f.scale = c.scale[i];
    f.curvature = c.curvature[i];
    f.left = at + c.left[i];
    f.right = at + c.right[i];
    f.up = at + c.up[i];
    f.down = at + c.down[i];
    f.valid = c.valid[i];
    f.oriented = c.oriented[i];
  }
  coarse_file->append(block.data(), block.size() * sizeof(pcl_ribbons::FrameRow));
  coarse += c.size();
  Sums& t = sums[direction == pcl_ribbons::RibbonDirection::u ? 0 : 1];
  for (std::size_t k = 0; k < level.ribbons.size(); ++k) {
    const pcl_ribbons::RibbonView rib = level.ribbons[k];
    lengths.push_back(static_cast<std::uint32_t>(rib.size()));
    directions.push_back(direction);
    if (t.chunk.ribbons == pcl_ribbons::detail::statistics_chunk) {
      t.done.add(t.chunk);
      t.chunk = {};
    }
    t.chunk.add(rib, c, [&t](std::size_t, float s) {
      if (!std::isnan(s))
        t.steps.push_back(s);
    });
  }
  pending.clear();
  offsets.assign(1, 0);
  seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

TiledLevelOfDetail::TiledLevelOfDetail(int levels,
                                       pcl_ribbons::thread_count threads,
                                       const std::string& work_dir,
                                       std::size_t batch_points,
                                       pcl_ribbons::TiledRibbonWriter& out)
  : impl_(std::make_unique<Impl>(levels, threads, work_dir, batch_points, out))
{
}

TiledLevelOfDetail::~TiledLevelOfDetail() = default;

void
TiledLevelOfDetail::begin(std::uint64_t rows, std::uint64_t ribbons)
{
  Impl& m = *impl_;
  m.rows = rows;
  m.rows_file = std::make_unique<Scratch>(m.dir, "the frames of the level of detail");
  m.coarse_file = std::make_unique<Scratch>(m.dir, "the level of detail's points");
  m.lengths.reserve(static_cast<std::size_t>(ribbons));
  m.directions.reserve(static_cast<std::size_t>(ribbons));
}

void
TiledLevelOfDetail::frames(const pcl_ribbons::FrameRow* f, std::size_t n)
{
  impl_->rows_file->append(f, n * sizeof(pcl_ribbons::FrameRow));
}

void
TiledLevelOfDetail::ribbon(pcl_ribbons::RibbonDirection d,
                           const pcl_ribbons::index_t* rows,
                           std::size_t n)
{
  Impl& m = *impl_;
  if (!m.map)
    m.map = static_cast<const pcl_ribbons::FrameRow*>(m.rows_file->map());
  if (d != m.direction)
    m.decimateBatch(); // a batch is of one set
  m.direction = d;
  m.pending.insert(m.pending.end(), rows, rows + n);
  m.offsets.push_back(m.pending.size());
  if (m.pending.size() >= m.batch_points)
    m.decimateBatch();
}

void
TiledLevelOfDetail::commit()
{
  Impl& m = *impl_;
  if (!m.map && m.rows > 0)
    m.map = static_cast<const pcl_ribbons::FrameRow*>(m.rows_file->map());
  m.decimateBatch();
  m.rows_file.reset(); // the tiles' rows are done with
  m.map = nullptr;
  m.out.begin(m.coarse, m.lengths.size());
  constexpr std::size_t block_rows = 1u << 16;
  std::vector<pcl_ribbons::FrameRow> block(block_rows);
  for (std::uint64_t at = 0; at < m.coarse; at += block_rows) {
    const std::size_t n =
      static_cast<std::size_t>(std::min<std::uint64_t>(block_rows, m.coarse - at));
    m.coarse_file->readAt(
      at * sizeof(pcl_ribbons::FrameRow), block.data(), n * sizeof(pcl_ribbons::FrameRow));
    m.out.frames(block.data(), n);
  }
  std::vector<pcl_ribbons::index_t> ribbon;
  pcl_ribbons::index_t first = 0;
  for (std::size_t k = 0; k < m.lengths.size(); ++k) {
    ribbon.resize(m.lengths[k]);
    std::iota(ribbon.begin(), ribbon.end(), first);
    m.out.ribbon(m.directions[k], ribbon.data(), ribbon.size());
    first += static_cast<pcl_ribbons::index_t>(m.lengths[k]);
  }
  m.out.commit();
}

std::uint64_t
TiledLevelOfDetail::coarsePoints() const
{
  return impl_->coarse;
}

double
TiledLevelOfDetail::seconds() const
{
  return impl_->seconds;
}

pcl_ribbons::RibbonStatistics
TiledLevelOfDetail::statistics(pcl_ribbons::RibbonDirection direction) const
{
  Impl::Sums& t = impl_->sums[direction == pcl_ribbons::RibbonDirection::u ? 0 : 1];
  pcl_ribbons::detail::RibbonSums all = t.done;
  all.add(t.chunk);
  return all.figures(t.steps.data(), t.steps.size());
}

} // namespace ribbons_app
