// Internal to the library's sources (not installed): float triples as nanoflann sees them, and
// the kd-tree over them that the k-NN, the grid's spacing sample and the field's sample share.
#pragma once

#include <cstddef>
#include <cstdint>

#include <nanoflann.hpp>

namespace pcl_ribbons {
namespace detail {

/** `count` points, x y z floats, each `Stride` floats after the one before. */
template<std::size_t Stride = 3>
struct FloatPoints
{
  const float* xyz;
  std::size_t count;

  std::size_t kdtree_get_point_count() const { return count; }
  float kdtree_get_pt(std::size_t i, std::size_t dim) const { return xyz[Stride * i + dim]; }
  template<class Box>
  bool kdtree_get_bbox(Box&) const
  {
    return false;
  }
};

template<std::size_t Stride = 3>
using FloatTree =
  nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, FloatPoints<Stride>>,
                                      FloatPoints<Stride>,
                                      3,
                                      std::uint32_t>;

} // namespace detail
} // namespace pcl_ribbons
