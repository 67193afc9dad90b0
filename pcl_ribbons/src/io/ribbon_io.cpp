// Ribbon PLY files (saved whole or not at all, and loaded back exactly), the atomic file writer
// and the table of temporaries that a signal handler removes.
#include <pcl_ribbons/ribbon_io.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstddef>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <vector>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <pcl_ribbons/files.h>
#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_frame.h>
#include <pcl_ribbons/tiled_ribbons.h>

namespace pcl_ribbons {

namespace {

// The registered temporaries: fixed slots of fixed size, so that a signal handler reads them
// without allocating or locking. A slot is 0 (free), 1 (its path being written) or 2 (ready).
constexpr int temporary_slots = 64;
constexpr std::size_t temporary_path_bytes = 4096;
char temporary_path[temporary_slots][temporary_path_bytes];
std::atomic<int> temporary_state[temporary_slots];

} // namespace

int
registerTemporary(const std::string& path) noexcept
{
  if (path.size() >= temporary_path_bytes)
    return -1;
  for (int i = 0; i < temporary_slots; ++i) {
    int free = 0;
    if (!temporary_state[i].compare_exchange_strong(free, 1))
      continue;
    std::memcpy(temporary_path[i], path.c_str(), path.size() + 1);
    temporary_state[i].store(2);
    return i;
  }
  return -1;
}

void
unregisterTemporary(int slot) noexcept
{
  if (slot >= 0 && slot < temporary_slots)
    temporary_state[slot].store(0);
}

void
removeTemporaries() noexcept
{
  for (int i = 0; i < temporary_slots; ++i)
    if (temporary_state[i].load() == 2)
      ::unlink(temporary_path[i]);
}

std::string
temporaryPatternFor(const std::string& path)
{
  const auto slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "" : path.substr(0, slash + 1);
  std::string base = slash == std::string::npos ? path : path.substr(slash + 1);
  const long longest = ::pathconf(dir.empty() ? "." : dir.c_str(), _PC_NAME_MAX);
  const std::size_t most = longest > 8 ? static_cast<std::size_t>(longest) : 255;
  if (base.size() + 8 > most) // "." and ".XXXXXX" around it
    base.resize(most - 8);
  return dir + "." + base + ".XXXXXX";
}

AtomicFile::AtomicFile(const std::string& path)
  : path_(path)
{
  tmp_ = temporaryPatternFor(path);
  fd_ = ::mkstemp(&tmp_[0]);
  if (fd_ < 0)
    throw RibbonFileError("cannot write " + path + ": " + std::strerror(errno) + ".");
  slot_ = registerTemporary(tmp_);
}

AtomicFile::~AtomicFile()
{
  if (fd_ >= 0) {
    ::close(fd_);
    ::unlink(tmp_.c_str());
  }
  unregisterTemporary(slot_);
}

void
AtomicFile::fail(const std::string& why)
{
  ::close(fd_);
  fd_ = -1;
  ::unlink(tmp_.c_str());
  unregisterTemporary(slot_);
  slot_ = -1;
  throw RibbonFileError("cannot write " + path_ + ": " + why + ".");
}

void
AtomicFile::write(const void* data, std::size_t bytes)
{
  const char* at = static_cast<const char*>(data);
  std::size_t done = 0;
  while (done < bytes) {
    const ssize_t w = ::write(fd_, at + done, bytes - done);
    if (w < 0 && errno == EINTR)
      continue;
    if (w <= 0)
      fail(w < 0 ? std::strerror(errno) : "the disk refused the data");
    done += static_cast<std::size_t>(w);
  }
}

void
AtomicFile::commit()
{
  if (::fchmod(fd_, 0644) != 0 || ::fsync(fd_) != 0)
    fail(std::strerror(errno));
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp_.c_str());
    throw RibbonFileError("cannot write " + path_ + ": " + why + ".");
  }
  if (std::rename(tmp_.c_str(), path_.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp_.c_str());
    unregisterTemporary(slot_);
    slot_ = -1;
    throw RibbonFileError("cannot write " + path_ + ": " + why + ".");
  }
  unregisterTemporary(slot_); // renamed: its name is the output's now
  slot_ = -1;
}

