// FilePointSource: x, y, z of a .pcd or .ply, a block at a time where the file allows it.
#include <pcl_ribbons/tiled_ribbons.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include <pcl/PCLPointCloud2.h>

#include <pcl_ribbons/errors.h>

namespace pcl_ribbons {

namespace {

/** One of x, y, z: where it lies in a point's bytes and how it is stored. */
struct Axis
{
  std::size_t offset = 0;
  std::uint8_t datatype = pcl::PCLPointField::FLOAT32;
};

float
valueAt(const std::uint8_t* p, std::uint8_t type)
{
  switch (type) {
    case pcl::PCLPointField::FLOAT64: {
      double d;
      std::memcpy(&d, p, 8);
      return static_cast<float>(d);
    }
    case pcl::PCLPointField::INT8:
      return static_cast<float>(*reinterpret_cast<const std::int8_t*>(p));
    case pcl::PCLPointField::UINT8:
      return static_cast<float>(*p);
    case pcl::PCLPointField::INT16: {
      std::int16_t v;
      std::memcpy(&v, p, 2);
      return static_cast<float>(v);
    }
    case pcl::PCLPointField::UINT16: {
      std::uint16_t v;
      std::memcpy(&v, p, 2);
      return static_cast<float>(v);
    }
    case pcl::PCLPointField::INT32: {
      std::int32_t v;
      std::memcpy(&v, p, 4);
      return static_cast<float>(v);
    }
    case pcl::PCLPointField::UINT32: {
      std::uint32_t v;
      std::memcpy(&v, p, 4);
      return static_cast<float>(v);
    }
    default: {
      float f;
      std::memcpy(&f, p, 4);
      return f;
    }
  }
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

} // namespace

struct FilePointSource::Impl
{
  std::string path;
  std::uint64_t rows = 0;
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();
  // The file from `data_start`, `point_bytes` a point.
  std::FILE* file = nullptr;
  std::uint64_t data_start = 0;
  std::size_t point_bytes = 0;
  Axis axis[3];
  std::uint64_t next = 0;
  std::vector<std::uint8_t> buffer;

  ~Impl()
  {
    if (file)
      std::fclose(file);
  }

  void axesFrom(const std::vector<pcl::PCLPointField>& fields)
  {
    const char* names[3] = { "x", "y", "z" };
    for (int a = 0; a < 3; ++a) {
      bool found = false;
      for (const auto& f : fields)
        if (f.name == names[a]) {
          axis[a].offset = f.offset;
          axis[a].datatype = f.datatype;
          found = true;
        }
      if (!found)
        throw RibbonFileError(path + " has no x, y and z fields: it holds no point positions.");
    }
  }

  /** A binary PCD (not ASCII, not compressed); false for the others. */
  bool pcdHeader()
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
        w >> origin.x() >> origin.y() >> origin.z();
      else if (key == "DATA") {
        std::string kind;
        w >> kind;
        if (kind != "binary")
          return false;
        if (counts.empty())
          counts.assign(names.size(), 1);
        if (names.size() != sizes.size() || names.size() != types.size() ||
            names.size() != counts.size())
          throw RibbonFileError(path + " is not a valid pcd file: its FIELDS, SIZE, TYPE and "
                                       "COUNT lines differ in length.");
        std::vector<pcl::PCLPointField> fields;
        std::size_t bytes = 0;
        for (std::size_t i = 0; i < names.size(); ++i) {
          pcl::PCLPointField f;
          f.name = names[i];
          f.offset = static_cast<std::uint32_t>(bytes);
          f.count = 1;
          const char t = types[i];
          const std::size_t z = sizes[i];
          f.datatype = t == 'F'
                         ? (z == 8 ? pcl::PCLPointField::FLOAT64 : pcl::PCLPointField::FLOAT32)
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
        axesFrom(fields);
        rows = width * height;
        point_bytes = bytes;
        data_start = static_cast<std::uint64_t>(in.tellg());
        return true;
      }
    }
    throw RibbonFileError(path + " is not a valid pcd file: its header has no DATA line.");
  }

  /** A binary little-endian PLY whose first element is the vertices, without lists. */
  bool plyHeader()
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
        if (first_element && name != "vertex")
          return false;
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
        f.name = name;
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

  void open()
  {
    file = std::fopen(path.c_str(), "rb");
    if (!file)
      throw RibbonFileError("cannot read " + path + ": " + std::strerror(errno) + ".");
    std::fseek(file, 0, SEEK_END);
    const long size = std::ftell(file);
    if (size < 0 || static_cast<std::uint64_t>(size) < data_start + rows * point_bytes)
      throw RibbonFileError(path + " is truncated: it holds less data than its " +
                            std::to_string(rows) + " points need.");
  }
};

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
  return impl_->origin;
}

void
FilePointSource::rewind()
{
  impl_->next = 0;
  if (std::fseek(impl_->file, static_cast<long>(impl_->data_start), SEEK_SET) != 0)
    throw RibbonFileError("cannot read " + impl_->path + ": " + std::strerror(errno) + ".");
}

std::size_t
FilePointSource::read(float* xyz, std::size_t max)
{
  Impl& m = *impl_;
  const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(max, m.rows - m.next));
  if (n == 0)
    return 0;
  m.buffer.resize(n * m.point_bytes);
  if (std::fread(m.buffer.data(), m.point_bytes, n, m.file) != n)
    throw RibbonFileError(m.path + " is truncated or cannot be read after point " +
                          std::to_string(m.next) + ".");
  const std::uint8_t* data = m.buffer.data();
  for (std::size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a)
      xyz[3 * i + a] = valueAt(data + i * m.point_bytes + m.axis[a].offset, m.axis[a].datatype);
  m.next += n;
  return n;
}

CloudPointSource::CloudPointSource(const pcl::PCLPointCloud2& cloud, Eigen::Vector3f sensor_origin)
  : cloud_(cloud)
  , origin_(sensor_origin)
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
  if (cloud.data.size() < rows() * cloud.point_step)
    detail::throwInvalidInput("CloudPointSource: the cloud holds less data than its points need.");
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
      xyz[3 * i + a] = valueAt(data + i * cloud_.point_step + offset_[a], type_[a]);
  next_ += n;
  return n;
}

} // namespace pcl_ribbons
