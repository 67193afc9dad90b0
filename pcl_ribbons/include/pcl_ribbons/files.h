/**
 * \file files.h
 * \brief Writing a file whole or not at all, and the temporaries a stopped run must not leave.
 */
#pragma once

#include <cstddef>
#include <string>

#include <pcl_ribbons/types.h>

namespace pcl_ribbons {

/**
 * \brief Records a temporary file's path (the writers' and the tools' temporaries beside their
 * outputs) so that removeTemporaries() can take it away if the process is stopped by a signal.
 * Returns its slot for unregisterTemporary(), or -1 where all 64 slots are taken or the path is
 * longer than 4095 bytes (the file is then only removed the usual ways).
 */
PCL_RIBBONS_EXPORT int registerTemporary(const std::string& path) noexcept;

/** \brief Forgets a slot of registerTemporary() (-1: nothing), once its file is renamed or gone. */
PCL_RIBBONS_EXPORT void unregisterTemporary(int slot) noexcept;

/**
 * \brief Unlinks every registered temporary. Async-signal-safe: for a SIGINT or SIGTERM handler
 * (the tools install one), so that a run stopped half-way leaves no temporary beside its outputs.
 */
PCL_RIBBONS_EXPORT void removeTemporaries() noexcept;

/**
 * \brief The mkstemp pattern of a temporary beside path: its directory, then "." + its name +
 * ".XXXXXX", the name shortened so that the temporary's name is no longer than the longest name
 * the file system takes (wherever path's name fits, its temporary's fits).
 */
PCL_RIBBONS_EXPORT std::string temporaryPatternFor(const std::string& path);

/**
 * \brief Writes `bytes` to a fresh temporary in path's directory (mkstemp: never an existing
 * file or link), fsyncs it and renames it over path. Throws RibbonFileError; on failure the
 * temporary is removed and path is left as it was.
 */
PCL_RIBBONS_EXPORT void writeFileAtomically(const std::string& path, const std::string& bytes);

/**
 * \brief A file written whole or not at all, in blocks as they are made (so that a large file
 * needs no copy of itself in memory): a fresh temporary in path's directory (mkstemp), renamed
 * over path by commit() after an fsync. Destroyed uncommitted, the temporary goes and path is
 * left as it was. Every failure throws RibbonFileError naming path.
 */
class PCL_RIBBONS_EXPORT AtomicFile
{
public:
  explicit AtomicFile(const std::string& path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  /** Appends `bytes` bytes (pass large blocks: each is one write call). */
  void write(const void* data, std::size_t bytes);
  void write(const std::string& bytes) { write(bytes.data(), bytes.size()); }
  /** fsync, close, rename over path. */
  void commit();

private:
  [[noreturn]] void fail(const std::string& why);

  std::string path_, tmp_;
  int fd_ = -1;
  int slot_ = -1; ///< registerTemporary's
};

} // namespace pcl_ribbons
