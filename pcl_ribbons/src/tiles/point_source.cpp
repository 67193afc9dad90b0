// FilePointSource: x, y, z of a .pcd or .ply, a block at a time where the file allows it;
// CloudPointSource: the same from a PCLPointCloud2 in memory.
#include <pcl_ribbons/tiled_ribbons.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <algorithm>
#include <memory>
#include <sstream>

#include <Eigen/Geometry>
#include <pcl/PCLPointCloud2.h>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_io.h>

#include <sys/types.h>

#include "scratch_file.h"

namespace pcl_ribbons {

namespace {

/** One of x, y, z (or of a normal or a direction): where it lies in a point's bytes and how it is
 * stored. */
struct Axis
{
  std::size_t offset = 0; ///< in a point's bytes
  std::uint8_t datatype = pcl::PCLPointField::FLOAT32;
  std::size_t bytes = 4; ///< the field's size times its count
};

std::size_t
valueSize(std::uint8_t type)
{
  switch (type) {
    case pcl::PCLPointField::INT8:
    case pcl::PCLPointField::UINT8:
      return 1;
    case pcl::PCLPointField::INT16:
    case pcl::PCLPointField::UINT16:
      return 2;
    case pcl::PCLPointField::FLOAT64:
      return 8;
    default:
      return 4;
  }
}

/**
 * The value of type T stored (unaligned, native order) at p, as a double (exact for every type;
 * as a float after subtracting a zero origin, it is the value cast to float directly).
 */
template<typename T>
double
storedAs(const std::uint8_t* p)
{
  T v;
  std::memcpy(&v, p, sizeof v);
  return static_cast<double>(v);
}

double
valueAt(const std::uint8_t* p, std::uint8_t type)
{
  switch (type) {
    case pcl::PCLPointField::FLOAT64:
      return storedAs<double>(p);
    case pcl::PCLPointField::INT8:
      return storedAs<std::int8_t>(p);
    case pcl::PCLPointField::UINT8:
      return storedAs<std::uint8_t>(p);
    case pcl::PCLPointField::INT16:
      return storedAs<std::int16_t>(p);
    case pcl::PCLPointField::UINT16:
      return storedAs<std::uint16_t>(p);
    case pcl::PCLPointField::INT32:
      return storedAs<std::int32_t>(p);
    case pcl::PCLPointField::UINT32:
      return storedAs<std::uint32_t>(p);
    default:
      return storedAs<float>(p);
  }
}

/**
 * doubleCoordinatesOrigin of the rows that `readRows` (double x y z, 0 at the end) gives from the
 * start, where one of the axes is stored as double; zero otherwise.
 */
template<typename ReadRows>
Eigen::Vector3d
originOf(const std::uint8_t types[3], ReadRows&& readRows)
{
  if (types[0] != pcl::PCLPointField::FLOAT64 && types[1] != pcl::PCLPointField::FLOAT64 &&
      types[2] != pcl::PCLPointField::FLOAT64)
    return Eigen::Vector3d::Zero();
  std::vector<double> xyz(3 * 4096);
  for (std::size_t n; (n = readRows(xyz.data(), 4096)) > 0;)
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d p(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
      if (p.allFinite())
        return doubleCoordinatesOrigin(p);
    }
  return Eigen::Vector3d::Zero();
}

std::uint8_t
plyType(const std::string& t, std::size_t& bytes)
{
  struct T
  {
    const char* name;
    std::uint8_t type;
    std::size_t bytes;
  };
  static const T types[] = {
    { "char", pcl::PCLPointField::INT8, 1 },      { "int8", pcl::PCLPointField::INT8, 1 },
    { "uchar", pcl::PCLPointField::UINT8, 1 },    { "uint8", pcl::PCLPointField::UINT8, 1 },
    { "short", pcl::PCLPointField::INT16, 2 },    { "int16", pcl::PCLPointField::INT16, 2 },
    { "ushort", pcl::PCLPointField::UINT16, 2 },  { "uint16", pcl::PCLPointField::UINT16, 2 },
    { "int", pcl::PCLPointField::INT32, 4 },      { "int32", pcl::PCLPointField::INT32, 4 },
    { "uint", pcl::PCLPointField::UINT32, 4 },    { "uint32", pcl::PCLPointField::UINT32, 4 },
    { "float", pcl::PCLPointField::FLOAT32, 4 },  { "float32", pcl::PCLPointField::FLOAT32, 4 },
    { "double", pcl::PCLPointField::FLOAT64, 8 }, { "float64", pcl::PCLPointField::FLOAT64, 8 }
  };
  for (const T& x : types)
    if (t == x.name) {
      bytes = x.bytes;
      return x.type;
    }
  bytes = 0;
  return 0;
}

/**
 * The fields a PCD header's FIELDS, SIZE, TYPE and COUNT lines describe, packed one after the
 * other; `bytes` becomes a point's size. Throws where the lines differ in length or a type is
 * unknown.
 */
std::vector<pcl::PCLPointField>
pcdFields(const std::string& path,
          const std::vector<std::string>& names,
          const std::vector<std::size_t>& sizes,
          const std::vector<char>& types,
          const std::vector<std::size_t>& counts,
          std::size_t& bytes)
{
  if (names.size() != sizes.size() || names.size() != types.size() || names.size() != counts.size())
    throw RibbonFileError(path + " is not a valid pcd file: its FIELDS, SIZE, TYPE and "
                                 "COUNT lines differ in length.");
  std::vector<pcl::PCLPointField> fields;
  for (std::size_t i = 0; i < names.size(); ++i) {
    pcl::PCLPointField f;
    f.name = names[i];
    f.offset = static_cast<std::uint32_t>(bytes);
    f.count = static_cast<std::uint32_t>(counts[i]);
    const char t = types[i];
    const std::size_t z = sizes[i];
    f.datatype = t == 'F'   ? (z == 8 ? pcl::PCLPointField::FLOAT64 : pcl::PCLPointField::FLOAT32)
                 : t == 'U' ? (z == 1   ? pcl::PCLPointField::UINT8
                               : z == 2 ? pcl::PCLPointField::UINT16
                                        : pcl::PCLPointField::UINT32)
                            : (z == 1   ? pcl::PCLPointField::INT8
                               : z == 2 ? pcl::PCLPointField::INT16
                                        : pcl::PCLPointField::INT32);
    if ((t != 'F' && t != 'U' && t != 'I') || (z != 1 && z != 2 && z != 4 && z != 8) ||
        (t == 'F' && z < 4))
      throw RibbonFileError(path + " is not a valid pcd file: field " + f.name +
                            " has an unknown type.");
    fields.push_back(f);
    bytes += z * counts[i];
  }
  return fields;
}

/** The fields read besides x, y, z: a normal's, then a direction's (DirectionField::input). */
const char* const vector_fields[2][3] = { { "normal_x", "normal_y", "normal_z" },
                                          { "dir_x", "dir_y", "dir_z" } };

/** The rows' vectors (normals or directions) that read() does not give: NaN. */
void
noVectors(float* to, std::size_t n)
{
  if (to)
    std::fill(to, to + 3 * n, std::numeric_limits<float>::quiet_NaN());
}

} // namespace

void
PointSource::seek(std::uint64_t row)
{
  rewind();
  std::vector<float> xyz(3 * 4096);
  for (std::uint64_t left = row; left > 0;) {
    const std::size_t n =
      read(xyz.data(), static_cast<std::size_t>(std::min<std::uint64_t>(left, 4096)));
    if (n == 0)
      return;
    left -= n;
  }
}

std::size_t
PointSource::readWithVectors(float* xyz, float* normals, float* directions, std::size_t max)
{
  const std::size_t n = read(xyz, max);
  noVectors(normals, n);
  noVectors(directions, n);
  return n;
}

struct FilePointSource::Impl
{
  std::string path;
  std::uint64_t rows = 0;
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();     ///< VIEWPOINT, as the file gives it
  Eigen::Vector3f view_axis = Eigen::Vector3f::UnitZ(); ///< VIEWPOINT's orientation turning +z
  Eigen::Vector3d shift = Eigen::Vector3d::Zero();      ///< PointSource::origin()
  std::vector<double> values;                           ///< read()'s rows as doubles
  // The file from `data_start`, `point_bytes` a point.
  std::FILE* file = nullptr;
  std::uint64_t data_start = 0;
  std::size_t point_bytes = 0;
  Axis axis[9]; ///< x, y, z, then the normal's and the direction's where `vectors` says
  bool vectors[2] = { false, false }; ///< the fields of vector_fields[i] are there
  std::uint64_t next = 0;
  std::vector<std::uint8_t> buffer;
  // binary_compressed: the LZF data, decompressed to a scratch file, field after field.
  bool compressed = false;
  std::unique_ptr<detail::ScratchFile> scratch;

