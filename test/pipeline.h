// The whole chain for tests: cloud -> frames -> ribbons -> stroke source.
#pragma once

#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/stroke_geometry.h>

namespace pipeline {

/** A cloud's frames (default estimation) and the graph over them. */
struct Estimated
{
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  pcl_ribbons::RibbonGraph graph;
};

inline Estimated
estimate(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, std::uint64_t seed = 0x5eedULL)
{
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  est.setSeed(seed);
  Estimated e;
  est.compute(e.frames);
  e.graph = pcl_ribbons::makeRibbonGraph(*cloud, e.frames);
  return e;
}

inline pcl_ribbons::StrokeSource
strokeSource(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, bool u = true, bool v = false)
{
  Estimated e = estimate(cloud);
  auto& graph = e.graph;
  std::vector<pcl_ribbons::RibbonSet> sets;
  if (u)
    sets.push_back(pcl_ribbons::linkRibbons(graph, pcl_ribbons::RibbonDirection::u));
  if (v)
    sets.push_back(pcl_ribbons::linkRibbons(graph, pcl_ribbons::RibbonDirection::v));
  return pcl_ribbons::makeStrokeSource(std::move(graph), e.frames, std::move(sets));
}

} // namespace pipeline
