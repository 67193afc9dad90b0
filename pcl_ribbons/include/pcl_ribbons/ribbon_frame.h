/**
 * \file ribbon_frame.h
 * \brief The point type that RibbonEstimation writes: a local frame, its scale and four links.
 */
#pragma once

#include <cstdint>

#include <pcl/point_types.h>
#include <pcl/register_point_struct.h>

namespace pcl_ribbons {

/** \brief A point index as stored in the link fields (PCD type I4). */
using index_t = std::int32_t;

/**
 * \brief One row of RibbonEstimation's output: the frame of §3.1 of the paper at one input point.
 *
 * The PCD field names are part of the interface:
 * - `normal_x normal_y normal_z`: alpha3, the unit normal (unoriented unless `oriented` is 1);
 * - `u_x u_y u_z`: alpha1, the first tangent direction (u-ribbons follow it);
 * - `v_x v_y v_z`: alpha2, the second tangent direction (v-ribbons follow it);
 * - `scale`: H_p, the mean distance from the point to its k nearest neighbours;
 * - `curvature`: surface variation lambda_min / (lambda_0 + lambda_1 + lambda_2);
 * - `left right up down`: the links of §3.1.3 as point indices (rows of the output); a point's
 *   own index where there is no such neighbour;
 * - `valid`: 1 where a frame could be estimated; 0 rows hold NaN in every float field and link
 *   only to themselves;
 * - `oriented`: 1 where alpha3 came from a user-given (oriented) normal.
 */
struct EIGEN_ALIGN16 RibbonFrame
{
  PCL_ADD_NORMAL4D;
  union EIGEN_ALIGN16 {
    float data_u[4];
    struct
    {
      float u_x;
      float u_y;
      float u_z;
    };
  };
  union EIGEN_ALIGN16 {
    float data_v[4];
    struct
    {
      float v_x;
      float v_y;
      float v_z;
    };
  };
  float scale;
  float curvature;
  index_t left;
  index_t right;
  index_t up;
  index_t down;
  std::uint8_t valid;
  std::uint8_t oriented;

  RibbonFrame()
    : data_n{ 0.f, 0.f, 0.f, 0.f }
    , data_u{ 0.f, 0.f, 0.f, 0.f }
    , data_v{ 0.f, 0.f, 0.f, 0.f }
    , scale(0.f)
    , curvature(0.f)
    , left(0)
    , right(0)
    , up(0)
    , down(0)
    , valid(0)
    , oriented(0)
  {
  }

  inline Eigen::Map<Eigen::Vector3f> getUVector3fMap()
  {
    return Eigen::Map<Eigen::Vector3f>(data_u);
  }
  inline Eigen::Map<const Eigen::Vector3f> getUVector3fMap() const
  {
    return Eigen::Map<const Eigen::Vector3f>(data_u);
  }
  inline Eigen::Map<Eigen::Vector3f> getVVector3fMap()
  {
    return Eigen::Map<Eigen::Vector3f>(data_v);
  }
  inline Eigen::Map<const Eigen::Vector3f> getVVector3fMap() const
  {
    return Eigen::Map<const Eigen::Vector3f>(data_v);
  }

  PCL_MAKE_ALIGNED_OPERATOR_NEW
};

/**
 * \brief The rule of next_LR / next_UD (DESIGN.md item 6) for b's two links c1, c2 (Left and
 * Right, or Up and Down) when walking from a to b: the link that is not a, where one of them is a;
 * otherwise the one that goes farther on, with b itself scoring 0, so that a way on that turns
 * back loses to stopping at b.
 */
inline index_t
nextAfter(index_t a,
          index_t c1,
          index_t c2,
          const Eigen::Vector3f& pa,
          const Eigen::Vector3f& pb,
          const Eigen::Vector3f& p1,
          const Eigen::Vector3f& p2)
{
  if (c1 == a)
    return c2;
  if (c2 == a)
    return c1;
  const Eigen::Vector3f step = pb - pa;
  return (p1 - pb).dot(step) >= (p2 - pb).dot(step) ? c1 : c2;
}

} // namespace pcl_ribbons

// clang-format off
POINT_CLOUD_REGISTER_POINT_STRUCT(pcl_ribbons::RibbonFrame,
    (float, normal_x, normal_x)
    (float, normal_y, normal_y)
    (float, normal_z, normal_z)
    (float, u_x, u_x)
    (float, u_y, u_y)
    (float, u_z, u_z)
    (float, v_x, v_x)
    (float, v_y, v_y)
    (float, v_z, v_z)
    (float, scale, scale)
    (float, curvature, curvature)
    (std::int32_t, left, left)
    (std::int32_t, right, right)
    (std::int32_t, up, up)
    (std::int32_t, down, down)
    (std::uint8_t, valid, valid)
    (std::uint8_t, oriented, oriented))
// clang-format on
