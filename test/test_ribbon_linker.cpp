// RibbonLinker: partitions, linked steps, separation, and the grid's rows and columns.
#include <gtest/gtest.h>
#include <pcl/common/point_tests.h>
#include <pcl/io/pcd_io.h>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/ribbon_statistics.h>

#include "estimation/stages.h"
#include "pipeline.h"
#include "ribbon_checks.h"
#include "test_clouds.h"

using namespace pcl_ribbons;

namespace {

template<typename PointT>
RibbonGraph
graphOf(const typename pcl::PointCloud<PointT>::ConstPtr& cloud,
        const std::function<void(RibbonEstimation<PointT>&)>& configure = {})
{
  return *pipeline::estimateWith<PointT>(cloud, configure).graph;
}

void
expectGoodSets(const RibbonGraph& g, const LinkerParams& params = {})
{
  for (const auto dir : { RibbonDirection::u, RibbonDirection::v }) {
    const RibbonSet set = linkRibbons(g, dir, params);
    EXPECT_EQ(set.direction, dir);
    ribbon_checks::expectPartition(set, g);
    ribbon_checks::expectLinkedSteps(set, g);
  }
}

} // namespace

TEST(RibbonStatistics, FloatStepOverSpacing)
{
  // A float's step is 0.5 from 4,194,304 to 8,388,608 (a UTM northing), 2^-23 at 1.
  EXPECT_NEAR(pcl_ribbons::floatStepOverSpacing(5123456.f, { 0.1f, 0.2f, 0.25f }), 2.5, 1e-6);
  EXPECT_DOUBLE_EQ(pcl_ribbons::floatStepOverSpacing(-1.f, { 1.f }), std::ldexp(1.0, -23));
  // Spacings that are not finite or zero are skipped; none left, or none given: 0.
  const float nan = std::numeric_limits<float>::quiet_NaN();
  EXPECT_DOUBLE_EQ(pcl_ribbons::floatStepOverSpacing(5123456.f, { nan, 0.f, 0.5f }), 1.0);
  EXPECT_EQ(pcl_ribbons::floatStepOverSpacing(5123456.f, { nan, 0.f }), 0.0);
  EXPECT_EQ(pcl_ribbons::floatStepOverSpacing(5123456.f, {}), 0.0);
  // The bunny's vertices near zero: a float's step is a millionth of their spacing or less.
  const auto e = pipeline::estimate(test_clouds::bunnyMesh().cloud);
  EXPECT_LT(pcl_ribbons::floatStepOverSpacing(*e.graph), 1e-4);
}

TEST(RibbonLinker, PartitionAndLinkedStepsOnTheBunny)
{
  const auto bunny = test_clouds::bunnyMesh();
  const RibbonGraph g = graphOf<pcl::PointXYZ>(bunny.cloud);
  for (const bool detours : { false, true })
    expectGoodSets(g, LinkerParams{ 7, detours });
}

TEST(RibbonLinker, NanRowsAreInNoRibbon)
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZRGBA>>();
  ASSERT_EQ(
    pcl::io::loadPCDFile(test_clouds::dataPath("table_scene_mug_stereo_textured.pcd"), *cloud), 0);
  const RibbonGraph g = graphOf<pcl::PointXYZRGBA>(cloud);
  expectGoodSets(g);
}

TEST(RibbonLinker, TwoSpheresApartShareNoRibbon)
{
  auto cloud = test_clouds::sphere(3000, 1.f, 3);
  const auto other = test_clouds::sphere(3000, 1.f, 4, Eigen::Vector3f(5.f, 0.f, 0.f));
  *cloud += *other;
  const RibbonGraph g = graphOf<pcl::PointXYZ>(cloud);
  for (const auto dir : { RibbonDirection::u, RibbonDirection::v }) {
    const RibbonSet set = linkRibbons(g, dir);
    ribbon_checks::expectPartition(set, g);
    for (std::size_t r = 0; r < set.size(); ++r) {
      const auto rib = set[r];
      const bool first = g.row[rib[0]] < 3000;
      for (const auto p : rib)
        ASSERT_EQ(g.row[p] < 3000, first) << "ribbon " << r << " crosses between the spheres";
    }
  }
}