  ~Impl()
  {
    if (file)
      std::fclose(file);
  }

  /**
   * The next rows, at most max: of each row the axes `which` (count of them), as doubles, one row
   * after another (FilePointSource::read before the shift).
   */
  std::size_t readRows(double* out, std::size_t max, const int* which, int count);
  /** The same of x, y, z. */
  std::size_t readRows(double* xyz, std::size_t max)
  {
    static const int xyz_axes[3] = { 0, 1, 2 };
    return readRows(xyz, max, xyz_axes, 3);
  }

  /**
   * LZF (as PCL writes binary_compressed data), decoded from the file a byte at a time into a
   * scratch file through a window of 1 MB: memory stays small whatever the cloud's size.
   */
  void decompress(std::uint32_t packed, std::uint64_t unpacked);

  /**
   * axis[] from the fields named x, y and z (throws where one is missing), and from those of
   * vector_fields where all three are there.
   */
  void axesFrom(const std::vector<pcl::PCLPointField>& fields);

  /** A binary PCD (not ASCII, not compressed); false for the others. */
  bool pcdHeader();

  /** A PCD header's VIEWPOINT line after its key: origin, and view_axis where it has a turn. */
  void viewpointFrom(std::istringstream& w);

  /** A binary little-endian PLY whose first element is the vertices, without lists. */
  bool plyHeader();