void
writeFileAtomically(const std::string& path, const std::string& bytes)
{
  AtomicFile file(path);
  file.write(bytes);
  file.commit();
}

namespace {

// The vertex properties after x y z: name and PLY type.
struct Field
{
  const char* name;
  const char* type;
};
constexpr Field frame_fields[] = {
  { "normal_x", "float" }, { "normal_y", "float" }, { "normal_z", "float" },  { "u_x", "float" },
  { "u_y", "float" },      { "u_z", "float" },      { "v_x", "float" },       { "v_y", "float" },
  { "v_z", "float" },      { "scale", "float" },    { "curvature", "float" }, { "left", "int" },
  { "right", "int" },      { "up", "int" },         { "down", "int" },        { "valid", "uchar" },
  { "oriented", "uchar" }
};
constexpr std::size_t vertex_bytes = 3 * 4 + 11 * 4 + 4 * 4 + 2;

/** Copies values one after the other into a buffer large enough for them. */
struct Packer
{
  char* at;

  template<typename T>
  void put(T v)
  {
    std::memcpy(at, &v, sizeof(T));
    at += sizeof(T);
  }
};

/** Reads exactly n bytes or explains where the file ended. */
class Reader
{
public:
  Reader(const std::string& path, std::string data)
    : path_(path)
    , data_(std::move(data))
  {
  }

  std::string line()
  {
    const auto end = data_.find('\n', pos_);
    if (end == std::string::npos)
      throw RibbonFileError(path_ +
                            " is not a ribbon PLY file: its header has no end_header line.");
    std::string l = data_.substr(pos_, end - pos_);
    pos_ = end + 1;
    if (!l.empty() && l.back() == '\r')
      l.pop_back();
    return l;
  }

