/**
 * \file outliers.h
 * \brief PCL's statistical outlier rule (StatisticalOutlierRemoval) with the library's own exact
 * neighbour search, for clouds filtered before their frames are made.
 */
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/types.h>

namespace pcl_ribbons {

/**
 * \brief The rows whose mean distance to their k nearest (themselves not counted) exceeds the
 * mean of those over the cloud by more than `stddev_mul` standard deviations: 1 where a row is
 * an outlier, 0 elsewhere (rows that are not usablePoint are never outliers). Exact, and the
 * same for any thread count. With fewer than two rows that have a neighbour, none is.
 */
PCL_RIBBONS_EXPORT std::vector<std::uint8_t> statisticalOutliers(
  const std::vector<Eigen::Vector3f>& xyz,
  int k,
  double stddev_mul,
  thread_count threads);

} // namespace pcl_ribbons