  /**
   * Opens the file and checks that it holds the data its header promises (decompressing them
   * where they are binary_compressed).
   */
  void open();
};

void
FilePointSource::Impl::decompress(std::uint32_t packed, std::uint64_t unpacked)
{
  const char* tmp = std::getenv("TMPDIR");
  try {
    scratch = std::make_unique<detail::ScratchFile>(tmp && *tmp ? tmp : "/tmp");
  } catch (const RibbonFileError& e) {
    throw RibbonFileError("cannot decompress " + path + ": " + e.what());
  }
  std::vector<std::uint8_t> in(1 << 20);
  std::size_t in_at = 0, in_size = 0;
  std::uint64_t consumed = 0;
  auto corrupt = [&]() {
    return RibbonFileError(path + " is corrupt: its compressed data do not decode to the " +
                           std::to_string(unpacked) + " bytes its header promises.");
  };
  auto next = [&]() -> std::uint8_t {
    if (in_at == in_size) {
      if (consumed == packed)
        throw corrupt();
      in_size =
        std::fread(in.data(), 1, std::min<std::uint64_t>(in.size(), packed - consumed), file);
      if (in_size == 0)
        throw RibbonFileError(path + " is truncated inside its compressed data.");
      consumed += in_size;
      in_at = 0;
    }
    return in[in_at++];
  };
  constexpr std::size_t window = 8192 + 256; // LZF reaches 8 KB back
  std::vector<std::uint8_t> out(std::size_t{ 1 } << 20);
  std::size_t op = 0;        // in `out`
  std::uint64_t written = 0; // to the scratch file, before out[0]
  auto flush = [&](std::size_t keep) {
    const std::size_t give = op - keep;
    try {
      scratch->writeAt(written, out.data(), give);
    } catch (const RibbonFileError& e) {
      throw RibbonFileError("cannot decompress " + path + ": " + e.what());
    }
    if (keep > 0)
      std::memmove(out.data(), out.data() + give, keep);
    written += give;
    op = keep;
  };
  while (consumed < packed || in_at < in_size) {
    const unsigned ctrl = next();
    std::size_t len;
    std::size_t back = 0;
    if (ctrl < 32)
      len = ctrl + 1;
    else {
      len = ctrl >> 5;
      if (len == 7)
        len += next();
      len += 2;
      back = ((ctrl & 0x1f) << 8) + next() + 1;
      if (back > written + op)
        throw corrupt();
    }
    if (written + op + len > unpacked)
      throw corrupt();
    if (op + len > out.size())
      flush(std::min(op, window));
    if (back == 0)
      for (std::size_t i = 0; i < len; ++i)
        out[op++] = next();
    else {
      if (back > op)
        throw corrupt(); // beyond the window kept (cannot happen in LZF: 8 KB at most)
      for (std::size_t i = 0; i < len; ++i, ++op)
        out[op] = out[op - back];
    }
  }
  flush(0);
  if (written != unpacked)
    throw corrupt();
}

void
FilePointSource::Impl::axesFrom(const std::vector<pcl::PCLPointField>& fields)
{
  const char* names[3] = { "x", "y", "z" };
  for (int a = 0; a < 3; ++a) {
    bool found = false;
    for (const auto& f : fields)
      if (f.name == names[a]) {
        axis[a].offset = f.offset;
        axis[a].datatype = f.datatype;
        axis[a].bytes = valueSize(f.datatype) * std::max<std::uint32_t>(1, f.count);
        found = true;
      }
    if (!found)
      throw RibbonFileError(path + " has no x, y and z fields: it holds no point positions.");
  }
  for (int v = 0; v < 2; ++v) {
    int found = 0;
    for (int c = 0; c < 3; ++c)
      for (const auto& f : fields)
        if (f.name == vector_fields[v][c]) {
          Axis& a = axis[3 + 3 * v + c];
          a.offset = f.offset;
          a.datatype = f.datatype;
          a.bytes = valueSize(f.datatype) * std::max<std::uint32_t>(1, f.count);
          ++found;
          break;
        }
    vectors[v] = found == 3;
  }
}

bool
FilePointSource::Impl::pcdHeader()
{
  std::ifstream in(path, std::ios::binary);
  std::string line;
  std::vector<std::string> names;
  std::vector<std::size_t> sizes, counts;
  std::vector<char> types;
  std::uint64_t width = 0, height = 1;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r')
      line.pop_back();
    std::istringstream w(line);
    std::string key;
    w >> key;
    if (key.empty() || key[0] == '#')
      continue;
    if (key == "FIELDS")
      for (std::string x; w >> x;)
        names.push_back(x);
    else if (key == "SIZE")
      for (std::size_t x; w >> x;)
        sizes.push_back(x);
    else if (key == "TYPE")
      for (char x; w >> x;)
        types.push_back(x);
    else if (key == "COUNT")
      for (std::size_t x; w >> x;)
        counts.push_back(x);
    else if (key == "WIDTH")
      w >> width;
    else if (key == "HEIGHT")
      w >> height;
    else if (key == "VIEWPOINT")
      viewpointFrom(w);
    else if (key == "DATA") {
      std::string kind;
      w >> kind;
      if (kind != "binary" && kind != "binary_compressed")
        return false;
      compressed = kind == "binary_compressed";
      if (counts.empty())
        counts.assign(names.size(), 1);
      std::size_t bytes = 0;
      axesFrom(pcdFields(path, names, sizes, types, counts, bytes));
      rows = width * height;
      point_bytes = bytes;
      data_start = static_cast<std::uint64_t>(in.tellg());
      return true;
    }
  }
  throw RibbonFileError(path + " is not a valid pcd file: its header has no DATA line.");
}

