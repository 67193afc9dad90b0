// RibbonDecimator: the Chaikin filters checked rather than trusted, the length rules, smooth
// curves, and the bunny's point counts.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_decimator.h>
#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_linker.h>

#include "pipeline.h"
#include "ribbon_checks.h"
#include "test_clouds.h"

using namespace pcl_ribbons;

namespace {

std::vector<Eigen::Vector3f>
randomCurve(std::size_t n, unsigned seed)
{
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<Eigen::Vector3f> c(n);
  for (auto& p : c)
    p = Eigen::Vector3f(u(rng), u(rng), u(rng));
  return c;
}

float
maxDistance(const std::vector<Eigen::Vector3f>& a, const std::vector<Eigen::Vector3f>& b)
{
  EXPECT_EQ(a.size(), b.size());
  float m = 0.f;
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i)
    m = std::max(m, (a[i] - b[i]).norm());
  return m;
}

/** A graph of the curves' points (node = row) and a u-set with one ribbon a curve. */
struct Input
{
  std::shared_ptr<RibbonGraph> graph = std::make_shared<RibbonGraph>();
  std::shared_ptr<RibbonSet> ribbons = std::make_shared<RibbonSet>();
};

Input
levelOf(const std::vector<std::vector<Eigen::Vector3f>>& curves)
{
  Input in;
  std::size_t n = 0;
  for (const auto& c : curves)
    n += c.size();
  RibbonGraph& g = *in.graph;
  g.resizeIdentity(n);
  std::vector<std::vector<index_t>> ids;
  index_t at = 0;
  for (const auto& c : curves) {
    std::vector<index_t> rib;
    for (std::size_t i = 0; i < c.size(); ++i, ++at) {
      rib.push_back(at);
      g.xyz[at] = c[i];
      g.normal[at] = Eigen::Vector3f::UnitZ();
      g.u[at] = Eigen::Vector3f::UnitX();
      g.v[at] = Eigen::Vector3f::UnitY();
      g.scale[at] = 0.01f;
      g.curvature[at] = 0.f;
      g.valid[at] = 1;
      g.oriented[at] = 0;
      g.left[at] = i > 0 ? at - 1 : at;
      g.right[at] = i + 1 < c.size() ? at + 1 : at;
      g.up[at] = g.down[at] = at;
    }
    ids.push_back(rib);
  }
  in.ribbons->reset(RibbonDirection::u, n);
  for (const auto& rib : ids)
    in.ribbons->append(rib.data(), rib.size());
  return in;
}

} // namespace

TEST(Chaikin, ReverseOfSubdivisionGivesTheCoarseCurveAndNoDetail)
{
  for (std::size_t n = 4; n <= 24; ++n) {
    const auto c = randomCurve(n, static_cast<unsigned>(n));
    const auto f = chaikinSubdivide(c);
    ASSERT_EQ(f.size(), 2 * n - 2);
    std::vector<Eigen::Vector3f> back, d;
    chaikinReverse(f, back, d);
    EXPECT_LT(maxDistance(back, c), 1e-5f) << "n = " << n;
    ASSERT_EQ(d.size(), n - 2);
    for (const auto& x : d)
      EXPECT_LT(x.norm(), 1e-5f) << "n = " << n;
  }
}

TEST(Chaikin, ReconstructionGivesBackAnyFineCurve)
{
  for (std::size_t N = 6; N <= 40; N += 2) {
    const auto f = randomCurve(N, static_cast<unsigned>(100 + N));
    std::vector<Eigen::Vector3f> c, d;
    chaikinReverse(f, c, d);
    EXPECT_EQ(c.size(), N / 2 + 1);
    EXPECT_LT(maxDistance(chaikinReconstruct(c, d), f), 1e-5f) << "N = " << N;
  }
}

TEST(Chaikin, SubdivisionOfALineStaysOnIt)
{
  std::vector<Eigen::Vector3f> c;
  for (int i = 0; i < 6; ++i)
    c.emplace_back(static_cast<float>(i), 0.f, 0.f);
  const auto f = chaikinSubdivide(c);
  EXPECT_EQ(f.front(), c.front());
  EXPECT_EQ(f.back(), c.back());
  for (std::size_t i = 1; i < f.size(); ++i)
    EXPECT_GT(f[i].x(), f[i - 1].x()); // monotone along the line
}

