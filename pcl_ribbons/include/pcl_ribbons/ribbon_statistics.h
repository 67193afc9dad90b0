/**
 * \file ribbon_statistics.h
 * \brief The numbers by which ribbons are judged; shared by the tests, the tool and the benchmark.
 */
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/types.h>

namespace pcl_ribbons {

/** \brief Statistics of one ribbon set. */
struct RibbonStatistics
{
  std::size_t ribbons = 0;
  std::size_t points = 0;              ///< points in the ribbons
  double mean_length = 0.0;            ///< points per ribbon
  double weighted_mean_length = 0.0;   ///< sum L^2 / N: the length of a random point's ribbon
  double singleton_fraction = 0.0;     ///< fraction of the points in ribbons of length 1
  double step_over_h_median = 0.0;     ///< |p_i+1 - p_i| / H_p_i, median over all steps
  double step_over_h_p95 = 0.0;        ///< the same, 95th percentile
  double turning_angle_deg_mean = 0.0; ///< angle between consecutive segments, mean
};

namespace detail {
/**
 * Ribbons (nodes for meanUVAbsCos) a chunk of the statistics' sums holds: each chunk is summed on
 * one thread and the chunks' sums are added in order, so the figures do not depend on the thread
 * count. A sum made elsewhere that must give the same bits groups its terms so too.
 */
inline constexpr std::size_t statistics_chunk = 4096;

/**
 * The sums of computeRibbonStatistics over some ribbons, added ribbon by ribbon; a chunk's sums
 * are added to the whole's in chunk order. The tiled level of detail sums its coarse ribbons with
 * it, so that its figures are computeRibbonStatistics' to the bit.
 */
struct PCL_RIBBONS_EXPORT RibbonSums
{
  std::size_t ribbons = 0, points = 0, singletons = 0, turns = 0;
  double sum_sq = 0.0, turning = 0.0;

  /**
   * Adds ribbon `rib` of `g`; step(i, s) takes its i-th step over H_p (NaN where H_p is not
   * positive).
   */
  template<typename TakeStep>
  void add(const RibbonView& rib, const RibbonGraph& g, TakeStep&& step)
  {
    ++ribbons;
    points += rib.size();
    sum_sq += static_cast<double>(rib.size()) * static_cast<double>(rib.size());
    singletons += rib.size() == 1;
    for (std::size_t i = 0; i + 1 < rib.size(); ++i) {
      const Eigen::Vector3f d = g.xyz[rib[i + 1]] - g.xyz[rib[i]];
      step(i,
           g.scale[rib[i]] > 0.f ? d.norm() / g.scale[rib[i]]
                                 : std::numeric_limits<float>::quiet_NaN());
      if (i + 2 < rib.size()) {
        const Eigen::Vector3f e = g.xyz[rib[i + 2]] - g.xyz[rib[i + 1]];
        const double cos = d.dot(e) / (static_cast<double>(d.norm()) * e.norm());
        if (std::isfinite(cos)) {
          turning += std::acos(std::max(-1.0, std::min(1.0, cos)));
          ++turns;
        }
      }
    }
  }

  /** Adds the sums of later ribbons (the next chunk). */
  void add(const RibbonSums& later);

  /**
   * The figures of these sums and of their `count` steps over H_p (none NaN; reordered for the
   * quantiles).
   */
  RibbonStatistics figures(float* steps, std::size_t count) const;
};
} // namespace detail

/**
 * \brief Statistics of one set over the graph it was grown on, on `threads` threads (0: every
 * core; the figures are the same for any count). Throws InvalidInputError for a set grown on
 * another graph.
 */
PCL_RIBBONS_EXPORT RibbonStatistics computeRibbonStatistics(const RibbonSet& set,
                                                            const RibbonGraph& graph,
                                                            thread_count threads = 1);

/**
 * \brief Mean |cos| of the angle between the u-ribbon and the v-ribbon tangents at the points
 * that lie inside a ribbon of both sets (0: everywhere crossing at right angles), on `threads`
 * threads (the same figure for any count).
 */
PCL_RIBBONS_EXPORT double meanUVAbsCos(const RibbonSet& u,
                                       const RibbonSet& v,
                                       const RibbonGraph& graph,
                                       thread_count threads = 1);

/**
 * \brief The step between neighbouring floats at the largest coordinate of the given positions
 * (of any axis), over the median of the given spacings (H_p; non-finite and zero ones skipped);
 * 0 where there is none. Coordinates stored as float far from zero are rounded to that step: from
 * about float_step_warning up the points lie on a lattice a good part of their spacing wide and
 * their normals show it (a survey in UTM saved as float: the step is 0.5 at 5,000,000).
 */
PCL_RIBBONS_EXPORT double floatStepOverSpacing(float largest_abs_coordinate,
                                               std::vector<float> spacings);

/**
 * \brief floatStepOverSpacing over a graph's valid nodes: their largest coordinate, the median
 * scale of at most 65,536 of them.
 */
PCL_RIBBONS_EXPORT double floatStepOverSpacing(const RibbonGraph& graph);

/** \brief From this floatStepOverSpacing up, the estimation and the tool warn. */
inline constexpr double float_step_warning = 0.25;

} // namespace pcl_ribbons