void
FilePointSource::Impl::viewpointFrom(std::istringstream& w)
{
  w >> origin.x() >> origin.y() >> origin.z();
  float q[4] = { 1.f, 0.f, 0.f, 0.f }; // w x y z, as PCL writes it
  if (w >> q[0] >> q[1] >> q[2] >> q[3]) {
    const Eigen::Quaternionf turn(q[0], q[1], q[2], q[3]);
    if (turn.norm() > 0.f)
      view_axis = turn.normalized() * Eigen::Vector3f::UnitZ();
  }
}

bool
FilePointSource::Impl::plyHeader()
{
  std::ifstream in(path, std::ios::binary);
  std::string line;
  if (!std::getline(in, line) || line.rfind("ply", 0) != 0)
    return false;
  bool binary_le = false, in_vertex = false, first_element = true;
  std::vector<pcl::PCLPointField> fields;
  std::size_t bytes = 0;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r')
      line.pop_back();
    std::istringstream w(line);
    std::string word;
    w >> word;
    if (word == "format") {
      std::string f;
      w >> f;
      binary_le = f == "binary_little_endian";
    }
    else if (word == "element") {
      std::string name;
      std::uint64_t count = 0;
      w >> name >> count;
      if ((first_element && name != "vertex") || name == "range_grid")
        return false; // PCL loads a range grid's PLY with a row a grid cell: read it whole
      in_vertex = first_element;
      if (first_element)
        rows = count;
      first_element = false;
    }
    else if (word == "property" && in_vertex) {
      std::string type, name;
      w >> type >> name;
      std::size_t size = 0;
      const std::uint8_t t = plyType(type, size);
      if (size == 0) // a list, or a type we do not know: PCL reads it
        return false;
      pcl::PCLPointField f;
      // A PLY's normals are nx, ny, nz (PCL's writer, Open3D, most scanners); PCL's reader, and
      // so one piece, reads them as normal_x, normal_y, normal_z.
      f.name = name == "nx"   ? "normal_x"
               : name == "ny" ? "normal_y"
               : name == "nz" ? "normal_z"
                              : name;
      f.offset = static_cast<std::uint32_t>(bytes);
      f.datatype = t;
      f.count = 1;
      fields.push_back(f);
      bytes += size;
    }
    else if (word == "end_header") {
      if (!binary_le || first_element || bytes == 0)
        return false;
      axesFrom(fields);
      point_bytes = bytes;
      data_start = static_cast<std::uint64_t>(in.tellg());
      return true;
    }
  }
  return false;
}

