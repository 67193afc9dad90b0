/**
 * \file ribbon_frame.h
 * \brief The point type that RibbonEstimation writes (a local frame, its scale and four links),
 * and the conversions between a RibbonFrame cloud and a RibbonGraph.
 */
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/register_point_struct.h>

#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/types.h>

namespace pcl_ribbons {

/**
 * \brief One row of RibbonEstimation's output: the frame of §3.1 of the paper at one input point.
 *
 * The PCD field names are part of the interface:
 * - `normal_x normal_y normal_z`: alpha3, the unit normal (unoriented unless `oriented` is 1);
 * - `u_x u_y u_z`: alpha1, the first tangent direction (u-ribbons follow it);
 * - `v_x v_y v_z`: alpha2, the second tangent direction (v-ribbons follow it);
 * - `scale`: H_p, the mean distance from the point to its k nearest neighbours;
 * - `curvature`: surface variation lambda_min / (lambda_0 + lambda_1 + lambda_2);
 * - `k1 k2`: with the curvature direction field (DirectionField::curvature), the principal
 *   curvatures along u and along v (k1 the larger in magnitude), signed against the normal (a
 *   surface curving away from the normal is negative); NaN with the other fields;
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
  float k1;
  float k2;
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
    , k1(std::numeric_limits<float>::quiet_NaN())
    , k2(std::numeric_limits<float>::quiet_NaN())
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
 * \brief One direction per point, the point type of a user-given field
 * (RibbonEstimation::setInputDirections; PCD fields `dir_x dir_y dir_z`). A direction is
 * projected onto the point's tangent plane; where it is not finite, zero or along the normal the
 * point takes its neighbours' direction.
 */
struct EIGEN_ALIGN16 Direction
{
  union EIGEN_ALIGN16 {
    float data_dir[4];
    struct
    {
      float dir_x;
      float dir_y;
      float dir_z;
    };
  };
  Direction()
    : data_dir{ 0.f, 0.f, 0.f, 0.f }
  {
  }
  Direction(float x, float y, float z)
    : data_dir{ x, y, z, 0.f }
  {
  }
  PCL_MAKE_ALIGNED_OPERATOR_NEW
};

/**
 * \brief The graph of a RibbonFrame cloud (as RibbonEstimation or a `--frames` PCD gives it) and
 * the positions of its rows, nodes in the same spatial order as RibbonEstimation's own graph, so
 * that the same frames give the same ribbons. Throws InvalidInputError on a size mismatch or a
 * link out of range.
 */
PCL_RIBBONS_EXPORT RibbonGraph makeRibbonGraph(const std::vector<Eigen::Vector3f>& xyz,
                                               const pcl::PointCloud<RibbonFrame>& frames);

/** \brief The same with the positions of a cloud (one point per frame row). */
template<typename PointT>
RibbonGraph
makeRibbonGraph(const pcl::PointCloud<PointT>& cloud, const pcl::PointCloud<RibbonFrame>& frames)
{
  std::vector<Eigen::Vector3f> xyz(cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i)
    xyz[i] = cloud[i].getVector3fMap();
  return makeRibbonGraph(xyz, frames);
}

/**
 * \brief The RibbonFrame cloud of a graph: one row per graph row, links as row numbers, rows
 * without a node as RibbonEstimation writes invalid rows (NaN, self links, valid = 0).
 */
PCL_RIBBONS_EXPORT pcl::PointCloud<RibbonFrame> toFrameCloud(const RibbonGraph& graph,
                                                             thread_count threads = 0);

/**
 * \brief Optional, before RibbonEstimation::compute(cloud): reserves `rows` rows and touches
 * their pages first on `threads` threads (0: every core), so
 * that the estimation's output, which PCL's compute() sizes on one thread, is not first touched
 * there (docs/tuning.md). Does nothing where the capacity is there already.
 */
PCL_RIBBONS_EXPORT void reserveFrameCloud(pcl::PointCloud<RibbonFrame>& cloud,
                                          std::size_t rows,
                                          thread_count threads = 0);

namespace detail {
/** \brief Internal: writes graph.rows() rows of RibbonFrame at `out` (toFrameCloud's loop). */
PCL_RIBBONS_EXPORT void writeFrameRows(const RibbonGraph& graph,
                                       RibbonFrame* out,
                                       thread_count threads);
} // namespace detail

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
    (float, k1, k1)
    (float, k2, k2)
    (std::int32_t, left, left)
    (std::int32_t, right, right)
    (std::int32_t, up, up)
    (std::int32_t, down, down)
    (std::uint8_t, valid, valid)
    (std::uint8_t, oriented, oriented))

POINT_CLOUD_REGISTER_POINT_STRUCT(pcl_ribbons::Direction,
    (float, dir_x, dir_x)
    (float, dir_y, dir_y)
    (float, dir_z, dir_z))
// clang-format on