TEST(RibbonLinker, GridRowsAndColumns)
{
  const int nx = 30, ny = 24;
  const auto cloud = test_clouds::grid(nx, ny, 1.f, 1.7f);
  // Alg. 1 seeded inside the grid carries an axis-aligned frame everywhere (see the estimation
  // test); boundary points then link along the grid too.
  std::uint64_t seed = 1;
  while (true) {
    const auto r = detail::seededPermutation(cloud->size(), seed)[0];
    if (r % nx >= 3 && r % nx < nx - 3 && r / nx >= 3 && r / nx < ny - 3)
      break;
    ++seed;
  }
  const RibbonGraph g = graphOf<pcl::PointXYZ>(cloud, [&](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) { p.links.seed = seed; });
  });
  for (const bool detours : { false, true }) {
    const RibbonSet u = linkRibbons(g, RibbonDirection::u, { 3, detours });
    const RibbonSet v = linkRibbons(g, RibbonDirection::v, { 3, detours });
    // alpha1 runs along y (the larger spacing): u-ribbons are the columns, v-ribbons the rows.
    ASSERT_EQ(u.size(), static_cast<std::size_t>(nx));
    ASSERT_EQ(v.size(), static_cast<std::size_t>(ny));
    for (std::size_t r = 0; r < u.size(); ++r) {
      const auto nodes = u[r];
      std::vector<index_t> rib;
      for (const index_t p : nodes)
        rib.push_back(g.row[p]);
      ASSERT_EQ(rib.size(), static_cast<std::size_t>(ny));
      const int column = rib[0] % nx;
      const int step = rib[1] - rib[0];
      ASSERT_TRUE(step == nx || step == -nx);
      for (std::size_t i = 0; i < rib.size(); ++i)
        ASSERT_EQ(rib[i], rib[0] + static_cast<int>(i) * step) << "column " << column;
    }
    for (std::size_t r = 0; r < v.size(); ++r) {
      const auto nodes = v[r];
      std::vector<index_t> rib;
      for (const index_t p : nodes)
        rib.push_back(g.row[p]);
      ASSERT_EQ(rib.size(), static_cast<std::size_t>(nx));
      const int step = rib[1] - rib[0];
      ASSERT_TRUE(step == 1 || step == -1);
      for (std::size_t i = 0; i < rib.size(); ++i)
        ASSERT_EQ(rib[i], rib[0] + static_cast<int>(i) * step);
    }
    EXPECT_NEAR(meanUVAbsCos(u, v, g), 0.0, 1e-6);
  }
}

TEST(RibbonLinker, SameSeedSameRibbonsWithOneAndTwoThreads)
{
  const auto bunny = test_clouds::bunnyMesh();
  auto graphWith = [&](unsigned threads) {
    return graphOf<pcl::PointXYZ>(bunny.cloud, [&](auto& e) { e.setNumberOfThreads(threads); });
  };
  const RibbonGraph g1 = graphWith(1), g2 = graphWith(2);
  for (const auto dir : { RibbonDirection::u, RibbonDirection::v }) {
    const RibbonSet a = linkRibbons(g1, dir, { 11, true });
    const RibbonSet b = linkRibbons(g2, dir, { 11, true });
    EXPECT_EQ(a.points, b.points);
    EXPECT_EQ(a.offsets, b.offsets);
    const RibbonSet c = linkRibbons(g1, dir, { 12, true });
    EXPECT_NE(a.points, c.points);
  }
}

TEST(RibbonLinker, BothSetsAtOnceAreEachSetAloneOnAnyThreadCount)
{
  const auto bunny = test_clouds::bunnyMesh();
  const auto graph = std::make_shared<const RibbonGraph>(graphOf<pcl::PointXYZ>(bunny.cloud));
  const RibbonSet u1 = linkRibbons(*graph, RibbonDirection::u);
  const RibbonSet v1 = linkRibbons(*graph, RibbonDirection::v);
  ASSERT_GT(u1.size(), 10u);
  for (const thread_count threads : { 1u, 2u, 3u, 0u }) {
    RibbonLinker linker;
    linker.setInputGraph(graph);
    linker.setNumberOfThreads(threads);
    RibbonSet u, v;
    linker.compute(u, v);
    EXPECT_EQ(u.points, u1.points) << threads;
    EXPECT_EQ(u.offsets, u1.offsets) << threads;
    EXPECT_EQ(v.points, v1.points) << threads;
    EXPECT_EQ(v.offsets, v1.offsets) << threads;
    EXPECT_EQ(u.ribbon_of, u1.ribbon_of) << threads;
    EXPECT_EQ(v.position_of, v1.position_of) << threads;
    EXPECT_EQ(linker.compute(RibbonDirection::v).points, v1.points) << threads;
  }
}