void
FilePointSource::Impl::open()
{
  file = std::fopen(path.c_str(), "rb");
  if (!file)
    throw RibbonFileError("cannot read " + path + ": " + std::strerror(errno) + ".");
  std::fseek(file, 0, SEEK_END);
  const long size = std::ftell(file);
  if (compressed) {
    std::uint32_t words[2] = { 0, 0 };
    std::fseek(file, static_cast<long>(data_start), SEEK_SET);
    if (size < 0 || std::fread(words, 4, 2, file) != 2 ||
        static_cast<std::uint64_t>(size) < data_start + 8 + words[0])
      throw RibbonFileError(path + " is truncated: it holds less compressed data than its "
                                   "header says.");
    if (words[1] != rows * point_bytes)
      throw RibbonFileError(path + " is corrupt: its compressed data would decode to " +
                            std::to_string(words[1]) + " bytes, not the " +
                            std::to_string(rows * point_bytes) + " of its points.");
    decompress(words[0], words[1]);
    return;
  }
  if (size < 0 || static_cast<std::uint64_t>(size) < data_start + rows * point_bytes)
    throw RibbonFileError(path + " is truncated: it holds less data than its " +
                          std::to_string(rows) + " points need.");
}

FilePointSource::FilePointSource(const std::string& path)
  : impl_(std::make_unique<Impl>())
{
  Impl& m = *impl_;
  m.path = path;
  const std::string ext = path.size() >= 4 ? path.substr(path.size() - 4) : "";
  const bool pcd = ext == ".pcd" || ext == ".PCD";
  if (!(pcd ? m.pcdHeader() : m.plyHeader()))
    throw RibbonFileError(path + " is not a binary " + (pcd ? "pcd" : "little-endian ply") +
                          " file: FilePointSource reads those a block at a time; load the "
                          "others whole and pass them as a CloudPointSource.");
  m.open();
  rewind();
  const std::uint8_t types[3] = { m.axis[0].datatype, m.axis[1].datatype, m.axis[2].datatype };
  m.shift = originOf(types, [&](double* xyz, std::size_t max) { return m.readRows(xyz, max); });
  rewind();
}

FilePointSource::~FilePointSource() = default;