  template<typename T>
  T get(const char* what)
  {
    if (pos_ + sizeof(T) > data_.size())
      throw RibbonFileError(path_ + " is truncated: it ends inside " + what + ".");
    T v;
    std::memcpy(&v, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }

  std::size_t remaining() const { return data_.size() - pos_; }

private:
  std::string path_;
  std::string data_;
  std::size_t pos_ = 0;
};

void
expectLine(Reader& r, const std::string& want, const std::string& path)
{
  const std::string got = r.line();
  if (got != want)
    throw RibbonFileError(path + " is not a ribbon PLY file of this layout: expected \"" + want +
                          "\" in the header, found \"" + got + "\".");
}

std::string
plyHeader(std::uint64_t rows, std::uint64_t ribbons, const Eigen::Vector3d& origin)
{
  std::ostringstream h;
  h << "ply\nformat binary_little_endian 1.0\ncomment pcl_ribbons ribbons\n";
  if (origin != Eigen::Vector3d::Zero()) {
    char line[160];
    std::snprintf(
      line, sizeof line, "comment origin %.17g %.17g %.17g\n", origin.x(), origin.y(), origin.z());
    h << line;
  }
  h << "element vertex " << rows << "\n"
    << "property float x\nproperty float y\nproperty float z\n";
  for (const auto& f : frame_fields)
    h << "property " << f.type << " " << f.name << "\n";
  h << "element ribbon " << ribbons << "\n"
    << "property uchar direction\nproperty list int int vertex_indices\nend_header\n";
  return h.str();
}

} // namespace

Eigen::Vector3d
doubleCoordinatesOrigin(const Eigen::Vector3d& first)
{
  if (!first.allFinite() || first.cwiseAbs().maxCoeff() <= 1000.0)
    return Eigen::Vector3d::Zero();
  return first.array().round().matrix();
}

void
saveRibbonsPLY(const std::string& path,
               const RibbonGraph& graph,
               const std::vector<std::shared_ptr<const RibbonSet>>& sets)
{
  saveRibbonsPLY(path, graph, sets, Eigen::Vector3d::Zero());
}

void
saveRibbonsPLY(const std::string& path,
               const RibbonGraph& graph,
               const std::vector<std::shared_ptr<const RibbonSet>>& sets,
               const Eigen::Vector3d& origin)
{
  graph.checkSets(sets);
  std::size_t ribbons = 0;
  for (const auto& set : sets)
    ribbons += set->size();
  const std::size_t rows = graph.rows();
  // Written in blocks as they are packed (no copy of the file nor of the frame cloud in memory),
  // each value copied to its place in the block rather than appended to a string.
  AtomicFile file(path);
  file.write(plyHeader(rows, ribbons, origin));
  // The size of a block: chosen as measured: docs/tuning.md.
  constexpr std::size_t block_bytes = std::size_t{ 4 } << 20;
  std::vector<char> block(block_bytes);
  // Vertices are the rows of the RibbonFrame cloud (links as row numbers), as a PCL user sees
  // them; a row without a node (a non-finite point) or without a frame is written as
  // RibbonEstimation writes it (detail::writeFrameRows): NaN frame, links to itself.
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::size_t rows_per_block = block_bytes / vertex_bytes;
  for (std::size_t first = 0; first < rows; first += rows_per_block) {
    const std::size_t last = std::min(rows, first + rows_per_block);
    Packer out{ block.data() };
    for (std::size_t r = first; r < last; ++r) {
      const index_t node = graph.node[r];
      const Eigen::Vector3f x = node >= 0 ? graph.xyz[node] : Eigen::Vector3f::Constant(nan);
      out.put(x.x());
      out.put(x.y());
      out.put(x.z());
      if (node >= 0 && graph.valid[node]) {
        for (const Eigen::Vector3f* a : { &graph.normal[node], &graph.u[node], &graph.v[node] })
          for (int c = 0; c < 3; ++c)
            out.put((*a)[c]);
        out.put(graph.scale[node]);
        out.put(graph.curvature[node]);
        for (const std::vector<index_t>* link :
             { &graph.left, &graph.right, &graph.up, &graph.down })
          out.put(static_cast<std::int32_t>(graph.row[(*link)[node]]));
        out.put(std::uint8_t{ 1 });
        out.put(graph.oriented[node]);
      }
      else {
        for (int c = 0; c < 11; ++c)
          out.put(nan);
        for (int c = 0; c < 4; ++c)
          out.put(static_cast<std::int32_t>(r));
        out.put(std::uint8_t{ 0 });
        out.put(std::uint8_t{ 0 });
      }
    }
    file.write(block.data(), static_cast<std::size_t>(out.at - block.data()));
  }
  for (const auto& set : sets) {
    Packer out{ block.data() };
    const auto used = [&] { return static_cast<std::size_t>(out.at - block.data()); };
    for (std::size_t r = 0; r < set->size(); ++r) {
      const RibbonView rib = (*set)[r];
      const std::size_t bytes = 5 + 4 * rib.size();
      if (used() + bytes > block.size()) {
        file.write(block.data(), used());
        if (bytes > block.size())
          block.resize(bytes);
        out.at = block.data();
      }
      out.put(static_cast<std::uint8_t>(set->direction));
      out.put(static_cast<std::int32_t>(rib.size()));
      for (const index_t p : rib)
        out.put(static_cast<std::int32_t>(graph.row[p]));
    }
    file.write(block.data(), used());
  }
  file.commit();
}

RibbonFileContents
loadRibbonsPLY(const std::string& path)
{
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw RibbonFileError("cannot open " + path + ": " + std::strerror(errno) + ".");
  std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  Reader r(path, std::move(data));
  if (r.line() != "ply")
    throw RibbonFileError(path + " is not a PLY file: it does not start with \"ply\".");
  expectLine(r, "format binary_little_endian 1.0", path);
  std::string l = r.line();
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  while (l.rfind("comment", 0) == 0 || l.rfind("obj_info", 0) == 0) {
    double o[3];
    if (std::sscanf(l.c_str(), "comment origin %lf %lf %lf", &o[0], &o[1], &o[2]) == 3) {
      origin = Eigen::Vector3d(o[0], o[1], o[2]);
      if (!origin.allFinite())
        throw RibbonFileError(path + " has an origin that is not three finite numbers: \"" + l +
                              "\".");
    }
    l = r.line();
  }
  long long vertices = -1, ribbons = -1;
  if (std::sscanf(l.c_str(), "element vertex %lld", &vertices) != 1 || vertices < 0)
    throw RibbonFileError(
      path + " is not a ribbon PLY file: expected \"element vertex N\", found \"" + l + "\".");
  for (const char* xyz : { "x", "y", "z" })
    expectLine(r, std::string("property float ") + xyz, path);
  for (const auto& f : frame_fields)
    expectLine(r, std::string("property ") + f.type + " " + f.name, path);
  l = r.line();
  if (std::sscanf(l.c_str(), "element ribbon %lld", &ribbons) != 1 || ribbons < 0)
    throw RibbonFileError(
      path + " is not a ribbon PLY file: expected \"element ribbon M\", found \"" + l + "\".");
  expectLine(r, "property uchar direction", path);
  expectLine(r, "property list int int vertex_indices", path);
  expectLine(r, "end_header", path);
  if (r.remaining() < static_cast<unsigned long long>(vertices) * vertex_bytes)
    throw RibbonFileError(path + " is truncated: the header promises " + std::to_string(vertices) +
                          " vertices but the file holds " +
                          std::to_string(r.remaining() / vertex_bytes) + ".");

  const auto n = static_cast<std::size_t>(vertices);
  std::vector<Eigen::Vector3f> xyz(n);
  pcl::PointCloud<RibbonFrame> frames;
  frames.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (int a = 0; a < 3; ++a)
      xyz[i][a] = r.get<float>("a vertex");
    RibbonFrame& f = frames[i];
    for (float* v : { &f.normal_x,
                      &f.normal_y,
                      &f.normal_z,
                      &f.u_x,
                      &f.u_y,
                      &f.u_z,
                      &f.v_x,
                      &f.v_y,
                      &f.v_z,
                      &f.scale,
                      &f.curvature })
      *v = r.get<float>("a vertex");
    for (std::int32_t* v : { &f.left, &f.right, &f.up, &f.down }) {
      *v = r.get<std::int32_t>("a vertex");
      if (*v < 0 || static_cast<std::size_t>(*v) >= n)
        throw RibbonFileError(path + ": vertex " + std::to_string(i) + " links to vertex " +
                              std::to_string(*v) + ", outside the " + std::to_string(n) +
                              " vertices.");
    }
    f.valid = r.get<std::uint8_t>("a vertex");
    f.oriented = r.get<std::uint8_t>("a vertex");
  }
  RibbonFileContents c;
  c.graph = makeRibbonGraph(xyz, frames);
  const RibbonGraph& g = c.graph;
  const std::size_t nodes = g.size();

