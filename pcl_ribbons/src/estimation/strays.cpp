// Stage "strays": points far off the surface their neighbours sample lose their frames.
#include "stages.h"

#include <algorithm>
#include <cstdint>
#include <vector>

#include "frame_math.h"

namespace pcl_ribbons {
namespace detail {

std::size_t
rejectStrays(const NeighbourTable& neighbours,
             const FrameScale& scale,
             thread_count threads,
             LocalFrames& frames,
             const std::vector<std::uint8_t>* judged,
             double cloud_median)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = frames.size();
  const std::size_t k_min = std::max<std::size_t>(scale.h_neighbours, 2);
  std::vector<std::uint8_t> stray(n, 0);
  std::size_t count = 0;
  // Two rounds: strays near strays hide each other in the first (their nearest' spacing is as
  // wide as theirs); the second compares with the frames the first left.
  for (int round = 0; round < stray_rounds; ++round) {
    // The framed rows' median H_p, unless the cloud's is given (a tile).
    std::vector<float> framed_scale;
    std::size_t framed = 0;
    if (!(cloud_median > 0.0))
      framed_scale.reserve(n);
    for (std::size_t r = 0; r < n; ++r)
      if (frames.valid[r]) {
        ++framed;
        if (!(cloud_median > 0.0))
          framed_scale.push_back(frames.scale[r]);
      }
    if (framed < 2 * k_min)
      break;
    const double median = cloud_median > 0.0 ? cloud_median : medianOf(framed_scale);
    const double sparse = stray_sparse_spacing * median;
    std::size_t found = 0;
#pragma omp parallel for num_threads(threads) schedule(static, 1024) reduction(+ : found)
    for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(n); ++r) {
      if (!frames.valid[r] || (judged && !(*judged)[static_cast<std::size_t>(r)]))
        continue;
      const double h = frames.scale[r];
      bool is_stray = h > sparse && frames.curvature[r] > stray_variation;
      if (!is_stray) {
        const std::size_t begin = neighbours.offsets[r];
        const std::size_t all = neighbours.count(r);
        const std::size_t k = scale.h_neighbours > 0 ? std::min(all, scale.h_neighbours) : all;
        // h over stray_spacing_jump times the median of the framed nearest' H_p, counted: the
        // median (the m/2-th smallest) is below h / jump exactly when more than m/2 of them are
        // (counted, not an nth_element a row, for speed).
        std::size_t m = 0, below = 0;
        for (std::size_t j = begin; j < begin + k && m < 64; ++j) {
          const index_t q = neighbours.indices[j];
          const bool framed = frames.valid[q] != 0;
          m += framed ? 1 : 0;
          below += framed && h > stray_spacing_jump * static_cast<double>(frames.scale[q]) ? 1 : 0;
        }
        is_stray = m >= 2 && below > m / 2;
      }
      stray[r] = is_stray ? 1 : 0;
      found += is_stray ? 1 : 0;
    }
    // Decided on the round's frames as they came in, then marked: any order, any thread count.
    for (std::size_t r = 0; r < n; ++r)
      if (stray[r]) {
        markInvalid(r, frames);
        frames.stray[r] = 1;
        stray[r] = 0;
      }
    count += found;
    if (found == 0)
      break;
  }
  return count;
}

} // namespace detail
} // namespace pcl_ribbons