TEST(RibbonDecimator, LengthRules)
{
  std::size_t kept = 0;
  EXPECT_EQ(decimationRule(5, &kept), DecimationRule::unchanged);
  EXPECT_EQ(kept, 5u);
  EXPECT_EQ(decimationRule(1, &kept), DecimationRule::unchanged);
  EXPECT_EQ(kept, 1u);
  EXPECT_EQ(decimationRule(6, &kept), DecimationRule::even);
  EXPECT_EQ(kept, 4u);
  EXPECT_EQ(decimationRule(100, &kept), DecimationRule::even);
  EXPECT_EQ(kept, 51u);
  EXPECT_EQ(decimationRule(7, &kept), DecimationRule::odd_last_kept); // 6 -> 4, plus the end
  EXPECT_EQ(kept, 5u);
  EXPECT_EQ(decimationRule(9, &kept), DecimationRule::odd_last_kept);
  EXPECT_EQ(kept, 6u); // 8 -> 5, plus the last point
}

TEST(RibbonDecimator, CountsFollowTheRulesAndDetailsReconstruct)
{
  const std::vector<std::size_t> lengths{ 1, 3, 5, 6, 7, 9, 20, 33 };
  std::vector<std::vector<Eigen::Vector3f>> curves;
  for (const auto n : lengths)
    curves.push_back(randomCurve(n, static_cast<unsigned>(n)));
  const Input fine = levelOf(curves);
  const DecimationLevel coarse = decimateOnce(*fine.graph, *fine.ribbons, 2);
  ASSERT_EQ(coarse.ribbons.size(), lengths.size());
  std::size_t total = 0;
  for (std::size_t r = 0; r < lengths.size(); ++r) {
    std::size_t kept = 0;
    decimationRule(lengths[r], &kept);
    EXPECT_EQ(coarse.ribbons[r].size(), kept) << "ribbon of " << lengths[r];
    total += kept;
    if (lengths[r] < 6) { // unchanged
      for (std::size_t i = 0; i < lengths[r]; ++i)
        EXPECT_EQ(coarse.graph.xyz[coarse.ribbons[r][i]], curves[r][i]);
    }
  }
  EXPECT_EQ(coarse.graph.size(), total);
  const auto back = coarse.reconstructRibbons();
  for (std::size_t r = 0; r < lengths.size(); ++r)
    EXPECT_LT(maxDistance(back[r], curves[r]), 1e-5f) << "ribbon of " << lengths[r];
  // The new set partitions the new cloud, and its steps are its links.
  const RibbonGraph& g = coarse.graph;
  EXPECT_NO_THROW(g.check());
  ribbon_checks::expectPartition(coarse.ribbons, g);
  ribbon_checks::expectLinkedSteps(coarse.ribbons, g);
}

TEST(RibbonDecimator, ASmoothCurveStaysCloseAfterTwoLevels)
{
  // 161 points on a quarter of the unit circle (spacing 0.0098): two levels leave 42 points,
  // 4 times sparser, each within 1e-3 of the circle.
  std::vector<Eigen::Vector3f> arc;
  for (int i = 0; i <= 160; ++i) {
    const float t = static_cast<float>(M_PI) / 2.f * i / 160.f;
    arc.emplace_back(std::cos(t), std::sin(t), 0.f);
  }
  RibbonDecimator dec;
  const Input fine = levelOf({ arc });
  dec.setInput(fine.graph, fine.ribbons);
  dec.setLevels(2);
  const auto levels = dec.compute();
  ASSERT_EQ(levels.size(), 2u);
  EXPECT_EQ(levels[0].graph.xyz.size(), 82u); // odd: 160 -> 81, plus the end
  EXPECT_EQ(levels[1].graph.xyz.size(), 42u); // even: 82 -> 42
  float worst = 0.f;
  for (const auto& p : levels[1].graph.xyz)
    worst = std::max(worst, std::abs(p.norm() - 1.f));
  EXPECT_LT(worst, 1e-3f);
  // The ends stay put.
  EXPECT_LT((levels[1].graph.xyz.front() - arc.front()).norm(), 1e-6f);
  EXPECT_LT((levels[1].graph.xyz.back() - arc.back()).norm(), 1e-6f);
}

