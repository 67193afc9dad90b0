// Scratch files of a tiled run's writers (the picture, the level of detail, the VTP): unlinked as
// soon as made in the run's --temp-dir, so nothing stays behind whatever happens.
#pragma once

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/tiled_ribbons.h>

namespace ribbons_app {

/** A row's frame (as a scratch file of FrameRows holds it) as node `i` of `g`; no k1, k2. */
inline void
nodeFromRow(pcl_ribbons::RibbonGraph& g, std::size_t i, const pcl_ribbons::FrameRow& f)
{
  g.xyz[i] = Eigen::Vector3f(f.x, f.y, f.z);
  g.normal[i] = Eigen::Vector3f(f.normal[0], f.normal[1], f.normal[2]);
  g.u[i] = Eigen::Vector3f(f.u[0], f.u[1], f.u[2]);
  g.v[i] = Eigen::Vector3f(f.v[0], f.v[1], f.v[2]);
  g.scale[i] = f.scale;
  g.curvature[i] = f.curvature;
  g.k1[i] = g.k2[i] = std::numeric_limits<float>::quiet_NaN();
  g.valid[i] = f.valid;
  g.oriented[i] = f.oriented;
}

/**
 * A file in `dir` written at its end and read back at offsets or mapped. `what` names it in the
 * sentences of its failures ("the picture's frames"). Throws RibbonFileError.
 */
class Scratch
{
public:
  Scratch(const std::string& dir, const std::string& what)
    : dir_(dir)
    , what_(what)
  {
    std::string name = dir + "/.pcl_ribbons_scratch_XXXXXX";
    fd_ = ::mkstemp(name.data());
    if (fd_ < 0)
      throw pcl_ribbons::RibbonFileError("cannot make a scratch file for " + what + " in " + dir +
                                         ": " + std::strerror(errno) + ".");
    ::unlink(name.c_str());
  }
  ~Scratch()
  {
    unmap();
    ::close(fd_);
  }
  Scratch(const Scratch&) = delete;
  Scratch& operator=(const Scratch&) = delete;

  std::uint64_t size() const { return size_; }

  void append(const void* data, std::size_t bytes)
  {
    const char* p = static_cast<const char*>(data);
    while (bytes > 0) {
      const ssize_t w = ::pwrite(fd_, p, bytes, static_cast<off_t>(size_));
      if (w < 0 && errno == EINTR)
        continue;
      if (w <= 0)
        throw pcl_ribbons::RibbonFileError("cannot keep " + what_ + " in " + dir_ + ": " +
                                           std::strerror(w < 0 ? errno : ENOSPC) + ".");
      p += w;
      bytes -= static_cast<std::size_t>(w);
      size_ += static_cast<std::uint64_t>(w);
    }
  }

  void readAt(std::uint64_t at, void* data, std::size_t bytes) const
  {
    char* p = static_cast<char*>(data);
    while (bytes > 0) {
      const ssize_t r = ::pread(fd_, p, bytes, static_cast<off_t>(at));
      if (r < 0 && errno == EINTR)
        continue;
      if (r <= 0)
        throw pcl_ribbons::RibbonFileError("cannot read back " + what_ + " from " + dir_ + ".");
      p += r;
      at += static_cast<std::uint64_t>(r);
      bytes -= static_cast<std::size_t>(r);
    }
  }

  /** The whole file mapped for reading (null where empty); valid until unmap or destruction. */
  const void* map()
  {
    if (map_ || size_ == 0)
      return map_;
    void* p = ::mmap(nullptr, static_cast<std::size_t>(size_), PROT_READ, MAP_SHARED, fd_, 0);
    if (p == MAP_FAILED)
      throw pcl_ribbons::RibbonFileError("cannot read back " + what_ + " from " + dir_ + ": " +
                                         std::strerror(errno) + ".");
    map_ = p;
    mapped_ = static_cast<std::size_t>(size_);
    return map_;
  }
  void unmap()
  {
    if (map_)
      ::munmap(map_, mapped_);
    map_ = nullptr;
  }

private:
  int fd_ = -1;
  std::string dir_, what_;
  std::uint64_t size_ = 0;
  void* map_ = nullptr;
  std::size_t mapped_ = 0;
};

/**
 * Gives back to the page cache the pages of a mapped file of frame rows read so far, in steps of
 * 64 MB: a pass reads rows in increasing order, so what lies before its last row is done with.
 */
struct PageRelease
{
  const pcl_ribbons::FrameRow* map;
  std::size_t bytes;
  std::size_t released = 0;

  void upTo(pcl_ribbons::index_t row)
  {
    constexpr std::size_t step = std::size_t{ 64 } << 20;
    const std::size_t at = static_cast<std::size_t>(row) * sizeof(pcl_ribbons::FrameRow);
    if (at >= released + step)
      give(at / step * step);
  }
  /** Gives back every page read, and starts again from the top for the next pass. */
  void all()
  {
    give(bytes);
    released = 0;
  }
  void give(std::size_t end)
  {
    const std::size_t page = static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
    end = std::min(bytes, end) / page * page;
    if (map && end > released)
      ::madvise(const_cast<char*>(reinterpret_cast<const char*>(map)) + released,
                end - released,
                MADV_DONTNEED);
    released = std::max(released, end);
  }
};

} // namespace ribbons_app
