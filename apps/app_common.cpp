// Running a tool: failures into one line and an exit code, progress on stderr, the memory check.
#include "app_common.h"
#include "app_internal.h"
#include "output_files.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>

#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <pcl_ribbons/errors.h>

namespace ribbons_app {

double
now()
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::string
printable(const std::string& text)
{
  std::string out;
  out.reserve(text.size());
  const auto escaped = [&out](unsigned char c) {
    char b[8];
    std::snprintf(b, sizeof b, "\\x%02x", c);
    out += b;
  };
  for (std::size_t i = 0; i < text.size();) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c < 0x80) {
      if (c < 0x20 || c == 0x7f)
        escaped(c);
      else
        out += static_cast<char>(c);
      ++i;
      continue;
    }
    // A whole UTF-8 sequence (shortest form, no surrogate) stays; C1 controls do not.
    const std::size_t n = c >= 0xf0 && c <= 0xf4  ? 4
                          : c >= 0xe0 && c < 0xf0 ? 3
                          : c >= 0xc2 && c < 0xe0 ? 2
                                                  : 0;
    std::uint32_t cp = n == 2 ? c & 0x1fu : n == 3 ? c & 0x0fu : c & 0x07u;
    bool whole = n > 0 && i + n <= text.size();
    for (std::size_t k = 1; whole && k < n; ++k) {
      const auto t = static_cast<unsigned char>(text[i + k]);
      whole = (t & 0xc0) == 0x80;
      cp = cp << 6 | (t & 0x3fu);
    }
    whole = whole && (n != 3 || cp >= 0x800) && (n != 4 || (cp >= 0x10000 && cp <= 0x10ffff)) &&
            !(cp >= 0xd800 && cp <= 0xdfff) && !(cp >= 0x80 && cp <= 0x9f);
    if (whole) {
      out.append(text, i, n);
      i += n;
    }
    else {
      escaped(c);
      ++i;
    }
  }
  return out;
}

std::string
kindOfFile(unsigned mode)
{
  if (S_ISFIFO(mode))
    return "a FIFO";
  if (S_ISCHR(mode) || S_ISBLK(mode))
    return "a device";
  if (S_ISSOCK(mode))
    return "a socket";
  if (S_ISDIR(mode))
    return "a directory";
  return "a special file";
}

std::string
number(double v)
{
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

Failure
noFrameFailure(double extent, int k, double radius)
{
  // Below this side, squared distances between floats underflow (docs/design.md, "Input").
  constexpr double smallest_extent = 1e-18;
  const std::string hood = radius > 0.0 ? "--radius " + number(radius) : "k = " + std::to_string(k);
  if (extent == 0.0)
    return Failure(no_finite_point, "no point has a frame: all the cloud's points are identical.");
  if (extent < smallest_extent)
    return Failure(no_finite_point,
                   "no point has a frame: the cloud spans only " + number(extent) +
                     " units, too small for float arithmetic (scale it up).");
  return Failure(no_finite_point,
                 "no point has a frame: the cloud is degenerate (its points on one line) or too "
                 "sparse for " +
                   hood + ".");
}

int
runTool(const char* tool, const std::function<int()>& body)
{
  installSignalCleanup(); // a run stopped by Ctrl-C leaves no temporary beside its outputs
  try {
    return body();
  } catch (const Failure& f) {
    std::fprintf(stderr, "%s: %s\n", tool, printable(f.what()).c_str());
    return f.code;
  } catch (const pcl_ribbons::RibbonFileError& e) {
    std::fprintf(stderr, "%s: %s\n", tool, printable(e.what()).c_str());
    return unwritable_output;
  } catch (const pcl_ribbons::RenderError& e) {
    std::fprintf(stderr, "%s: %s\n", tool, printable(e.what()).c_str());
    return no_display;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "%s: not enough memory for %zu points.\n", tool, current_points);
    return out_of_memory;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: unexpected failure: %s\n", tool, printable(e.what()).c_str());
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
    std::fprintf(stderr, "  %s ...", printable(what).c_str());
  else if (verbose_)
    std::fprintf(stderr, "%s\n", printable(what).c_str());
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
    std::fprintf(stderr, "  %s\n", printable(what).c_str());
}

std::size_t current_points = 0;

namespace {

/** The bytes a point and a neighbour slot take at most: chosen as measured: docs/tuning.md. */
constexpr long double bytes_a_point = 600.0L, bytes_a_neighbour = 8.0L;

/**
 * The bytes a point of the whole cloud a tiled run holds at its peak whatever its tiles (the
 * arrays of the linking after the rounds): chosen as measured: docs/tuning.md.
 */
constexpr long double tiled_bytes_a_point = 120.0L;

/** The bytes a pixel of a --png picture takes at the render's peak: docs/tuning.md. */
constexpr long double bytes_a_pixel = 48.0L;

} // namespace

double
onePieceBytes(std::uint64_t points, std::uint64_t point_bytes, const PipelineOptions& po)
{
  const long double neighbours = static_cast<long double>(std::max(po.k, po.wide_k));
  return static_cast<double>(static_cast<long double>(points) *
                             (bytes_a_point + bytes_a_neighbour * neighbours + point_bytes));
}

long double
availableMemory(long double address_share)
{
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
    available = std::min(available, static_cast<long double>(lim.rlim_cur) * address_share);
  return available;
}

namespace {

/**
 * Throws Failure(out_of_memory) where `need` bytes exceed the memory there is (MemAvailable, and
 * 0.8 of the address-space limit): "not enough memory for <what>: about N GB needed, M GB
 * available (<remedy>)."
 */
void
refuseBeyondMemory(long double need, const std::string& what, const std::string& remedy)
{
  const long double available = availableMemory(0.8L);
  if (available > 0 && need > available) {
    char b[320];
    std::snprintf(b,
                  sizeof b,
                  "not enough memory for %s: about %.1f GB needed, %.1f GB available (%s).",
                  what.c_str(),
                  static_cast<double>(need / 1e9L),
                  static_cast<double>(available / 1e9L),
                  remedy.c_str());
    throw Failure(out_of_memory, b);
  }
}

} // namespace

void
checkMemory(std::size_t points, std::size_t file_bytes, std::size_t neighbours)
{
  refuseBeyondMemory(
    static_cast<long double>(points) * (bytes_a_point + bytes_a_neighbour * neighbours) +
      static_cast<long double>(file_bytes),
    std::to_string(points) + " points",
    "pcd_to_ribbons --tile-size 0 makes ribbons in the memory there is");
}

double
tiledFloorBytes(std::uint64_t points)
{
  return static_cast<double>(static_cast<long double>(points) * tiled_bytes_a_point);
}

void
checkTiledMemory(std::uint64_t points)
{
  refuseBeyondMemory(tiledFloorBytes(points),
                     std::to_string(points) + " points in tiles",
                     "whatever the tile size, a tiled run keeps about " +
                       std::to_string(static_cast<int>(tiled_bytes_a_point)) +
                       " bytes a point of the whole cloud while it links the ribbons");
}

void
checkPictureMemory(int width, int height)
{
  refuseBeyondMemory(static_cast<long double>(width) * height * bytes_a_pixel,
                     "a " + std::to_string(width) + " x " + std::to_string(height) + " picture",
                     "a smaller --size needs less");
}

} // namespace ribbons_app
