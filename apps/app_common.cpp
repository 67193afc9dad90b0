// Running a tool: failures into one line and an exit code, progress on stderr, the memory check.
#include "app_common.h"
#include "app_internal.h"
#include "output_files.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>

#include <sys/resource.h>
#include <unistd.h>

#include <pcl_ribbons/errors.h>

namespace ribbons_app {

double
now()
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

int
runTool(const char* tool, const std::function<int()>& body)
{
  installSignalCleanup(); // a run stopped by Ctrl-C leaves no temporary beside its outputs
  try {
    return body();
  } catch (const Failure& f) {
    std::fprintf(stderr, "%s: %s\n", tool, f.what());
    return f.code;
  } catch (const pcl_ribbons::RibbonFileError& e) {
    std::fprintf(stderr, "%s: %s\n", tool, e.what());
    return unwritable_output;
  } catch (const pcl_ribbons::RenderError& e) {
    std::fprintf(stderr, "%s: %s\n", tool, e.what());
    return no_display;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "%s: not enough memory for %zu points.\n", tool, current_points);
    return out_of_memory;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: unexpected failure: %s\n", tool, e.what());
    return internal;
  }
}

Progress::Progress(bool quiet, bool verbose)
  : show_(!quiet && ::isatty(STDERR_FILENO))
  , verbose_(verbose && !quiet)
{
}

void
Progress::stage(const std::string& what)
{
  current_ = what;
  started_ = now();
  if (show_)
    std::fprintf(stderr, "  %s ...", what.c_str());
  else if (verbose_)
    std::fprintf(stderr, "%s\n", what.c_str());
  std::fflush(stderr);
}

void
Progress::done()
{
  if (show_)
    std::fprintf(stderr, " %.2f s\n", now() - started_);
}

void
Progress::detail(const std::string& what) const
{
  if (verbose_)
    std::fprintf(stderr, "  %s\n", what.c_str());
}

std::size_t current_points = 0;

namespace {

/** The bytes a point and a neighbour slot take at most: chosen as measured: docs/tuning.md. */
constexpr long double bytes_a_point = 600.0L, bytes_a_neighbour = 8.0L;

} // namespace

double
onePieceBytes(std::uint64_t points, std::uint64_t point_bytes, const PipelineOptions& po)
{
  const long double neighbours = static_cast<long double>(std::max(po.k, po.wide_k));
  return static_cast<double>(static_cast<long double>(points) *
                             (bytes_a_point + bytes_a_neighbour * neighbours + point_bytes));
}

void
checkMemory(std::size_t points, std::size_t file_bytes, std::size_t neighbours)
{
  const long double need =
    static_cast<long double>(points) * (bytes_a_point + bytes_a_neighbour * neighbours) +
    static_cast<long double>(file_bytes);
  long double available = 0;
  std::ifstream meminfo("/proc/meminfo");
  std::string key;
  long double kb = 0;
  std::string unit;
  while (meminfo >> key >> kb >> unit)
    if (key == "MemAvailable:")
      available = kb * 1024.0L;
  if (available == 0)
    available = static_cast<long double>(::sysconf(_SC_PHYS_PAGES)) * ::sysconf(_SC_PAGESIZE);
  struct rlimit lim;
  if (::getrlimit(RLIMIT_AS, &lim) == 0 && lim.rlim_cur != RLIM_INFINITY)
    available = std::min(available, static_cast<long double>(lim.rlim_cur) * 0.8L);
  if (available > 0 && need > available) {
    char b[320];
    std::snprintf(b,
                  sizeof b,
                  "not enough memory for %zu points: about %.1f GB needed, %.1f GB available "
                  "(pcd_to_ribbons --tile-size 0 makes ribbons in the memory there is).",
                  points,
                  static_cast<double>(need / 1e9L),
                  static_cast<double>(available / 1e9L));
    throw Failure(out_of_memory, b);
  }
}

} // namespace ribbons_app
