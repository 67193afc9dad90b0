// Stage "two layers": two surfaces a little apart in one neighbourhood (scans not registered).

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "stages.h"

namespace pcl_ribbons {
namespace detail {

TwoLayers
twoLayersOf(std::vector<float> apart, std::size_t sampled)
{
  TwoLayers out;
  out.sampled = sampled;
  if (sampled > 0)
    out.share = static_cast<double>(apart.size()) / static_cast<double>(sampled);
  out.apart = apart;
  out.separation = medianOf(apart);
  return out;
}

TwoLayers
twoLayers(const PointRows& points,
          const NeighbourTable& neighbours,
          const LocalFrames& frames,
          std::size_t rows)
{
  std::size_t sampled = 0;
  std::vector<float> apart;
  std::vector<double> d;
  for (std::size_t r = 0; r < std::min(rows, frames.size()); r += two_layer_stride) {
    if (!frames.valid[r] || neighbours.count(r) < 8)
      continue;
    ++sampled;
    const Eigen::Vector3d n = frames.alpha3[r].cast<double>();
    const Eigen::Vector3d p = points.xyz[r].cast<double>();
    d.assign(1, 0.0); // the row itself
    for (std::size_t j = neighbours.offsets[r]; j < neighbours.offsets[r + 1]; ++j)
      d.push_back(n.dot(points.xyz[neighbours.indices[j]].cast<double>() - p));
    double mean = 0.0;
    for (const double x : d)
      mean += x;
    mean /= static_cast<double>(d.size());
    double m2 = 0.0, m4 = 0.0;
    for (const double x : d) {
      const double y = (x - mean) * (x - mean);
      m2 += y;
      m4 += y * y;
    }
    m2 /= static_cast<double>(d.size());
    m4 /= static_cast<double>(d.size());
    const double spread = std::sqrt(m2);
    if (m2 > 0.0 && m4 / (m2 * m2) < two_layer_kurtosis &&
        spread > two_layer_spread * static_cast<double>(frames.scale[r]))
      apart.push_back(static_cast<float>(2.0 * spread / static_cast<double>(frames.scale[r])));
  }
  return twoLayersOf(std::move(apart), sampled);
}

} // namespace detail
} // namespace pcl_ribbons
