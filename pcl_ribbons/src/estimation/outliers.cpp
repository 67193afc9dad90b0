// PCL's statistical outlier rule on the library's exact neighbour search (outliers.h).
#include <pcl_ribbons/outliers.h>

#include <algorithm>
#include <cmath>

#include "stages.h"

namespace pcl_ribbons {

std::vector<std::uint8_t>
statisticalOutliers(const std::vector<Eigen::Vector3f>& xyz,
                    int k,
                    double stddev_mul,
                    thread_count threads)
{
  std::vector<std::uint8_t> outlier(xyz.size(), 0);
  detail::PointRows all;
  all.xyz = xyz;
  all.finite.resize(xyz.size());
  for (std::size_t r = 0; r < xyz.size(); ++r)
    all.finite[r] = usablePoint(xyz[r].x(), xyz[r].y(), xyz[r].z()) ? 1 : 0;
  const std::vector<index_t> order = detail::spatialOrder(all);
  detail::PointRows rows;
  rows.xyz.resize(order.size());
  rows.finite.assign(order.size(), 1);
  for (std::size_t i = 0; i < order.size(); ++i)
    rows.xyz[i] = all.xyz[static_cast<std::size_t>(order[i])];
  const detail::NeighbourTable table = detail::searchNeighbours(rows, { k, 0.0 }, threads);
  std::vector<double> mean(order.size(), 0.0);
  double sum = 0.0, sum2 = 0.0;
  std::size_t counted = 0;
  for (std::size_t i = 0; i < order.size(); ++i) {
    const std::size_t c = table.count(i);
    if (c == 0)
      continue;
    double d = 0.0;
    for (std::size_t j = table.offsets[i]; j < table.offsets[i + 1]; ++j)
      d += std::sqrt(static_cast<double>(table.sqr_distances[j]));
    mean[i] = d / static_cast<double>(c);
    sum += mean[i];
    sum2 += mean[i] * mean[i];
    ++counted;
  }
  if (counted < 2)
    return outlier;
  const double mu = sum / static_cast<double>(counted);
  const double sigma = std::sqrt(std::max(
    0.0, (sum2 - sum * sum / static_cast<double>(counted)) / static_cast<double>(counted - 1)));
  const double limit = mu + stddev_mul * sigma;
  for (std::size_t i = 0; i < order.size(); ++i)
    if (mean[i] > limit)
      outlier[static_cast<std::size_t>(order[i])] = 1;
  return outlier;
}

} // namespace pcl_ribbons
