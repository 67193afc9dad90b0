// A point type outside the precompiled list, through the headers (PCL_NO_PRECOMPILE comes with
// the pcl_ribbons::no_precompile target).
#include <cstdio>

#include <pcl_ribbons/ribbon_estimation.h>

int
main()
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZL>>();
  for (int j = 0; j < 10; ++j)
    for (int i = 0; i < 10; ++i) {
      pcl::PointXYZL p;
      p.x = 0.1f * i;
      p.y = 0.13f * j;
      p.z = 0.f;
      p.label = 7;
      cloud->push_back(p);
    }
  pcl_ribbons::RibbonEstimation<pcl::PointXYZL> est;
  est.setInputCloud(cloud);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  est.compute(frames);
  const bool ok = frames.size() == cloud->size() && frames[55].valid && est.getGraph();
  std::printf("consumer_no_precompile: %zu frames: %s\n", frames.size(), ok ? "ok" : "WRONG");
  return ok ? 0 : 1;
}
