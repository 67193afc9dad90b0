// Ribbon quality floors on the three kinds of cloud of the linker issue; the benchmark prints the
// same figures as a table (ribbons_benchmark --quality).
#include <cstdio>

#include <gtest/gtest.h>

#include "quality_clouds.h"
#include "ribbon_checks.h"

namespace {

void
compare(const char* name,
        const quality_clouds::Cloud::ConstPtr& cloud,
        double min_ours_wml,
        double min_gain)
{
  const auto plain = quality_clouds::measure(cloud, quality_clouds::plainMethod());
  const auto ours = quality_clouds::measure(cloud, quality_clouds::defaultMethod());
  std::printf("%s: plain wml %.1f turn %.1f single %.3f | ours wml %.1f turn %.1f single %.3f\n",
              name,
              plain.weighted_mean_length,
              plain.turning_angle_deg,
              plain.singleton_fraction,
              ours.weighted_mean_length,
              ours.turning_angle_deg,
              ours.singleton_fraction);
  EXPECT_GE(ours.weighted_mean_length, min_ours_wml);
  EXPECT_GE(ours.weighted_mean_length, min_gain * plain.weighted_mean_length);
  EXPECT_LE(ours.turning_angle_deg, plain.turning_angle_deg);
  EXPECT_LE(ours.singleton_fraction, plain.singleton_fraction);
}

} // namespace

TEST(RibbonQuality, JitteredGrid)
{
  // Averaged over four seeds: 40.4 plain, 86.0 ours (2.13x). On a plane Alg. 1 carries the first
  // seed's frame everywhere, at a random angle to the lattice: one seed gives rows (135), a frame
  // near the diagonal gives 52. Mutual links took it from 59.7 to 86.0.
  compare("jittered grid", quality_clouds::jitteredGrid(), 80.0, 2.0);
}

TEST(RibbonQuality, NonUniformTube)
{
  // 7.8 plain, 28.9 ours (3.7x): the wider link radius does most of it.
  compare("4:1 tube", quality_clouds::nonUniformTube(), 26.0, 3.0);
}

TEST(RibbonQuality, SingleViewScan)
{
  // 31.5 plain, 69.2 ours (2.2x).
  compare("single-view scan",
          quality_clouds::singleViewScan(std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply"),
          63.0,
          2.0);
}

TEST(RibbonQuality, InvariantsHoldOnTheQualityClouds)
{
  // Whatever chooses Left/Right or the start order keeps the partition and the linked steps.
  const quality_clouds::Cloud::Ptr clouds[] = {
    quality_clouds::jitteredGrid(),
    quality_clouds::nonUniformTube(),
    quality_clouds::singleViewScan(std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply")
  };
  for (const auto& cloud : clouds)
    for (const bool mutual : { true, false }) {
      pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
      est.setInputCloud(cloud);
      est.setMutualLinks(mutual);
      pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
      est.compute(frames);
      const auto graph = pcl_ribbons::makeRibbonGraph(*cloud, frames);
      for (const auto dir : { pcl_ribbons::RibbonDirection::u, pcl_ribbons::RibbonDirection::v }) {
        const auto set = pcl_ribbons::linkRibbons(graph, dir);
        ribbon_checks::expectPartition(set, graph);
        ribbon_checks::expectLinkedSteps(set, graph);
      }
    }
}
