/**
 * \file types.h
 * \brief The few types every pcl_ribbons header shares: the C++ standard library only, so that
 * the stage headers (graph, linker, decimator, statistics, strokes) parse without PCL or Boost.
 */
#pragma once

#include <cmath>
#include <cstdint>
#include <string>

#include <pcl_ribbons/pcl_ribbons_export.h>

namespace pcl_ribbons {

/** \brief A point (node or row) index, as stored in the link fields (PCD type I4). */
using index_t = std::int32_t;

/**
 * \brief A thread count, the same type and the same default everywhere: 0 uses every core.
 * Results never depend on it.
 */
using thread_count = unsigned int;

/** \brief Which links a ribbon follows: u-ribbons Left/Right (alpha1), v-ribbons Up/Down. */
enum class RibbonDirection : std::uint8_t { u = 0, v = 1 };

/**
 * \brief Above this share of the points with a frame, neighbourhoods along one line
 * (RibbonEstimation::getLinearNeighbourhoods) are warned about: the cloud's scan lines lie
 * farther apart than its neighbourhoods reach.
 */
inline constexpr double linear_warning_share = 0.3;

/**
 * \brief The largest coordinate magnitude a point may have to take part: beyond it squared
 * distances overflow float, and the neighbour search means nothing. Points beyond are treated as
 * non-finite (no node, an invalid row).
 */
inline constexpr float max_coordinate = 1e18f;

/** \brief Finite and within max_coordinate. */
inline bool
usablePoint(float x, float y, float z)
{
  return std::abs(x) <= max_coordinate && std::abs(y) <= max_coordinate &&
         std::abs(z) <= max_coordinate; // false for NaN
}

/** \brief The threads a thread_count asks for: 0 is every core; 1 without OpenMP. */
PCL_RIBBONS_EXPORT int resolveThreadCount(thread_count requested);

namespace detail {

/**
 * \brief Throws pcl_ribbons::InvalidInputError (errors.h) with `what`; lets header templates
 * check their input in every build without including PCL.
 */
[[noreturn]] PCL_RIBBONS_EXPORT void throwInvalidInput(const std::string& what);

} // namespace detail

} // namespace pcl_ribbons
