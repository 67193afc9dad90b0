// The whole chain for tests: cloud -> frames -> ribbons -> stroke source.
#pragma once

#include <functional>
#include <memory>

#include <pcl_ribbons/ribbon_estimation.h>

#include "edit_params.h"
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/stroke_geometry.h>

namespace pipeline {

/** A cloud's frames (default estimation) and the graph the estimation yields with them. */
struct Estimated
{
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  std::shared_ptr<const pcl_ribbons::RibbonGraph> graph;
};

/** The estimation of any point type, configured by `configure` before compute. */
template<typename PointT>
Estimated
estimateWith(const typename pcl::PointCloud<PointT>::ConstPtr& cloud,
             const std::function<void(pcl_ribbons::RibbonEstimation<PointT>&)>& configure = {})
{
  pcl_ribbons::RibbonEstimation<PointT> est;
  est.setInputCloud(cloud);
  if (configure)
    configure(est);
  Estimated e;
  est.compute(e.frames);
  e.graph = est.getGraph();
  return e;
}

inline Estimated
estimate(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, std::uint64_t seed = 0x5eedULL)
{
  return estimateWith<pcl::PointXYZ>(cloud, [seed](auto& est) {
    editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.seed = seed; });
  });
}

inline std::shared_ptr<const pcl_ribbons::RibbonSet>
link(const pcl_ribbons::RibbonGraph& graph, pcl_ribbons::RibbonDirection d)
{
  return std::make_shared<const pcl_ribbons::RibbonSet>(pcl_ribbons::linkRibbons(graph, d));
}

inline pcl_ribbons::StrokeSource
strokeSource(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, bool u = true, bool v = false)
{
  Estimated e = estimate(cloud);
  std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>> sets;
  if (u)
    sets.push_back(link(*e.graph, pcl_ribbons::RibbonDirection::u));
  if (v)
    sets.push_back(link(*e.graph, pcl_ribbons::RibbonDirection::v));
  return pcl_ribbons::StrokeSource(e.graph, std::move(sets));
}

} // namespace pipeline