TEST(RibbonDecimator, FramesStayOrthonormal)
{
  const auto bunny = test_clouds::bunnyMesh();
  const auto e = pipeline::estimate(bunny.cloud);
  RibbonDecimator dec;
  dec.setInput(e.graph, pipeline::link(*e.graph, RibbonDirection::v));
  const DecimationLevel l = dec.computeCoarsest();
  for (std::size_t i = 0; i < l.graph.size(); ++i) {
    const Eigen::Vector3f n = l.graph.normal[i], u = l.graph.u[i], v = l.graph.v[i];
    ASSERT_NEAR(n.norm(), 1.f, 1e-4f);
    ASSERT_NEAR(u.norm(), 1.f, 1e-4f);
    ASSERT_NEAR(v.norm(), 1.f, 1e-4f);
    ASSERT_NEAR(n.dot(u), 0.f, 1e-4f);
    ASSERT_NEAR(n.dot(v), 0.f, 1e-4f);
    ASSERT_GT(l.graph.scale[i], 0.f);
  }
}

namespace {

/** Two levels of bun_zipper's ribbons along `dir` (default estimation and linking). */
std::vector<DecimationLevel>
bunnyLevels(RibbonDirection dir)
{
  const auto bunny = test_clouds::bunnyMesh();
  const auto e = pipeline::estimate(bunny.cloud);
  RibbonDecimator dec;
  dec.setInput(e.graph, pipeline::link(*e.graph, dir));
  dec.setLevels(2);
  return dec.compute();
}

} // namespace

// bun_zipper's 35,947 points: long ribbons (mean length about 27) lose almost half their points a
// level; the paper's 100k -> 96k -> 69k came from shorter ribbons.

TEST(RibbonDecimator, BunnyPointCountsOfTheUribbons)
{
  // u 19289 -> 11057 until the normals of rough pruned neighbourhoods were checked against the
  // whole row (3.4% of the rows).
  const auto levels = bunnyLevels(RibbonDirection::u);
  ASSERT_EQ(levels.size(), 2u);
  EXPECT_EQ(levels[0].graph.xyz.size(), 19285u);
  EXPECT_EQ(levels[1].graph.xyz.size(), 11042u);
}

TEST(RibbonDecimator, BunnyPointCountsOfTheVribbons)
{
  // 19297 -> 11061 until the PCA of thin pruned neighbourhoods was checked against the whole row
  // (one vertex); 19295 -> 11057 until the normals of rough ones were.
  const auto levels = bunnyLevels(RibbonDirection::v);
  ASSERT_EQ(levels.size(), 2u);
  EXPECT_EQ(levels[0].graph.xyz.size(), 19265u);
  EXPECT_EQ(levels[1].graph.xyz.size(), 11031u);
}

TEST(RibbonDecimator, BadInputIsRefusedInEveryBuild)
{
  std::vector<Eigen::Vector3f> c, d;
  EXPECT_THROW(chaikinReverse(std::vector<Eigen::Vector3f>(4), c, d), InvalidInputError);
  EXPECT_THROW(chaikinReverse(std::vector<Eigen::Vector3f>(7), c, d), InvalidInputError);
  EXPECT_THROW(chaikinSubdivide(std::vector<Eigen::Vector3f>(2)), InvalidInputError);
  EXPECT_THROW(chaikinReconstruct(std::vector<Eigen::Vector3f>(4), std::vector<Eigen::Vector3f>(1)),
               InvalidInputError);
  RibbonDecimator dec;
  EXPECT_THROW(dec.compute(), InvalidInputError);
  const Input in = levelOf({ randomCurve(10, 1) });
  auto other = std::make_shared<RibbonSet>();
  other->reset(RibbonDirection::u, 3);
  dec.setInput(in.graph, other);
  EXPECT_THROW(dec.compute(), InvalidInputError);
  dec.setInput(in.graph, in.ribbons);
  dec.setLevels(0);
  EXPECT_THROW(dec.compute(), InvalidInputError);
}
