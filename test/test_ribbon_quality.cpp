// Ribbon quality floors on the three kinds of cloud of the linker issue and the samplings of the
// ribbon length issue; the benchmark prints the same figures as a table (ribbons_benchmark
// --quality-only). Lengths here are the mean of the u and v length-weighted mean lengths.
#include <cstdio>

#include <gtest/gtest.h>

#include "quality_clouds.h"
#include "ribbon_checks.h"

namespace {

void
compare(const quality_clouds::Cloud::ConstPtr& cloud, double min_ours_wml, double min_gain)
{
  const auto plain = quality_clouds::measure(cloud, quality_clouds::plainMethod());
  const auto ours = quality_clouds::measure(cloud, quality_clouds::defaultMethod());
  EXPECT_GE(ours.weighted_mean_length, min_ours_wml);
  EXPECT_GE(ours.weighted_mean_length, min_gain * plain.weighted_mean_length);
  EXPECT_LE(ours.turning_angle_deg, plain.turning_angle_deg);
  EXPECT_LE(ours.singleton_fraction, plain.singleton_fraction);
  EXPECT_LE(ours.uv_abs_cos, 0.3);
}

const std::string bunny_mesh = std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply";

/**
 * The ribbon length issue's floors: today's defaults against pcl_ribbons 0.2's (12 neighbours
 * for everything): at least `min_gain` times longer, turning and singletons no higher, u and v
 * near perpendicular.
 */
quality_clouds::Quality
compareWithNarrow(const quality_clouds::Cloud::ConstPtr& cloud,
                  double min_gain,
                  double max_singletons)
{
  const auto before = quality_clouds::measure(cloud, quality_clouds::narrowMethod());
  const auto ours = quality_clouds::measure(cloud, quality_clouds::defaultMethod());
  EXPECT_GE(ours.weighted_mean_length, min_gain * before.weighted_mean_length);
  EXPECT_LE(ours.turning_angle_deg, before.turning_angle_deg);
  EXPECT_LE(ours.singleton_fraction, before.singleton_fraction);
  EXPECT_LE(ours.singleton_fraction, max_singletons);
  EXPECT_LE(ours.uv_abs_cos, 0.3);
  return ours;
}

} // namespace

TEST(RibbonQuality, RandomResampling)
{
  // 36k points at random on bun_zipper's faces: 27.4 -> 72.3 (2.63x), turning 35.8 -> 26.0 deg,
  // singletons 3.8% -> 0.8%, |cos| 0.39 -> 0.28. The floor: 2x its 29 (58 for u + v).
  const auto cloud = quality_clouds::randomResampling(bunny_mesh, 36000);
  const auto ours = compareWithNarrow(cloud, 2.0, 0.02);
  EXPECT_GE(ours.weighted_mean_length, 58.0);
}

TEST(RibbonQuality, PoissonDiskResampling)
{
  // About 16k points: 80.8 -> 88.7, turning 30.9 -> 23.1, |cos| 0.33 -> 0.22.
  compareWithNarrow(quality_clouds::poissonDiskResampling(bunny_mesh, 17000), 1.05, 0.01);
}

TEST(RibbonQuality, NoisySingleViewScan)
{
  // Range noise of one pixel (the point spacing): 23.2 -> 60.3 (2.59x), turning 52.4 -> 43.9.
  const auto cloud = quality_clouds::noisySingleViewScan(bunny_mesh);
  const auto ours = compareWithNarrow(cloud, 2.0, 0.02);
  EXPECT_GE(ours.weighted_mean_length, 40.0); // 2x the 40 for u + v
}

TEST(RibbonQuality, JitteredGrid)
{
  // Averaged over four seeds: 40.4 plain, 136.4 ours (86.0 with 0.2's 12 neighbours). On a plane
  // Alg. 1 carries the first seed's frame everywhere, at a random angle to the lattice. Mutual
  // links took 0.2 from 59.7 to 86.0, the wide neighbourhood to 136.4.
  compare(quality_clouds::jitteredGrid(), 86.0, 2.0);
}

TEST(RibbonQuality, NonUniformTube)
{
  // 7.8 plain, 86.4 ours (28.9 with 0.2's 12 neighbours): the wider reach does most of it.
  compare(quality_clouds::nonUniformTube(), 28.9, 3.0); // a 4:1 tube
}

TEST(RibbonQuality, SingleViewScan)
{
  // 31.5 plain, 100.7 ours (69.2 with 0.2's 12 neighbours).
  compare(quality_clouds::singleViewScan(bunny_mesh), 69.2, 2.0);
}

namespace {

/** Whatever chooses Left/Right or the start order keeps the partition and the linked steps. */
void
expectTheInvariants(const quality_clouds::Cloud::ConstPtr& cloud)
{
  for (const bool mutual : { true, false }) {
    SCOPED_TRACE(mutual ? "mutual links" : "one-sided links");
    pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
    est.setInputCloud(cloud);
    editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.mutual_links = mutual; });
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

} // namespace

TEST(RibbonQuality, InvariantsHoldOnTheJitteredGrid)
{
  expectTheInvariants(quality_clouds::jitteredGrid());
}

TEST(RibbonQuality, InvariantsHoldOnTheNonUniformTube)
{
  expectTheInvariants(quality_clouds::nonUniformTube());
}

TEST(RibbonQuality, InvariantsHoldOnTheSingleViewScan)
{
  expectTheInvariants(quality_clouds::singleViewScan(bunny_mesh));
}

TEST(RibbonQuality, InvariantsHoldOnTheNoisySingleViewScan)
{
  expectTheInvariants(quality_clouds::noisySingleViewScan(bunny_mesh));
}
