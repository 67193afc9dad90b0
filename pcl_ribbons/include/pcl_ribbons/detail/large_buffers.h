/**
 * \file detail/large_buffers.h
 * \brief Sizing and first touching the large per-point buffers of the pipeline.
 *
 * Every stage writes a few fresh buffers of one to a hundred bytes a point. At a million points
 * the first touch of that memory (the kernel's page faults and zeroing, and on a virtual machine
 * its host's backing of pages it had taken back) can cost more than the arithmetic. The stages
 * reserve their large buffers first and touch the fresh pages on every thread (touchPages)
 * before a serial pass fills them. They do not ask for transparent huge pages: on the virtual
 * machines measured, a huge page comes from a free 2 MiB block, which is just what the host has
 * taken back, and touching it was slower than touching 4 KiB pages (docs/benchmarks.md,
 * "First touch").
 */
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <utility>
#include <vector>

#include <pcl_ribbons/types.h>

namespace pcl_ribbons {
namespace detail {

/**
 * \brief Buffers smaller than this are not touched in parallel (a thread's block is 2 MiB);
 * chosen as measured: docs/tuning.md.
 */
constexpr std::size_t large_buffer_bytes = std::size_t{ 4 } << 20;

/**
 * \brief Writes one byte in every page of [data, data + bytes) on `threads` threads at once, so
 * that the first touch of fresh memory (the kernel's page faults, and on a virtual machine its
 * host's first touch of memory it had not backed) is paid in parallel rather than by the serial
 * pass that fills the buffer next (docs/benchmarks.md, "First touch"). For storage that holds no
 * objects yet (a vector's capacity past its size); does nothing for one thread or fewer than
 * large_buffer_bytes.
 */
PCL_RIBBONS_EXPORT void touchPages(void* data, std::size_t bytes, int threads) noexcept;

/**
 * \brief v.reserve(n). Call it before the resize or assign that first writes the buffer.
 */
template<typename Vector>
void
reserveLarge(Vector& v, std::size_t n)
{
  if (v.capacity() < n)
    v.reserve(n);
}

/** \brief v.resize(n) into a buffer reserved by reserveLarge. */
template<typename Vector>
void
resizeLarge(Vector& v, std::size_t n)
{
  reserveLarge(v, n);
  v.resize(n);
}

/** \brief v.assign(n, value) into a buffer reserved by reserveLarge. */
template<typename Vector, typename T>
void
assignLarge(Vector& v, std::size_t n, const T& value)
{
  reserveLarge(v, n);
  v.assign(n, value);
}

/**
 * \brief assignLarge with the fresh part of the buffer first touched on `threads` threads
 * (touchPages); the assignment itself then writes pages that are in memory already.
 */
template<typename Vector, typename T>
void
assignLarge(Vector& v, std::size_t n, const T& value, int threads)
{
  reserveLarge(v, n);
  touchPages(v.data() + v.size(), (v.capacity() - v.size()) * sizeof(*v.data()), threads);
  v.assign(n, value);
}

/** \brief resizeLarge with the fresh part of the buffer first touched on `threads` threads. */
template<typename Vector>
void
resizeLarge(Vector& v, std::size_t n, int threads)
{
  reserveLarge(v, n);
  touchPages(v.data() + v.size(), (v.capacity() - v.size()) * sizeof(*v.data()), threads);
  v.resize(n);
}

/**
 * \brief An allocator whose resize leaves new elements default-initialised (for floats and plain
 * structs: unwritten) instead of zeroed, for buffers that a parallel pass fills right after: the
 * zeroing would be a serial pass over the whole buffer, and its first touch of every page.
 */
template<typename T>
struct UninitialisedAllocator : std::allocator<T>
{
  template<typename U>
  struct rebind
  {
    using other = UninitialisedAllocator<U>;
  };
  UninitialisedAllocator() noexcept = default;
  template<typename U>
  UninitialisedAllocator(const UninitialisedAllocator<U>&) noexcept
  {
  }
  template<typename U>
  void construct(U* p) noexcept
  {
    ::new (static_cast<void*>(p)) U;
  }
  template<typename U, typename... Args>
  void construct(U* p, Args&&... args)
  {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

/** \brief A vector whose resize does not zero (UninitialisedAllocator). */
template<typename T>
using UninitialisedVector = std::vector<T, UninitialisedAllocator<T>>;

} // namespace detail
} // namespace pcl_ribbons
