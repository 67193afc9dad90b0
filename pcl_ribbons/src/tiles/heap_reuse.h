// Internal to the tiles: large blocks kept in the heap from tile to tile while the rounds run
// (TiledParams::reuse_tile_pages; docs/design.md, "A tile's pages").
#pragma once

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace pcl_ribbons {
namespace tiles {

/**
 * While alive (and asked for), glibc's malloc takes every block from the heap instead of giving
 * each large one pages of its own (mmap), and does not give the heap's free top back: a tile's
 * buffers then land on the pages the tile before freed, already mapped, instead of fresh pages
 * the kernel must fault in and zero. At its end glibc's default limits are set back and the free
 * pages returned (malloc_trim). malloc's settings are the whole process's, hence opt-in. Elsewhere
 * than glibc it does nothing.
 */
class HeapReuse
{
public:
  explicit HeapReuse(bool on)
    : on_(on)
  {
#if defined(__GLIBC__)
    if (on_) {
      mallopt(M_MMAP_MAX, 0);
      mallopt(M_TRIM_THRESHOLD, -1); // -1: no trimming at all (mallopt(3))
    }
#endif
  }
  ~HeapReuse()
  {
#if defined(__GLIBC__)
    if (on_) {
      mallopt(M_MMAP_MAX, default_mmap_max);
      mallopt(M_TRIM_THRESHOLD, default_trim_threshold);
      malloc_trim(0);
    }
#endif
  }
  HeapReuse(const HeapReuse&) = delete;
  HeapReuse& operator=(const HeapReuse&) = delete;

private:
  // glibc's defaults (malloc/malloc.c: DEFAULT_MMAP_MAX, DEFAULT_TRIM_THRESHOLD).
  static constexpr int default_mmap_max = 65536;
  static constexpr int default_trim_threshold = 128 * 1024;
  bool on_;
};

} // namespace tiles
} // namespace pcl_ribbons