bool
FilePointSource::canRead(const std::string& path)
{
  Impl m;
  m.path = path;
  const std::string ext = path.size() >= 4 ? path.substr(path.size() - 4) : "";
  try {
    return ext == ".pcd" || ext == ".PCD" ? m.pcdHeader() : m.plyHeader();
  } catch (const RibbonFileError&) {
    return false;
  }
}

std::uint64_t
FilePointSource::rows() const
{
  return impl_->rows;
}

Eigen::Vector3f
FilePointSource::sensorOrigin() const
{
  return (impl_->origin.cast<double>() - impl_->shift).cast<float>();
}

Eigen::Vector3f
FilePointSource::sensorAxis() const
{
  return impl_->view_axis;
}

void
FilePointSource::rewind()
{
  impl_->next = 0;
  if (!impl_->compressed &&
      std::fseek(impl_->file, static_cast<long>(impl_->data_start), SEEK_SET) != 0)
    throw RibbonFileError("cannot read " + impl_->path + ": " + std::strerror(errno) + ".");
}

void
FilePointSource::seek(std::uint64_t row)
{
  Impl& m = *impl_;
  m.next = std::min(row, m.rows);
  if (!m.compressed &&
      ::fseeko(m.file, static_cast<off_t>(m.data_start + m.next * m.point_bytes), SEEK_SET) != 0)
    throw RibbonFileError("cannot read " + m.path + ": " + std::strerror(errno) + ".");
}

std::size_t
FilePointSource::Impl::readRows(double* out, std::size_t max, const int* which, int count)
{
  const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(max, rows - next));
  if (n == 0)
    return 0;
  const auto width = static_cast<std::size_t>(count);
  if (compressed) {
    // Field after field: x of every point, then y, ...; each axis read from its block.
    for (std::size_t k = 0; k < width; ++k) {
      const Axis& a = axis[which[k]];
      buffer.resize(n * a.bytes);
      scratch->readAt(rows * a.offset + next * a.bytes, buffer.data(), buffer.size());
      for (std::size_t i = 0; i < n; ++i)
        out[width * i + k] = valueAt(buffer.data() + i * a.bytes, a.datatype);
    }
    next += n;
    return n;
  }
  buffer.resize(n * point_bytes);
  if (std::fread(buffer.data(), point_bytes, n, file) != n)
    throw RibbonFileError(path + " is truncated or cannot be read after point " +
                          std::to_string(next) + ".");
  const std::uint8_t* data = buffer.data();
  // Fields stored as float (the common case) without a type to look at per value.
  std::size_t float_at[9];
  bool floats = true;
  for (std::size_t k = 0; k < width; ++k) {
    floats = floats && axis[which[k]].datatype == pcl::PCLPointField::FLOAT32;
    float_at[k] = axis[which[k]].offset;
  }
  if (floats)
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t k = 0; k < width; ++k)
        out[width * i + k] = storedAs<float>(data + i * point_bytes + float_at[k]);
  else
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t k = 0; k < width; ++k) {
        const Axis& a = axis[which[k]];
        out[width * i + k] = valueAt(data + i * point_bytes + a.offset, a.datatype);
      }
  next += n;
  return n;
}

std::size_t
FilePointSource::read(float* xyz, std::size_t max)
{
  Impl& m = *impl_;
  m.values.resize(3 * std::min<std::uint64_t>(max, m.rows - m.next));
  const std::size_t n = m.readRows(m.values.data(), max);
  for (std::size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a)
      xyz[3 * i + a] = static_cast<float>(m.values[3 * i + a] - m.shift[a]);
  return n;
}

bool
FilePointSource::hasNormals() const
{
  return impl_->vectors[0];
}

bool
FilePointSource::hasDirections() const
{
  return impl_->vectors[1];
}

