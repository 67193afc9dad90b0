// What every part of the library shares: its errors, thread counts and large buffers.
#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/errors.h>

#include <algorithm>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace pcl_ribbons {
namespace detail {

void
throwInvalidInput(const std::string& what)
{
  throw InvalidInputError(what);
}

void
touchPages(void* data, std::size_t bytes, int threads) noexcept
{
  if (data == nullptr || threads < 2 || bytes < large_buffer_bytes)
    return;
  // One byte a 4 KiB page, in blocks of 512 pages (2 MiB) so that each thread's faults stay
  // together.
  constexpr std::size_t page = 4096;
  auto* const bytes_at = static_cast<volatile unsigned char*>(data);
  const auto pages = static_cast<std::ptrdiff_t>((bytes + page - 1) / page);
#pragma omp parallel for num_threads(threads) schedule(static, 512)
  for (std::ptrdiff_t i = 0; i < pages; ++i)
    bytes_at[static_cast<std::size_t>(i) * page] = 0;
}

} // namespace detail

int
resolveThreadCount(thread_count requested)
{
#ifdef _OPENMP
  if (requested == 0)
    return std::max(1, omp_get_num_procs());
  return static_cast<int>(std::min<thread_count>(requested, 1024));
#else
  (void)requested;
  return 1;
#endif
}

} // namespace pcl_ribbons
