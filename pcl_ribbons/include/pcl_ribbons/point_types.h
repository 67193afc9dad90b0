/**
 * \file point_types.h
 * \brief The one list of input point types that every pcl_ribbons class is precompiled for.
 *
 * Other XYZ types work through the headers alone: define PCL_NO_PRECOMPILE before including
 * any pcl_ribbons header (as with PCL itself).
 */
#pragma once

#include <pcl/point_types.h>

// clang-format off
#define PCL_RIBBONS_XYZ_POINT_TYPES \
  (pcl::PointXYZ)                   \
  (pcl::PointXYZI)                  \
  (pcl::PointXYZRGB)                \
  (pcl::PointXYZRGBA)               \
  (pcl::PointNormal)                \
  (pcl::PointXYZRGBNormal)
// clang-format on