  RibbonSet sets[2];
  sets[0].reset(RibbonDirection::u, nodes);
  sets[1].reset(RibbonDirection::v, nodes);
  bool present[2] = { false, false };
  std::vector<index_t> rib;
  for (long long k = 0; k < ribbons; ++k) {
    const auto dir = r.get<std::uint8_t>("a ribbon");
    if (dir > 1)
      throw RibbonFileError(path + ": ribbon " + std::to_string(k) + " has direction " +
                            std::to_string(dir) + "; only 0 (u) and 1 (v) exist.");
    const auto len = r.get<std::int32_t>("a ribbon");
    if (len <= 0 || static_cast<std::size_t>(len) > n)
      throw RibbonFileError(path + ": ribbon " + std::to_string(k) + " claims " +
                            std::to_string(len) + " points; a ribbon has 1 to " +
                            std::to_string(n) + ".");
    rib.resize(static_cast<std::size_t>(len));
    for (auto& p : rib) {
      p = r.get<std::int32_t>("a ribbon");
      if (p < 0 || static_cast<std::size_t>(p) >= n)
        throw RibbonFileError(path + ": ribbon " + std::to_string(k) + " names vertex " +
                              std::to_string(p) + " but the file has " + std::to_string(n) +
                              " vertices.");
      const index_t row = p;
      p = g.node[row];
      if (p < 0)
        throw RibbonFileError(path + ": ribbon " + std::to_string(k) + " names vertex " +
                              std::to_string(row) + ", which has no finite position.");
      if (sets[dir].ribbon_of[p] >= 0)
        throw RibbonFileError(path + ": vertex " + std::to_string(row) + " is in two " +
                              (dir ? "v" : "u") + "-ribbons.");
      sets[dir].ribbon_of[p] = 0; // marks it taken until append() writes the real id
    }
    sets[dir].append(rib.data(), rib.size());
    present[dir] = true;
  }
  if (r.remaining() != 0)
    throw RibbonFileError(path + " has " + std::to_string(r.remaining()) +
                          " bytes after its last ribbon: it is not a ribbon PLY file.");
  for (int d = 0; d < 2; ++d)
    if (present[d])
      c.sets.push_back(std::move(sets[d]));
  c.origin = origin;
  return c;
}

