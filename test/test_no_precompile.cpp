// With PCL_NO_PRECOMPILE the headers alone serve a point type outside the precompiled list.
#define PCL_NO_PRECOMPILE
#include <gtest/gtest.h>

#include <pcl_ribbons/ribbon_estimation.h>

#include "test_clouds.h"

TEST(NoPrecompile, PointXYZLWorksThroughTheHeaders)
{
  const auto xyz = test_clouds::grid(10, 10, 1.f, 1.3f);
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZL>>();
  for (const auto& p : *xyz) {
    pcl::PointXYZL q;
    q.getVector3fMap() = p.getVector3fMap();
    q.label = 7;
    cloud->push_back(q);
  }
  pcl_ribbons::RibbonEstimation<pcl::PointXYZL> est;
  est.setInputCloud(cloud);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  est.compute(frames);
  ASSERT_EQ(frames.size(), cloud->size());
  for (const auto& f : frames) {
    ASSERT_TRUE(f.valid);
    EXPECT_NEAR(std::abs(f.normal_z), 1.f, 1e-5f);
  }
}