std::size_t
FilePointSource::readWithVectors(float* xyz, float* normals, float* directions, std::size_t max)
{
  Impl& m = *impl_;
  int which[9] = { 0, 1, 2 };
  int count = 3;
  float* to[2] = { m.vectors[0] ? normals : nullptr, m.vectors[1] ? directions : nullptr };
  for (int v = 0; v < 2; ++v)
    if (to[v])
      for (int c = 0; c < 3; ++c)
        which[count++] = 3 + 3 * v + c;
  const auto width = static_cast<std::size_t>(count);
  m.values.resize(width * std::min<std::uint64_t>(max, m.rows - m.next));
  const std::size_t n = m.readRows(m.values.data(), max, which, count);
  for (std::size_t i = 0; i < n; ++i) {
    const double* row = &m.values[width * i];
    for (int a = 0; a < 3; ++a)
      xyz[3 * i + a] = static_cast<float>(row[a] - m.shift[a]);
    std::size_t k = 3;
    for (float* t : to)
      if (t) {
        for (int c = 0; c < 3; ++c)
          t[3 * i + c] = static_cast<float>(row[k + c]);
        k += 3;
      }
  }
  if (!to[0])
    noVectors(normals, n);
  if (!to[1])
    noVectors(directions, n);
  return n;
}

Eigen::Vector3d
FilePointSource::origin() const
{
  return impl_->shift;
}

CloudPointSource::CloudPointSource(const pcl::PCLPointCloud2& cloud,
                                   Eigen::Vector3f sensor_origin,
                                   Eigen::Vector3f sensor_axis)
  : cloud_(cloud)
  , sensor_(sensor_origin)
  , axis_(sensor_axis.normalized())
{
  const char* names[3] = { "x", "y", "z" };
  for (int a = 0; a < 3; ++a) {
    bool found = false;
    for (const auto& f : cloud.fields)
      if (f.name == names[a]) {
        offset_[a] = f.offset;
        type_[a] = f.datatype;
        found = true;
      }
    if (!found)
      detail::throwInvalidInput("CloudPointSource: the cloud has no x, y and z fields.");
  }
  for (int v = 0; v < 2; ++v) {
    int found = 0;
    for (int c = 0; c < 3; ++c)
      for (const auto& f : cloud.fields)
        if (f.name == vector_fields[v][c]) {
          offset_[3 + 3 * v + c] = f.offset;
          type_[3 + 3 * v + c] = f.datatype;
          ++found;
          break;
        }
    vectors_[v] = found == 3;
  }
  if (cloud.data.size() < rows() * cloud.point_step)
    detail::throwInvalidInput("CloudPointSource: the cloud holds less data than its points need.");
  std::uint64_t row = 0;
  origin_ = originOf(type_, [&](double* xyz, std::size_t max) {
    const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(max, rows() - row));
    for (std::size_t i = 0; i < n; ++i, ++row)
      for (int a = 0; a < 3; ++a)
        xyz[3 * i + a] =
          valueAt(cloud_.data.data() + row * cloud_.point_step + offset_[a], type_[a]);
    return n;
  });
  sensor_ = (sensor_origin.cast<double>() - origin_).cast<float>();
}

std::uint64_t
CloudPointSource::rows() const
{
  return static_cast<std::uint64_t>(cloud_.width) * cloud_.height;
}

std::size_t
CloudPointSource::read(float* xyz, std::size_t max)
{
  const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(max, rows() - next_));
  const std::uint8_t* data = cloud_.data.data() + next_ * cloud_.point_step;
  for (std::size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a)
      xyz[3 * i + a] = static_cast<float>(
        valueAt(data + i * cloud_.point_step + offset_[a], type_[a]) - origin_[a]);
  next_ += n;
  return n;
}

std::size_t
CloudPointSource::readWithVectors(float* xyz, float* normals, float* directions, std::size_t max)
{
  const std::uint64_t first = next_;
  const std::size_t n = read(xyz, max);
  float* to[2] = { normals, directions };
  for (int v = 0; v < 2; ++v) {
    if (!vectors_[v]) {
      noVectors(to[v], n);
      continue;
    }
    if (!to[v])
      continue;
    const std::uint8_t* data = cloud_.data.data() + first * cloud_.point_step;
    for (std::size_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) {
        const int a = 3 + 3 * v + c;
        to[v][3 * i + c] =
          static_cast<float>(valueAt(data + i * cloud_.point_step + offset_[a], type_[a]));
      }
  }
  return n;
}

} // namespace pcl_ribbons
