// Links against the installed pcl_ribbons and checks one known answer: a planar grid's frames.
#include <cmath>
#include <cstdio>

#include <pcl_ribbons/ribbon_estimation.h>

int
main()
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (int j = 0; j < 12; ++j)
    for (int i = 0; i < 12; ++i)
      cloud->push_back(pcl::PointXYZ(0.1f * i, 0.17f * j, 0.f));
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  est.compute(frames);
  const auto& f = frames[6 * 12 + 6];
  const bool ok =
    frames.size() == cloud->size() && f.valid && std::abs(std::abs(f.normal_z) - 1.f) < 1e-5f;
  std::printf("consumer: %zu frames, centre normal z %.6f: %s\n",
              frames.size(),
              f.normal_z,
              ok ? "ok" : "WRONG");
  return ok ? 0 : 1;
}