TEST(RibbonLinker, BunnyRibbonQuality)
{
  const auto bunny = test_clouds::bunnyMesh();
  const RibbonGraph g = graphOf<pcl::PointXYZ>(bunny.cloud);
  // The length-weighted mean length is carried by the few longest ribbons, so it varies from
  // seed to seed by about 10%: the floors are on the mean of four start orders.
  RibbonStatistics su{}, sv{};
  double uv = 0.0;
  const std::uint64_t seeds[] = { 1, 2, 3, 4 };
  for (const std::uint64_t seed : seeds) {
    LinkerParams params;
    params.seed = seed;
    const RibbonSet u = linkRibbons(g, RibbonDirection::u, params);
    const RibbonSet v = linkRibbons(g, RibbonDirection::v, params);
    const auto qu = computeRibbonStatistics(u, g), qv = computeRibbonStatistics(v, g);
    EXPECT_EQ(qu.points, g.size() - std::count(g.valid.begin(), g.valid.end(), 0));
    su.weighted_mean_length += qu.weighted_mean_length / 4;
    sv.weighted_mean_length += qv.weighted_mean_length / 4;
    su.turning_angle_deg_mean += qu.turning_angle_deg_mean / 4;
    sv.turning_angle_deg_mean += qv.turning_angle_deg_mean / 4;
    su.singleton_fraction += qu.singleton_fraction / 4;
    sv.singleton_fraction += qv.singleton_fraction / 4;
    uv += meanUVAbsCos(u, v, g) / 4;
  }
  // Measured with the defaults (mean of seeds 1-4): u 113 and v 128 points, 17.2 and 19.5
  // degrees, 0.5% singletons, |cos| 0.30. With one-sided links (the paper's): u 91, v 135,
  // 14.2 and 13.8 degrees, 1.6%, |cos| 0.16: mutual links trade some straightness on this
  // irregular mesh for longer u-ribbons and a third of the singletons.
  EXPECT_GT(su.weighted_mean_length, 100.0);
  EXPECT_GT(sv.weighted_mean_length, 115.0);
  EXPECT_LT(su.turning_angle_deg_mean, 21.0);
  EXPECT_LT(sv.turning_angle_deg_mean, 21.0);
  EXPECT_LT(su.singleton_fraction, 0.01);
  EXPECT_LT(sv.singleton_fraction, 0.01);
  EXPECT_LT(uv, 0.33);
}

TEST(RibbonLinker, NextLRAndUDFollowTheLinks)
{
  const auto bunny = test_clouds::bunnyMesh();
  const auto e = pipeline::estimate(bunny.cloud);
  const RibbonGraph& g = *e.graph;
  int checked = 0;
  for (index_t b = 0; b < static_cast<index_t>(g.size()); b += 7) {
    // Walking back along a link gives the other link (docs/design.md, "next_LR").
    if (g.left[b] != b && g.right[b] != b && g.left[b] != g.right[b]) {
      EXPECT_EQ(g.nextLR(g.left[b], b), g.right[b]);
      EXPECT_EQ(g.nextLR(g.right[b], b), g.left[b]);
      ++checked;
    }
    if (g.up[b] != b && g.down[b] != b && g.up[b] != g.down[b]) {
      EXPECT_EQ(g.nextUD(g.up[b], b), g.down[b]);
      EXPECT_EQ(g.nextUD(g.down[b], b), g.up[b]);
    }
    // From elsewhere, the link that goes farther on.
    const index_t a = b == 0 ? 1 : 0;
    if (g.left[b] != a && g.right[b] != a) {
      const Eigen::Vector3f step = g.xyz[b] - g.xyz[a];
      const index_t n = g.nextLR(a, b);
      const index_t other = n == g.left[b] ? g.right[b] : g.left[b];
      EXPECT_GE((g.xyz[n] - g.xyz[b]).dot(step), (g.xyz[other] - g.xyz[b]).dot(step));
    }
  }
  EXPECT_GT(checked, 3000);
}

