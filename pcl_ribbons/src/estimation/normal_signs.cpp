// Stage "normal signs": whether the signs of given normals mean anything.
#include "stages.h"

#include <algorithm>
#include <cstdint>

namespace pcl_ribbons {
namespace detail {

void
checkGivenNormalSigns(const PointRows& points,
                      const NeighbourTable& neighbours,
                      const FrameScale& scale,
                      const Eigen::Vector3f& viewpoint,
                      thread_count threads,
                      LocalFrames& frames)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = frames.size();
  // Facing the viewpoint, and the origin: PCL's NormalEstimation turns them towards (0, 0, 0)
  // unless told otherwise, whatever the cloud's sensor origin.
  std::size_t pairs = 0, opposite = 0, given = 0, facing = 0, facing_origin = 0;
#pragma omp parallel for num_threads(threads) schedule(static, 1024)                               \
  reduction(+ : pairs, opposite, given, facing, facing_origin)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(n); ++r) {
    if (!frames.valid[r] || !frames.oriented[r])
      continue;
    ++given;
    facing += frames.alpha3[r].dot(viewpoint - points.xyz[r]) >= 0.f ? 1 : 0;
    facing_origin += frames.alpha3[r].dot(points.xyz[r]) <= 0.f ? 1 : 0;
    const std::size_t begin = neighbours.offsets[r];
    const std::size_t all = neighbours.count(r);
    const std::size_t k = scale.h_neighbours > 0 ? std::min(all, scale.h_neighbours) : all;
    for (std::size_t j = begin; j < begin + k; ++j) {
      const index_t q = neighbours.indices[j];
      if (!frames.valid[q] || !frames.oriented[q])
        continue;
      ++pairs;
      opposite += frames.alpha3[r].dot(frames.alpha3[q]) < 0.f ? 1 : 0;
    }
  }
  frames.given_pairs = pairs;
  frames.given_opposite = opposite;
  if (GivenSignCounts{ pairs, opposite, given, facing, facing_origin }.signsMeanNothing())
    dropGivenNormalSigns(frames);
}

bool
GivenSignCounts::signsMeanNothing() const
{
  const double share = pairs > 0 ? static_cast<double>(opposite) / static_cast<double>(pairs) : 0.0;
  const double most = viewpoint_turned_share * static_cast<double>(given);
  const bool turned = given > 0 && (static_cast<double>(facing) >= most ||
                                    static_cast<double>(facing_origin) >= most);
  return share >= random_signs_share || (turned && share >= turned_opposite_share);
}

void
dropGivenNormalSigns(LocalFrames& frames)
{
  frames.given_signs_dropped = true;
  std::fill(frames.oriented.begin(), frames.oriented.end(), std::uint8_t{ 0 });
}

} // namespace detail
} // namespace pcl_ribbons
