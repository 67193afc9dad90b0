/**
 * \file ribbon_decimator.h
 * \brief Level of detail for ribbons (§5.3): Chaikin subdivision and its local least-squares
 * reverse (Bartels and Samavati 2000) along each ribbon.
 *
 * The u- and the v-ribbons are two different partitions of the same points, so decimating one set
 * gives a new cloud of its own: the coarse points of that set's ribbons. Decimate the u-set and
 * the v-set separately, and draw or save each new cloud with its own set.
 */
#pragma once

#include <cstdint>
#include <vector>

#include <pcl_ribbons/ribbon_set.h>

namespace pcl_ribbons {

/**
 * \brief Open-curve, endpoint-interpolating Chaikin subdivision: n coarse points -> 2n - 2 fine.
 * f0 = c0, f1 = (c0 + c1)/2, f[2i] = 3/4 c[i] + 1/4 c[i+1], f[2i+1] = 1/4 c[i] + 3/4 c[i+1]
 * (1 <= i <= n-3), f[N-2] = (c[n-2] + c[n-1])/2, f[N-1] = c[n-1]. Needs n >= 3.
 */
template<typename T>
std::vector<T> chaikinSubdivide(const std::vector<T>& c);

/**
 * \brief The reverse: N = 2n - 2 fine points (N even, N >= 6) -> n coarse points and n - 2
 * details, by the filters of DESIGN.md; reverse of a subdivided curve gives it back with zero
 * details.
 */
template<typename T>
void chaikinReverse(const std::vector<T>& f, std::vector<T>& c, std::vector<T>& d);

/** \brief The same on N points at f (no copy; c and d keep their capacity). */
template<typename T>
void chaikinReverse(const T* f, std::size_t N, std::vector<T>& c, std::vector<T>& d);

/** \brief Reconstruction: coarse points and details -> the fine points they came from, exactly. */
template<typename T>
std::vector<T> chaikinReconstruct(const std::vector<T>& c, const std::vector<T>& d);

/** \brief How one ribbon was treated at one level. */
enum class DecimationRule : std::uint8_t {
  unchanged = 0,    ///< too short to reverse (fewer than 6 points, 7 when odd): copied as it is
  even = 1,         ///< N = 2n - 2 points -> n
  odd_last_kept = 2 ///< N odd: the first N - 1 points reversed, the last point kept as an end
};

/** \brief The shortest ribbon that is reversed. */
constexpr std::size_t min_reversible_length = 6;

/** \brief The rule for a ribbon of `length` points, and how many points it keeps. */
DecimationRule decimationRule(std::size_t length, std::size_t* coarse_length = nullptr);

/** \brief One level: a new cloud, its frames and ribbons, and what rebuilds the finer level. */
struct DecimationLevel
{
  std::vector<Eigen::Vector3f> xyz;
  pcl::PointCloud<RibbonFrame> frames;  ///< interpolated with the same weights, re-orthonormalised
  RibbonSet ribbons;                    ///< over the new cloud, in the order of the finer set's
  std::vector<DecimationRule> rules;    ///< per ribbon
  std::vector<Eigen::Vector3f> details; ///< per ribbon, back to back (positions)
  std::vector<std::size_t> detail_offsets{ 0 };

  /** \brief The finer level's positions, ribbon by ribbon, from this level and its details. */
  std::vector<std::vector<Eigen::Vector3f>> reconstructRibbons() const;
};

/**
 * \brief Reverse subdivision of every ribbon of one set, `levels` times, in the manner of a PCL
 * filter: set the input, compute the levels.
 */
class RibbonDecimator
{
public:
  /** \brief Positions and frames of the cloud (same size) and one ribbon set over it. */
  void setInput(std::vector<Eigen::Vector3f> xyz,
                pcl::PointCloud<RibbonFrame> frames,
                RibbonSet ribbons);
  void setLevels(int levels) { levels_ = levels; }
  void setNumberOfThreads(unsigned threads) { threads_ = threads; }

  /** \brief levels[0] is one level coarser than the input, levels[i] is i + 1 levels coarser. */
  std::vector<DecimationLevel> compute() const;

private:
  DecimationLevel input_;
  int levels_ = 1;
  unsigned threads_ = 0;
};

/** \brief One level of reverse subdivision of a level (its ribbons, positions and frames). */
DecimationLevel decimateOnce(const DecimationLevel& finer, int threads = 0);

/** \brief The graph of a decimated level: links along its ribbons, none across. */
RibbonGraph levelGraph(const DecimationLevel& level);

} // namespace pcl_ribbons

#include <pcl_ribbons/impl/chaikin.hpp>
