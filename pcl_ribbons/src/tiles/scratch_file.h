// Internal to the library's sources (not installed): an unlinked scratch file, read and written
// at offsets, that the tiled pipeline's bins and buckets and a compressed PCD's decoded fields use.
#pragma once

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <string>

#include <fcntl.h>
#include <unistd.h>

#include <pcl_ribbons/errors.h>

namespace pcl_ribbons {
namespace detail {

/** memcpy for buffers that may be empty: an empty vector's data() may be null, which memcpy must
 *  never be given, even for zero bytes. */
inline void
copyBytes(void* to, const void* from, std::size_t bytes)
{
  if (bytes > 0)
    std::memcpy(to, from, bytes);
}

/** A scratch file in the work directory, gone when this goes (or the process dies: unlinked). */
class ScratchFile
{
public:
  explicit ScratchFile(const std::string& dir)
  {
    std::string path = (dir.empty() ? std::string("/tmp") : dir) + "/.pcl_ribbons_tiles.XXXXXX";
    fd_ = ::mkstemp(&path[0]);
    if (fd_ < 0)
      throw RibbonFileError("cannot make a temporary file in " + dir + ": " + std::strerror(errno) +
                            ".");
    ::unlink(path.c_str()); // nothing is left behind, whatever happens
    dir_ = dir;
  }
  ~ScratchFile() { ::close(fd_); }
  ScratchFile(const ScratchFile&) = delete;
  ScratchFile& operator=(const ScratchFile&) = delete;

  std::uint64_t append(const void* data, std::size_t bytes)
  {
    const std::uint64_t at = size_;
    writeAt(at, data, bytes);
    return at;
  }

  void writeAt(std::uint64_t at, const void* data, std::size_t bytes)
  {
    const char* p = static_cast<const char*>(data);
    std::size_t done = 0;
    while (done < bytes) {
      const ssize_t w = ::pwrite(fd_, p + done, bytes - done, static_cast<off_t>(at + done));
      if (w < 0 && errno == EINTR)
        continue;
      if (w <= 0)
        throw RibbonFileError("cannot write a temporary file in " + dir_ + ": " +
                              (w < 0 ? std::strerror(errno) : "the disk refused the data") + ".");
      done += static_cast<std::size_t>(w);
    }
    size_ = std::max(size_, at + bytes);
  }

  void readAt(std::uint64_t at, void* data, std::size_t bytes) const
  {
    char* p = static_cast<char*>(data);
    std::size_t done = 0;
    while (done < bytes) {
      const ssize_t r = ::pread(fd_, p + done, bytes - done, static_cast<off_t>(at + done));
      if (r < 0 && errno == EINTR)
        continue;
      if (r <= 0)
        throw RibbonFileError("cannot read back a temporary file in " + dir_ + ".");
      done += static_cast<std::size_t>(r);
    }
  }

  /**
   * Bytes never read again: their pages go (a hole punched in the file), so that the page cache
   * neither keeps them nor writes them to disk. Where the file system cannot, they stay.
   */
  void release(std::uint64_t at, std::uint64_t bytes)
  {
#if defined(FALLOC_FL_PUNCH_HOLE)
    (void)::fallocate(fd_,
                      FALLOC_FL_PUNCH_HOLE | FALLOC_FL_KEEP_SIZE,
                      static_cast<off_t>(at),
                      static_cast<off_t>(bytes));
#else
    (void)at;
    (void)bytes;
#endif
  }

private:
  int fd_ = -1;
  std::string dir_;
  std::uint64_t size_ = 0;
};

} // namespace detail
} // namespace pcl_ribbons