TEST(RibbonLinker, TheEstimationsGraphEqualsTheGraphOfItsFrames)
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZRGBA>>();
  ASSERT_EQ(
    pcl::io::loadPCDFile(test_clouds::dataPath("table_scene_mug_stereo_textured.pcd"), *cloud), 0);
  RibbonEstimation<pcl::PointXYZRGBA> est;
  est.setInputCloud(cloud);
  pcl::PointCloud<RibbonFrame> frames;
  est.compute(frames);
  ASSERT_TRUE(est.getGraph());
  const auto rebuilt = std::make_shared<const RibbonGraph>(makeRibbonGraph(*cloud, frames));
  EXPECT_EQ(rebuilt->row, est.getGraph()->row);
  EXPECT_EQ(rebuilt->left, est.getGraph()->left);
  RibbonLinker fromFrames, fromEstimation;
  fromFrames.setInputGraph(rebuilt);
  fromEstimation.setInputGraph(est.getGraph());
  RibbonSet u1, v1, u2, v2;
  fromFrames.compute(u1, v1);
  fromEstimation.compute(u2, v2);
  EXPECT_EQ(u1.points, u2.points);
  EXPECT_EQ(u1.offsets, u2.offsets);
  EXPECT_EQ(v1.points, v2.points);
  EXPECT_EQ(u1.ribbon_of, u2.ribbon_of);
  // The frame cloud of the graph is the estimation's output, row for row.
  const auto back = toFrameCloud(*est.getGraph());
  ASSERT_EQ(back.size(), frames.size());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    ASSERT_EQ(back[i].left, frames[i].left);
    ASSERT_EQ(back[i].valid, frames[i].valid);
  }
}

// The stale-state case of issue 9: setOrderedGraph on a 400-point cloud, then setInput on a
// 900-point one, linked the 400. The linker now has one input, so the graph given last is the
// one linked.
TEST(RibbonLinker, TheGraphGivenLastIsTheOneLinked)
{
  const auto small = test_clouds::grid(20, 20, 1.f, 1.7f);
  const auto large = test_clouds::grid(30, 30, 1.f, 1.7f);
  auto graphOfCloud = [](const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& c) {
    RibbonEstimation<pcl::PointXYZ> est;
    est.setInputCloud(c);
    pcl::PointCloud<RibbonFrame> frames;
    est.compute(frames);
    return est.getGraph();
  };
  RibbonLinker linker;
  linker.setInputGraph(graphOfCloud(small));
  EXPECT_EQ(linker.compute(RibbonDirection::u).points.size(), 400u);
  linker.setInputGraph(graphOfCloud(large));
  EXPECT_EQ(linker.compute(RibbonDirection::u).points.size(), 900u);
  RibbonLinker empty;
  EXPECT_THROW(empty.compute(RibbonDirection::u), InvalidInputError);
}

TEST(RibbonSet, AppendRefusesANodeOutsideItsMaps)
{
  // A library caller's ribbon with a node the set's maps do not have: refused with a sentence,
  // and the set as it was (before the check, the maps were written past their end).
  pcl_ribbons::RibbonSet set;
  set.reset(pcl_ribbons::RibbonDirection::u, 10);
  const pcl_ribbons::index_t good[] = { 1, 2, 3 };
  set.append(good, 3);
  for (const pcl_ribbons::index_t bad : { 10, -1, 1000000 }) {
    const pcl_ribbons::index_t ribbon[] = { 4, bad, 5 };
    EXPECT_THROW(set.append(ribbon, 3), pcl_ribbons::InvalidInputError);
  }
  EXPECT_EQ(set.size(), 1u);
  EXPECT_EQ(set.points.size(), 3u);
  EXPECT_EQ(set.ribbon_of[4], -1);
  EXPECT_EQ(set.ribbon_of[2], 0);
  EXPECT_EQ(set.position_of[3], 2);
}

