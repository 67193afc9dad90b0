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
#include <memory>
#include <vector>

#include <pcl_ribbons/ribbon_graph.h>

namespace pcl_ribbons {

namespace detail {
/** \brief Throws InvalidInputError: `what` is the rule the n points broke. */
[[noreturn]] PCL_RIBBONS_EXPORT void throwShortCurve(std::size_t n, const char* what);
} // namespace detail

/**
 * \brief Open-curve, endpoint-interpolating Chaikin subdivision: n coarse points -> 2n - 2 fine.
 * f0 = c0, f1 = (c0 + c1)/2, f[2i] = 3/4 c[i] + 1/4 c[i+1], f[2i+1] = 1/4 c[i] + 3/4 c[i+1]
 * (1 <= i <= n-3), f[N-2] = (c[n-2] + c[n-1])/2, f[N-1] = c[n-1]. Needs n >= 3: throws
 * InvalidInputError (errors.h) otherwise, in every build.
 */
template<typename T>
std::vector<T> chaikinSubdivide(const std::vector<T>& c);

/**
 * \brief The reverse: N = 2n - 2 fine points (N even, N >= 6) -> n coarse points and n - 2
 * details, by the filters of docs/design.md ("Level of detail"); reverse of a subdivided curve
 * gives it back with zero details. Other N throw InvalidInputError, in every build.
 */
template<typename T>
void chaikinReverse(const std::vector<T>& f, std::vector<T>& c, std::vector<T>& d);

/** \brief The same on N points at f (no copy; c and d keep their capacity). */
template<typename T>
void chaikinReverse(const T* f, std::size_t N, std::vector<T>& c, std::vector<T>& d);

/**
 * \brief Reconstruction: coarse points and details -> the fine points they came from, exactly.
 * Needs n >= 4 coarse points and n - 2 details (InvalidInputError otherwise).
 */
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
PCL_RIBBONS_EXPORT DecimationRule decimationRule(std::size_t length,
                                                 std::size_t* coarse_length = nullptr);

/**
 * \brief One level of one curve by its rule (decimationRule() of f's size): f reversed into c and
 * d, the last point kept as an end when odd, or copied into c (no details) when too short.
 */
template<typename T>
void chaikinReverseByRule(const std::vector<T>& f, std::vector<T>& c, std::vector<T>& d);

/** \brief The same without the details (the coarse points alone: what a stroke needs). */
template<typename T>
void chaikinReverseByRule(const std::vector<T>& f, std::vector<T>& c);

/**
 * \brief One level: a new graph (its nodes are its rows; links along its ribbons, none across),
 * its ribbons, and what rebuilds the finer level.
 */
struct PCL_RIBBONS_EXPORT DecimationLevel
{
  RibbonGraph graph;                    ///< frames interpolated with the same weights
  RibbonSet ribbons;                    ///< over the new graph, in the order of the finer set's
  std::vector<DecimationRule> rules;    ///< per ribbon
  std::vector<Eigen::Vector3f> details; ///< per ribbon, back to back (positions)
  std::vector<std::size_t> detail_offsets{ 0 };

  /** \brief The finer level's positions, ribbon by ribbon, from this level and its details. */
  std::vector<std::vector<Eigen::Vector3f>> reconstructRibbons() const;
};

/**
 * \brief Reverse subdivision of every ribbon of one set, `levels` times, in the manner of a PCL
 * filter: set the input, compute the levels. Throws InvalidInputError for a missing input, a set
 * not grown on the graph, or fewer than one level.
 */
class PCL_RIBBONS_EXPORT RibbonDecimator
{
public:
  /** \brief A graph and one ribbon set over it (shared, never copied). */
  void setInput(std::shared_ptr<const RibbonGraph> graph, std::shared_ptr<const RibbonSet> ribbons);
  void setLevels(int levels) { levels_ = levels; }
  void setNumberOfThreads(thread_count threads) { threads_ = threads; }

  /** \brief levels[0] is one level coarser than the input, levels[i] is i + 1 levels coarser. */
  std::vector<DecimationLevel> compute() const;
  /** \brief The coarsest level alone (the finer ones are dropped as soon as the next is made). */
  DecimationLevel computeCoarsest() const;

private:
  void checkInput() const;

  std::shared_ptr<const RibbonGraph> graph_;
  std::shared_ptr<const RibbonSet> ribbons_;
  int levels_ = 1;
  thread_count threads_ = 0;
};

/** \brief One level of reverse subdivision of a set over its graph. */
PCL_RIBBONS_EXPORT DecimationLevel decimateOnce(const RibbonGraph& graph,
                                                const RibbonSet& set,
                                                thread_count threads = 0);

} // namespace pcl_ribbons

#include <pcl_ribbons/impl/chaikin.hpp>
