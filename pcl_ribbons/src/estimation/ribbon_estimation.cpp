#include <pcl_ribbons/ribbon_estimation.h>

#ifndef PCL_NO_PRECOMPILE
#include <pcl/impl/instantiate.hpp>
#include <pcl_ribbons/impl/ribbon_estimation.hpp>

PCL_INSTANTIATE(RibbonEstimation, PCL_RIBBONS_XYZ_POINT_TYPES)
#endif