TEST(RibbonLinker, ThreadsGrowingAheadGiveTheRibbonsOfOne)
{
  // 120,000 points are 30 start blocks. Every block grown ahead on the untouched forest and then
  // committed in order is the timing with the most ribbons grown again; the threads take some
  // timing in between.
  const auto cloud = test_clouds::sphere(120000, 1.f, 5);
  const RibbonGraph g = graphOf<pcl::PointXYZ>(cloud);
  for (const bool detours : { true, false }) {
    for (const auto dir : { RibbonDirection::u, RibbonDirection::v }) {
      const LinkerParams params{ 9, detours };
      const RibbonSet one = detail::linkRibbonsOnLinks(g, dir, params, 1);
      detail::LinkingCounts ahead;
      const RibbonSet all = detail::linkRibbonsAllAhead(g, dir, params, ahead);
      EXPECT_EQ(all.points, one.points);
      EXPECT_EQ(all.offsets, one.offsets);
      EXPECT_EQ(ahead.blocks, 30u);
      // Both ways of committing a ribbon grown ahead are taken.
      EXPECT_GT(ahead.ribbons_replayed, 1000u);
      EXPECT_GT(ahead.ribbons_regrown, 100u);
      for (const thread_count threads : { 2u, 3u, 4u, 8u }) {
        detail::LinkingCounts counts;
        const RibbonSet many = detail::linkRibbonsOnLinks(g, dir, params, threads, &counts);
        EXPECT_EQ(many.points, one.points) << threads;
        EXPECT_EQ(many.offsets, one.offsets) << threads;
        EXPECT_EQ(counts.blocks, 30u);
        if (threads < 3) {
          EXPECT_EQ(counts.blocks_ahead, 0u) << "two threads are no faster than one";
        }
      }
    }
  }
  // The threaded paths of the wrapper: both sets at once on shares of three and more.
  const auto graph = std::make_shared<const RibbonGraph>(g);
  RibbonLinker linker;
  linker.setInputGraph(graph);
  linker.setNumberOfThreads(6);
  RibbonSet u, v;
  linker.compute(u, v);
  EXPECT_EQ(u.points, linkRibbons(g, RibbonDirection::u).points);
  EXPECT_EQ(v.points, linkRibbons(g, RibbonDirection::v).points);
}

TEST(RibbonStatistics, TheFiguresDoNotDependOnTheThreads)
{
  // A sphere's 200,000 points give ribbons for several chunks of the sums.
  const auto cloud = test_clouds::sphere(200000, 1.f);
  const RibbonGraph g = graphOf<pcl::PointXYZ>(cloud);
  const RibbonSet u = linkRibbons(g, RibbonDirection::u);
  const RibbonSet v = linkRibbons(g, RibbonDirection::v);
  ASSERT_GT(u.size(), 2 * detail::statistics_chunk);
  const RibbonStatistics one = computeRibbonStatistics(u, g, 1);
  for (const thread_count threads : { 2u, 3u, 0u }) {
    const RibbonStatistics many = computeRibbonStatistics(u, g, threads);
    EXPECT_EQ(many.ribbons, one.ribbons);
    EXPECT_EQ(many.points, one.points);
    EXPECT_EQ(many.weighted_mean_length, one.weighted_mean_length);
    EXPECT_EQ(many.singleton_fraction, one.singleton_fraction);
    EXPECT_EQ(many.step_over_h_median, one.step_over_h_median);
    EXPECT_EQ(many.step_over_h_p95, one.step_over_h_p95);
    EXPECT_EQ(many.turning_angle_deg_mean, one.turning_angle_deg_mean) << threads << " threads";
    EXPECT_EQ(meanUVAbsCos(u, v, g, threads), meanUVAbsCos(u, v, g, 1)) << threads << " threads";
  }
  // The figures themselves: every valid node in one ribbon, steps about H_p apart.
  EXPECT_EQ(one.points, g.size() - std::count(g.valid.begin(), g.valid.end(), 0));
  EXPECT_GT(one.step_over_h_median, 0.5);
  EXPECT_LT(one.step_over_h_median, 3.0);
  EXPECT_GT(one.turning_angle_deg_mean, 0.0);
}