// A FrameRow is a vertex of the PLY as it lies in memory (floats, then ints, then bytes).
static_assert(offsetof(FrameRow, left) == 14 * 4 &&
                offsetof(FrameRow, oriented) == vertex_bytes - 1,
              "FrameRow must be laid out as a ribbon PLY vertex");

struct RibbonPlyWriter::Impl
{
  explicit Impl(const std::string& p)
    : path(p)
  {
  }

  void put(const void* data, std::size_t bytes)
  {
    if (bytes == 0)
      return; // an empty ribbon's data() may be null, which memcpy must not be given
    if (used + bytes > block.size()) {
      file->write(block.data(), used);
      used = 0;
      if (bytes > block.size())
        block.resize(bytes);
    }
    std::memcpy(block.data() + used, data, bytes);
    used += bytes;
  }

  std::string path;
  std::unique_ptr<AtomicFile> file;
  std::vector<char> block = std::vector<char>(std::size_t{ 4 } << 20);
  std::size_t used = 0;
  std::uint64_t rows = 0, ribbons = 0, rows_given = 0, ribbons_given = 0;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
};

RibbonPlyWriter::RibbonPlyWriter(const std::string& path)
  : impl_(std::make_unique<Impl>(path))
{
}

RibbonPlyWriter::RibbonPlyWriter(const std::string& path, const Eigen::Vector3d& origin)
  : impl_(std::make_unique<Impl>(path))
{
  impl_->origin = origin;
}

RibbonPlyWriter::~RibbonPlyWriter() = default;

void
RibbonPlyWriter::begin(std::uint64_t rows, std::uint64_t ribbons)
{
  impl_->file = std::make_unique<AtomicFile>(impl_->path);
  impl_->rows = rows;
  impl_->ribbons = ribbons;
  const std::string h = plyHeader(rows, ribbons, impl_->origin);
  impl_->put(h.data(), h.size());
}

void
RibbonPlyWriter::frames(const FrameRow* rows, std::size_t count)
{
  if (!impl_->file || impl_->ribbons_given > 0)
    throw RibbonFileError("cannot write " + impl_->path + ": rows given out of order.");
  for (std::size_t i = 0; i < count; ++i)
    impl_->put(&rows[i], vertex_bytes);
  impl_->rows_given += count;
}

void
RibbonPlyWriter::ribbon(RibbonDirection direction, const index_t* rows, std::size_t count)
{
  if (!impl_->file || impl_->rows_given != impl_->rows)
    throw RibbonFileError("cannot write " + impl_->path + ": a ribbon given before all rows.");
  const auto d = static_cast<std::uint8_t>(direction);
  const auto c = static_cast<std::int32_t>(count);
  impl_->put(&d, 1);
  impl_->put(&c, 4);
  impl_->put(rows, 4 * count);
  ++impl_->ribbons_given;
}

void
RibbonPlyWriter::commit()
{
  if (!impl_->file || impl_->rows_given != impl_->rows || impl_->ribbons_given != impl_->ribbons)
    throw RibbonFileError("cannot write " + impl_->path + ": " + std::to_string(impl_->rows_given) +
                          " rows and " + std::to_string(impl_->ribbons_given) +
                          " ribbons were given, not the " + std::to_string(impl_->rows) + " and " +
                          std::to_string(impl_->ribbons) + " promised.");
  impl_->file->write(impl_->block.data(), impl_->used);
  impl_->used = 0;
  impl_->file->commit();
  impl_->file.reset();
}

} // namespace pcl_ribbons
