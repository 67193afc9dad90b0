// The whole chain for tests: cloud -> frames -> ribbons -> stroke source.
#pragma once

#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/stroke_geometry.h>

namespace pipeline {

inline pcl_ribbons::StrokeSource
strokeSource(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, bool u = true, bool v = false)
{
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  est.compute(frames);
  auto graph = pcl_ribbons::makeRibbonGraph(*cloud, frames);
  std::vector<pcl_ribbons::RibbonSet> sets;
  if (u)
    sets.push_back(pcl_ribbons::linkRibbons(graph, pcl_ribbons::RibbonDirection::u));
  if (v)
    sets.push_back(pcl_ribbons::linkRibbons(graph, pcl_ribbons::RibbonDirection::v));
  return pcl_ribbons::makeStrokeSource(std::move(graph), frames, std::move(sets));
}

}  // namespace pipeline
