// RibbonEstimation: frames, alignment and connectivity on clouds whose answer is known.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <tuple>
#include <utility>

#include <gtest/gtest.h>
#include <pcl/common/io.h>
#include <pcl/common/point_tests.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/filters/extract_indices.h>
#include <pcl/io/pcd_io.h>
#include <pcl/search/kdtree.h>

#include "estimation/stages.h"
#include "estimation/grid_knn.h"
#include "estimation/radix_sort.h"
#include <pcl_ribbons/ribbon_estimation.h>

#include "normal_errors.h"
#include "pipeline.h"
#include "quality_clouds.h"
#include "test_clouds.h"

using pcl_ribbons::RibbonEstimation;
using pcl_ribbons::RibbonFrame;
using Frames = pcl::PointCloud<RibbonFrame>;

namespace {

template<typename PointT>
Frames
estimate(const typename pcl::PointCloud<PointT>::ConstPtr& cloud,
         const std::function<void(RibbonEstimation<PointT>&)>& configure = {})
{
  return pipeline::estimateWith<PointT>(cloud, configure).frames;
}

Frames
estimateXYZ(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud,
            const std::function<void(RibbonEstimation<pcl::PointXYZ>&)>& configure = {})
{
  return estimate<pcl::PointXYZ>(cloud, configure);
}

double
degrees(double radians)
{
  return radians * 180.0 / M_PI;
}

/** Unoriented angle between two directions, in degrees. */
double
lineAngle(const Eigen::Vector3f& a, const Eigen::Vector3f& b)
{
  const double c = std::abs(a.normalized().dot(b.normalized()));
  return degrees(std::acos(std::min(1.0, c)));
}

/** Checks what must hold of every row: orthonormal valid frames, NaN-free, links in range. */
void
expectWellFormed(const Frames& frames)
{
  const auto n = static_cast<pcl_ribbons::index_t>(frames.size());
  for (pcl_ribbons::index_t r = 0; r < n; ++r) {
    const RibbonFrame& f = frames[r];
    for (const auto link : { f.left, f.right, f.up, f.down }) {
      ASSERT_GE(link, 0);
      ASSERT_LT(link, n);
    }
    if (!f.valid) {
      EXPECT_TRUE(std::isnan(f.normal_x));
      EXPECT_EQ(f.left, r);
      EXPECT_EQ(f.right, r);
      EXPECT_EQ(f.up, r);
      EXPECT_EQ(f.down, r);
      continue;
    }
    const Eigen::Vector3f u = f.getUVector3fMap(), v = f.getVVector3fMap(),
                          nrm = f.getNormalVector3fMap();
    ASSERT_TRUE(u.allFinite() && v.allFinite() && nrm.allFinite()) << "row " << r;
    ASSERT_TRUE(std::isfinite(f.scale) && std::isfinite(f.curvature)) << "row " << r;
    EXPECT_NEAR(u.norm(), 1.f, 1e-4f);
    EXPECT_NEAR(v.norm(), 1.f, 1e-4f);
    EXPECT_NEAR(nrm.norm(), 1.f, 1e-4f);
    EXPECT_NEAR(u.dot(v), 0.f, 1e-4f);
    EXPECT_NEAR(u.dot(nrm), 0.f, 1e-4f);
    EXPECT_NEAR(v.dot(nrm), 0.f, 1e-4f);
    for (const auto link : { f.left, f.right, f.up, f.down })
      EXPECT_TRUE(link == r || frames[link].valid) << "row " << r << " links an invalid row";
  }
}

/** Field by field, bit for bit (NaN equals NaN; padding bytes are not compared). */
bool
sameFrames(const Frames& a, const Frames& b)
{
  if (a.size() != b.size())
    return false;
  auto bits = [](float f) {
    std::uint32_t u;
    std::memcpy(&u, &f, sizeof u);
    return u;
  };
  for (std::size_t r = 0; r < a.size(); ++r) {
    const RibbonFrame &x = a[r], &y = b[r];
    for (int i = 0; i < 3; ++i)
      if (bits(x.data_n[i]) != bits(y.data_n[i]) || bits(x.data_u[i]) != bits(y.data_u[i]) ||
          bits(x.data_v[i]) != bits(y.data_v[i]))
        return false;
    if (bits(x.scale) != bits(y.scale) || bits(x.curvature) != bits(y.curvature) ||
        x.left != y.left || x.right != y.right || x.up != y.up || x.down != y.down ||
        x.valid != y.valid || x.oriented != y.oriented)
      return false;
  }
  return true;
}

/** The first seed of Alg. 1 for a given seed value (the start order is public). */
std::uint64_t
seedStartingAt(std::size_t n, const std::function<bool(pcl_ribbons::index_t)>& wanted)
{
  for (std::uint64_t s = 1;; ++s)
    if (wanted(pcl_ribbons::detail::seededPermutation(n, s)[0]))
      return s;
}

} // namespace

TEST(RadixSort, OrdersAsAStableSortByKeyDoes)
{
  // The widths the library sorts with: tiles' Morton keys (63 bits, 11 a pass), the spatial
  // order's (30, 10) and the grid's cells (here 48, 11); many equal keys, and keys whose high
  // digits are all alike (those passes are skipped).
  std::mt19937_64 rng(5);
  const std::pair<int, int> widths[] = { { 63, 11 }, { 30, 10 }, { 48, 11 }, { 12, 11 } };
  for (const auto& [bits, digit] : widths)
    for (const std::size_t n : { std::size_t{ 0 }, std::size_t{ 1 }, std::size_t{ 5000 } }) {
      std::vector<std::uint64_t> key(n);
      std::vector<std::uint32_t> value(n);
      for (std::size_t i = 0; i < n; ++i) {
        // A quarter of the keys from 64 values (runs of equals), the rest anywhere below 2^bits.
        const std::uint64_t k = rng() & ((std::uint64_t{ 1 } << bits) - 1);
        key[i] = i % 4 == 0 ? (k & 63) : k;
        value[i] = static_cast<std::uint32_t>(i);
      }
      std::vector<std::uint32_t> want(value);
      std::stable_sort(want.begin(), want.end(), [&](std::uint32_t a, std::uint32_t b) {
        return key[a] < key[b];
      });
      std::vector<std::uint64_t> sorted_key(key);
      pcl_ribbons::detail::stableRadixSort(sorted_key, value, bits, digit, 2);
      EXPECT_EQ(value, want) << bits << " bits, " << n << " keys";
      for (std::size_t i = 0; i < n; ++i)
        ASSERT_EQ(sorted_key[i], key[want[i]]);
    }
}

TEST(RibbonEstimation, AnisotropicGridLinksRowsAndColumns)
{
  const int nx = 30, ny = 24;
  const auto cloud = test_clouds::grid(nx, ny, 1.f, 1.7f);
  auto interior = [&](int i, int j) { return i >= 3 && i < nx - 3 && j >= 3 && j < ny - 3; };
  // Start Alg. 1 inside the grid: a boundary point's PCA frame is not axis aligned, and on a
  // plane alignment carries the first seed's frame everywhere.
  const auto seed =
    seedStartingAt(cloud->size(), [&](pcl_ribbons::index_t r) { return interior(r % nx, r / nx); });
  for (const auto rule :
       { pcl_ribbons::LinkRule::paper_projection, pcl_ribbons::LinkRule::nearest_in_cone }) {
    const Frames frames = estimateXYZ(cloud, [&](auto& est) {
      editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.seed = seed; });
      editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.rule = rule; });
    });
    ASSERT_EQ(frames.size(), cloud->size());
    expectWellFormed(frames);
    const Eigen::Vector3f u0 = frames[0].getUVector3fMap();
    const Eigen::Vector3f v0 = frames[0].getVVector3fMap();
    // The larger spacing (1.7, along y) has the larger variance: alpha1 runs along y.
    EXPECT_NEAR(std::abs(u0.y()), 1.f, 1e-5f);
    EXPECT_NEAR(std::abs(v0.x()), 1.f, 1e-5f);
    const int sy = u0.y() > 0 ? 1 : -1, sx = v0.x() > 0 ? 1 : -1;
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const RibbonFrame& f = frames[j * nx + i];
        ASSERT_TRUE(f.valid);
        EXPECT_LT((f.getUVector3fMap() - u0).norm(), 1e-5f) << "frame at " << i << "," << j;
        EXPECT_LT((f.getVVector3fMap() - v0).norm(), 1e-5f) << "frame at " << i << "," << j;
        if (!interior(i, j))
          continue;
        EXPECT_EQ(f.right, (j + sy) * nx + i) << "at " << i << "," << j;
        EXPECT_EQ(f.left, (j - sy) * nx + i) << "at " << i << "," << j;
        EXPECT_EQ(f.up, j * nx + i + sx) << "at " << i << "," << j;
        EXPECT_EQ(f.down, j * nx + i - sx) << "at " << i << "," << j;
      }
  }
}

TEST(RibbonEstimation, SphereNormalsAndTangentFrames)
{
  const auto cloud = test_clouds::sphere(20000, 2.f);
  const Frames frames = estimateXYZ(cloud);
  expectWellFormed(frames);
  double sum = 0.0, tangency = 0.0;
  int within = 0;
  for (std::size_t r = 0; r < cloud->size(); ++r) {
    ASSERT_TRUE(frames[r].valid);
    const Eigen::Vector3f truth = (*cloud)[r].getVector3fMap().normalized();
    const double e = lineAngle(frames[r].getNormalVector3fMap(), truth);
    sum += e;
    within += e < 5.0;
    tangency += std::abs(frames[r].getUVector3fMap().dot(truth)) +
                std::abs(frames[r].getVVector3fMap().dot(truth));
  }
  EXPECT_LT(tangency / (2 * cloud->size()), 0.03);
  EXPECT_LT(sum / cloud->size(), 1.5);
  EXPECT_GT(within, 0.99 * cloud->size());
}

TEST(RibbonEstimation, ViewPointOrientsTheNormals)
{
  auto cloud = test_clouds::sphere(5000, 2.f);
  const Frames unoriented = estimateXYZ(cloud);
  const Frames inward = estimateXYZ(cloud, [](auto& e) { e.setViewPoint(0.f, 0.f, 0.f); });
  cloud->sensor_origin_ = Eigen::Vector4f(0.f, 0.f, 10.f, 0.f);
  const Frames towards_sensor = estimateXYZ(cloud, [](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) {
      p.orientation = pcl_ribbons::Orientation::sensor_origin;
    });
  });
  const Eigen::Vector3f sensor(0.f, 0.f, 10.f);
  int flipped = 0;
  for (std::size_t r = 0; r < cloud->size(); ++r) {
    ASSERT_TRUE(inward[r].valid);
    EXPECT_EQ(unoriented[r].oriented, 0);
    EXPECT_EQ(inward[r].oriented, 1);
    EXPECT_EQ(towards_sensor[r].oriented, 1);
    const Eigen::Vector3f p = (*cloud)[r].getVector3fMap();
    const Eigen::Vector3f n = inward[r].getNormalVector3fMap();
    EXPECT_GE(n.dot(-p), 0.f) << r;
    EXPECT_GE(towards_sensor[r].getNormalVector3fMap().dot(sensor - p), 0.f) << r;
    // Still a right-handed frame with u kept, and Up on v's positive side.
    EXPECT_NEAR(inward[r].getUVector3fMap().cross(inward[r].getVVector3fMap()).dot(n), 1.f, 1e-4f);
    EXPECT_EQ(inward[r].getUVector3fMap(), unoriented[r].getUVector3fMap());
    const auto up = inward[r].up;
    if (up != static_cast<pcl_ribbons::index_t>(r)) {
      EXPECT_GE(((*cloud)[up].getVector3fMap() - p).dot(inward[r].getVVector3fMap()), 0.f) << r;
    }
    flipped += n.dot(unoriented[r].getNormalVector3fMap()) < 0.f;
  }
  // Unoriented frames carry one orientation along each breadth-first tree, so some were flipped.
  EXPECT_GT(flipped, 0);
}

TEST(RibbonEstimation, CylinderNormalsAreRadial)
{
  const auto cloud = test_clouds::cylinder(20000, 1.f, 6.f);
  const Frames frames = estimateXYZ(cloud);
  expectWellFormed(frames);
  double sum = 0.0;
  int within = 0, counted = 0;
  for (std::size_t r = 0; r < cloud->size(); ++r) {
    const Eigen::Vector3f p = (*cloud)[r].getVector3fMap();
    if (p.z() < 0.3f || p.z() > 5.7f)
      continue; // the open ends have one-sided neighbourhoods
    const double e = lineAngle(frames[r].getNormalVector3fMap(), Eigen::Vector3f(p.x(), p.y(), 0));
    sum += e;
    within += e < 5.0;
    ++counted;
  }
  EXPECT_LT(sum / counted, 1.5);
  EXPECT_GT(within, 0.99 * counted);
}

namespace {

/** Mean angle in degrees between u at p and u at Right(p) over points that have a Right. */
double
meanRightTurnOfU(const Frames& frames)
{
  double sum = 0.0;
  int n = 0;
  for (std::size_t r = 0; r < frames.size(); ++r) {
    const RibbonFrame& f = frames[r];
    if (!f.valid || f.right == static_cast<int>(r))
      continue;
    const double c = f.getUVector3fMap().dot(frames[f.right].getUVector3fMap());
    sum += degrees(std::acos(std::max(-1.0, std::min(1.0, c))));
    ++n;
  }
  return sum / n;
}

} // namespace

TEST(RibbonEstimation, AlignmentMakesNeighbouringFramesAgree)
{
  // Measured 9.2 aligned against 22.7 raw: the default wide PCA (32 neighbours) already makes
  // raw axes smoother than the paper's 12 do, and alignment still more than halves the turn.
  const auto bunny = test_clouds::bunnyMesh();
  const double aligned = meanRightTurnOfU(estimateXYZ(bunny.cloud));
  const double raw = meanRightTurnOfU(estimateXYZ(bunny.cloud, [](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) { p.links.align = false; });
  }));
  EXPECT_LT(aligned, 15.0);
  EXPECT_GT(raw, 2.0 * aligned);
}

TEST(RibbonEstimation, AlignmentMakesNeighbouringFramesAgreeOverThePapersNeighbourhood)
{
  // The paper's single k = 12 (no wide PCA): 29.0 raw against 8.4 aligned.
  const auto bunny = test_clouds::bunnyMesh();
  const double aligned_narrow = meanRightTurnOfU(estimateXYZ(bunny.cloud, [](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) { p.wide_k = 0; });
  }));
  const double raw_narrow = meanRightTurnOfU(estimateXYZ(bunny.cloud, [](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) { p.links.align = false; });
    editParams(e, [&](pcl_ribbons::EstimationParams& p) { p.wide_k = 0; });
  }));
  EXPECT_GT(raw_narrow, 3.0 * aligned_narrow);
}

namespace {

/** Of the points with a Right (an Up), the fraction whose Right names them as its Left (Down). */
std::pair<double, double>
mutualFractions(const Frames& f)
{
  std::size_t with_right = 0, with_up = 0, right = 0, up = 0;
  for (std::size_t p = 0; p < f.size(); ++p) {
    const auto self = static_cast<pcl_ribbons::index_t>(p);
    if (f[p].valid && f[p].right != self) {
      ++with_right;
      right += f[f[p].right].left == self;
    }
    if (f[p].valid && f[p].up != self) {
      ++with_up;
      up += f[f[p].up].down == self;
    }
  }
  return { double(right) / double(with_right), double(up) / double(with_up) };
}

} // namespace

TEST(RibbonEstimation, MutualLinksAreMutual)
{
  // A jittered grid: one-sided links leave about one point in nine with a Right whose Left is
  // another point; mutual links about one in a hundred.
  auto grid = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> jitter(-0.25f, 0.25f);
  for (int j = 0; j < 60; ++j)
    for (int i = 0; i < 60; ++i)
      grid->push_back(pcl::PointXYZ(i + jitter(rng), j + jitter(rng), 0.f));
  const auto [right_mutual, up_mutual] = mutualFractions(estimateXYZ(grid));
  const auto [right_one_sided, up_one_sided] = mutualFractions(estimateXYZ(grid, [](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) { p.links.mutual_links = false; });
  }));
  EXPECT_GT(right_mutual, 0.97);
  EXPECT_GT(up_mutual, 0.97);
  EXPECT_LT(right_one_sided, 0.93);
  EXPECT_LT(up_one_sided, 0.93);
}

TEST(RibbonEstimation, MutualLinksWithLongRadiusRows)
{
  // A radius search of 9 on a grid of spacing 1 gives rows of about 250 to 255 neighbours and more:
  // past 255 the matching lists a point's candidates in full instead of keeping the best six of
  // each side. The links must be as mutual as with short rows.
  auto grid = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> jitter(-0.25f, 0.25f);
  for (int j = 0; j < 50; ++j)
    for (int i = 0; i < 50; ++i)
      grid->push_back(pcl::PointXYZ(i + jitter(rng), j + jitter(rng), 0.f));
  const Frames frames = estimateXYZ(grid, [](auto& e) { e.setRadiusSearch(9.5); });
  expectWellFormed(frames);
  const auto [right_mutual, up_mutual] = mutualFractions(frames);
  EXPECT_GT(right_mutual, 0.9);
  EXPECT_GT(up_mutual, 0.9);
}

TEST(RibbonEstimation, BunnyNormalsMatchItsFaces)
{
  const auto bunny = test_clouds::bunnyMesh();
  const auto truth = test_clouds::vertexNormals(bunny);
  const Frames frames = estimateXYZ(bunny.cloud);
  expectWellFormed(frames);
  double sum = 0.0;
  int n = 0;
  for (std::size_t r = 0; r < frames.size(); ++r) {
    if (!frames[r].valid || truth[r].norm() == 0.f)
      continue;
    sum += lineAngle(frames[r].getNormalVector3fMap(), truth[r]);
    ++n;
  }
  const double mean = sum / n;
  // 2.21 degrees measured with the defaults (the PCA over 32 neighbours), 1.79 with the paper's
  // single k = 12: the wide neighbourhood, chosen for noisy and random sampling, smooths the clean
  // mesh's normals a little. 1,100 vertices have no face or no frame.
  EXPECT_GT(n, 34500);
  EXPECT_LT(mean, 2.3);
  const Frames narrow = estimateXYZ(bunny.cloud, [](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) { p.wide_k = 0; });
  });
  double narrow_sum = 0.0;
  for (std::size_t r = 0; r < narrow.size(); ++r)
    if (narrow[r].valid && truth[r].norm() != 0.f)
      narrow_sum += lineAngle(narrow[r].getNormalVector3fMap(), truth[r]);
  EXPECT_LT(narrow_sum / n, 2.0);
}

using normal_errors::NormalErrors;
using normal_errors::normalsOf;

TEST(RibbonEstimation, ALineScanGetsTheSurfacesNormals)
{
  // Scan lines six times farther apart than the points along them (a line scanner, a LiDAR's
  // rings). The pruned neighbourhood (within its mean distance) is then one line, and its PCA's
  // second axis the range noise: mean error 46.7 degrees, 66% of the rows over 30, before the
  // pruned set was checked against the whole row. Measured after: 4.3 degrees, 0.9%.
  const auto scan = quality_clouds::lineScan(test_clouds::dataPath("bun_zipper.ply"));
  const Frames frames = estimateXYZ(scan);
  expectWellFormed(frames);
  const NormalErrors e = normal_errors::againstTheBunnysFaces(*scan, normalsOf(frames));
  EXPECT_GT(e.counted, 0.95 * static_cast<double>(scan->size())); // some vertices have no face
  EXPECT_LT(e.mean, 6.0);
  EXPECT_LT(e.over_30, 0.02);
}

namespace {

/**
 * The normals of a scan against bun_zipper's faces: within `bound` degrees (mean, unoriented) and
 * at most `vs_pcl` times PCL's plain PCA over the same 32 neighbours.
 */
void
expectNormalsNoWorseThanPcls(const quality_clouds::Cloud::Ptr& cloud, double bound, double vs_pcl)
{
  const Frames frames = estimateXYZ(cloud);
  expectWellFormed(frames);
  const NormalErrors ours = normal_errors::againstTheBunnysFaces(*cloud, normalsOf(frames));
  const NormalErrors pcl =
    normal_errors::againstTheBunnysFaces(*cloud, normal_errors::pclNormals(cloud, 32, 2));
  EXPECT_GT(ours.counted, 0.95 * static_cast<double>(cloud->size()));
  EXPECT_LT(ours.mean, bound);
  EXPECT_LT(ours.mean, vs_pcl * pcl.mean) << "PCL's " << pcl.mean;
}

} // namespace

// Single-view scans of bun_zipper with range noise. The PCA's pruning (within the mean distance)
// halves its points, so under noise its normal was nearly twice as far from the faces as PCL's
// plain PCA over the same 32 neighbours until rough pruned sets whose lambda0 the whole row keeps
// took the whole row's normal.

TEST(RibbonEstimation, RangeNoiseOfASpacingCostsTheNormalsNoMoreThanPCLsOverTheSameNeighbours)
{
  // Noise of a whole spacing: 12.5 degrees against PCL's 6.9 before; measured after: 7.4.
  expectNormalsNoWorseThanPcls(
    quality_clouds::noisySingleViewScan(test_clouds::dataPath("bun_zipper.ply")), 8.5, 1.15);
}

TEST(RibbonEstimation, LightRangeNoiseCostsTheNormalsNoMoreThanPCLsOverTheSameNeighbours)
{
  // Noise of a third of the spacing: 4.9 degrees against PCL's 4.05 before; measured after: 4.3.
  expectNormalsNoWorseThanPcls(
    quality_clouds::singleViewScan(test_clouds::dataPath("bun_zipper.ply")), 4.6, 1.1);
}

namespace {

/** A cloud's frames with the depth steps mended or not, and what the estimation reports. */
struct Mended
{
  Frames frames;
  double share;      ///< of the neighbourhoods found terraced
  std::size_t moved; ///< points moved onto their neighbourhood's plane
};

Mended
estimateDepthSteps(const quality_clouds::Cloud::ConstPtr& c, bool mend, int threads)
{
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(c);
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.mend_depth_steps = mend; });
  est.setNumberOfThreads(threads);
  Mended m;
  est.compute(m.frames);
  m.share = est.getReport().depth_step_share;
  m.moved = est.getReport().depth_steps_mended;
  return m;
}

/**
 * A light-noise scan of the bunny whose depths are rounded to steps of three pixel spacings (a
 * Kinect-class sensor at range): every neighbourhood lies on terraces.
 */
quality_clouds::Cloud::Ptr
terracedScan()
{
  return quality_clouds::quantisedSingleViewScan(test_clouds::dataPath("bun_zipper.ply"));
}

/** The rotation the terraced scan is turned by, with or without its sensor. */
const Eigen::Quaternionf turn(Eigen::AngleAxisf(0.7f,
                                                Eigen::Vector3f(1.f, 2.f, 0.5f).normalized()));

/** The terraced scan turned by `turn`, its depths no longer along z. */
quality_clouds::Cloud::Ptr
turnedTerracedScan(const quality_clouds::Cloud& cloud)
{
  auto turned = pcl::make_shared<quality_clouds::Cloud>();
  for (const auto& p : cloud) {
    const Eigen::Vector3f q = turn * p.getVector3fMap();
    turned->push_back(pcl::PointXYZ(q.x(), q.y(), q.z()));
  }
  return turned;
}

} // namespace

TEST(RibbonEstimation, DepthStepsAreMendedSoTheNormalsLeaveTheTerraces)
{
  // The pruned PCA on one terrace gave normals facing the sensor (22.5 degrees from the faces
  // against PCL k = 32's 10.4; the hatching nearly blank where the bunny faces the camera).
  // Mended (each terraced point moved along the axis onto its neighbourhood's plane within its
  // step), 7.0 degrees.
  const auto cloud = terracedScan();
  const Mended mended = estimateDepthSteps(cloud, true, 2);
  const Mended kept = estimateDepthSteps(cloud, false, 2);
  expectWellFormed(mended.frames);
  const double ours = normal_errors::againstTheBunnysFaces(*cloud, normalsOf(mended.frames)).mean;
  const double as_is = normal_errors::againstTheBunnysFaces(*cloud, normalsOf(kept.frames)).mean;
  const double pcl =
    normal_errors::againstTheBunnysFaces(*cloud, normal_errors::pclNormals(cloud, 32, 2)).mean;
  EXPECT_GT(mended.share, 0.5);
  EXPECT_GT(mended.moved, cloud->size() / 2);
  EXPECT_EQ(kept.share, mended.share); // said either way
  EXPECT_EQ(kept.moved, 0u);
  EXPECT_LT(ours, 8.5);
  EXPECT_LT(ours, 0.85 * pcl) << "PCL k = 32: " << pcl;
  EXPECT_GT(as_is, 15.0); // what the mending takes away
}

TEST(RibbonEstimation, DepthStepsAreMendedAlikeOnAnyThreadCount)
{
  const auto cloud = terracedScan();
  EXPECT_TRUE(sameFrames(estimateDepthSteps(cloud, true, 2).frames,
                         estimateDepthSteps(cloud, true, 1).frames));
}

TEST(RibbonEstimation, AScanTurnedWithItsSensorIsMendedAlike)
{
  // The sensor's axis is the cloud's sensor_orientation_'s +z.
  const auto cloud = terracedScan();
  const Mended mended = estimateDepthSteps(cloud, true, 2);
  auto turned = turnedTerracedScan(*cloud);
  turned->sensor_orientation_ = turn;
  const Mended t = estimateDepthSteps(turned, true, 2);
  EXPECT_GT(t.moved, mended.moved * 9 / 10);
  std::vector<Eigen::Vector3f> turned_back = normalsOf(t.frames);
  for (auto& n : turned_back)
    n = turn.conjugate() * n;
  EXPECT_LT(normal_errors::againstTheBunnysFaces(*cloud, turned_back).mean, 8.5);
}

TEST(RibbonEstimation, AScanTurnedWithoutItsSensorIsNotTerraced)
{
  // Its depths no longer along the sensor's axis (z, the cloud's sensor_orientation_'s +z).
  auto turned = turnedTerracedScan(*terracedScan());
  turned->sensor_orientation_ = Eigen::Quaternionf::Identity();
  const Mended t = estimateDepthSteps(turned, true, 2);
  EXPECT_LT(t.share, 0.05);
  EXPECT_EQ(t.moved, 0u);
}

TEST(RibbonEstimation, AUvSphereIsTerracedButNotRoundedSoItIsLeftAsItIs)
{
  // A UV sphere's vertices (30 rings of one z each, as a lathed CAD model exports them): its
  // neighbourhoods are levels a step apart as well, but its points lie on the surface, not
  // rounded off it (DepthTerrace::roughness): left as they are (mended, its normals went from
  // 0.3 to 1.4 degrees off the sphere's).
  auto sphere = pcl::make_shared<quality_clouds::Cloud>();
  for (int i = 1; i < 30; ++i)
    for (int j = 0; j < 60; ++j) {
      const double theta = M_PI * i / 30, phi = 2.0 * M_PI * j / 60;
      sphere->push_back(pcl::PointXYZ(static_cast<float>(std::sin(theta) * std::cos(phi)),
                                      static_cast<float>(std::sin(theta) * std::sin(phi)),
                                      static_cast<float>(std::cos(theta))));
    }
  const Mended s = estimateDepthSteps(sphere, true, 2);
  EXPECT_GT(s.share, 0.3); // terraced, ...
  EXPECT_EQ(s.moved, 0u);  // ... but not rounded
  EXPECT_TRUE(sameFrames(s.frames, estimateDepthSteps(sphere, false, 2).frames));
}

TEST(RibbonEstimation, AScanWithoutDepthStepsIsLeftAsItIs)
{
  // Depths not quantised: nothing terraced, nothing moved, the same frames.
  const auto clean = quality_clouds::singleViewScan(test_clouds::dataPath("bun_zipper.ply"));
  const Mended c = estimateDepthSteps(clean, true, 2);
  EXPECT_LT(c.share, 0.01);
  EXPECT_EQ(c.moved, 0u);
  EXPECT_TRUE(sameFrames(c.frames, estimateDepthSteps(clean, false, 2).frames));
}

namespace {

/** The share of a cloud's neighbourhoods that hold two layers, and how far apart they are. */
double
twoLayerShare(const quality_clouds::Cloud::ConstPtr& cloud, double* separation = nullptr)
{
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  est.compute(frames);
  if (separation)
    *separation = est.getReport().two_layer_separation;
  return est.getReport().two_layer_share;
}

} // namespace

// Four light-noise scans of the bunny from around it, merged: registered, then each but the first
// moved by 3 spacings (a registration left off). Measured: 11.5% of the neighbourhoods of the
// misregistered ones hold two layers (1 spacing off: 5%), none of the registered ones, under 0.2%
// on the clean and the real clouds (car6, sparse LiDAR of two cars: 0.8%).

TEST(RibbonEstimation, TwoLayersOfMisregisteredScansAreFound)
{
  double apart = 0.0;
  const double off = twoLayerShare(
    quality_clouds::misregisteredViews(test_clouds::dataPath("bun_zipper.ply"), 4, 3.f), &apart);
  EXPECT_GT(off, 0.06);
  // 3 spacings in a random direction: about 0.9 H_p along the normals (H_p here: the mean
  // distance to 12 nearest of two scans' points).
  EXPECT_GT(apart, 0.5);
  EXPECT_LT(apart, 3.0);
  EXPECT_GT(off, pcl_ribbons::detail::two_layer_warning_share);
}

TEST(RibbonEstimation, RegisteredScansHoldNoTwoLayers)
{
  EXPECT_LT(twoLayerShare(
              quality_clouds::misregisteredViews(test_clouds::dataPath("bun_zipper.ply"), 4, 0.f)),
            0.005);
}

TEST(RibbonEstimation, TheBunnysVerticesHoldNoTwoLayers)
{
  EXPECT_LT(twoLayerShare(test_clouds::bunnyMesh().cloud), 0.005);
}

TEST(RibbonEstimation, ANoisyScanHoldsNoTwoLayers)
{
  EXPECT_LT(
    twoLayerShare(quality_clouds::noisySingleViewScan(test_clouds::dataPath("bun_zipper.ply"))),
    0.005);
}

namespace {

/** 30k points on bun_zipper's faces and 1% strays in their box, after them. */
constexpr std::size_t stray_surface = 30000;

quality_clouds::Cloud::Ptr
strayCloud()
{
  return quality_clouds::withStrays(
    *quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), stray_surface),
    0.01);
}

} // namespace

TEST(RibbonEstimation, StraysHaveNoFrameAtAnyThreadCount)
{
  // The same rows are strays at 1 and 3 threads, none of them a surface point.
  const std::size_t surface = stray_surface;
  const auto cloud = strayCloud();
  std::vector<std::uint8_t> valid[2];
  std::size_t strays[2] = { 0, 0 };
  for (int t = 0; t < 2; ++t) {
    RibbonEstimation<pcl::PointXYZ> est;
    est.setInputCloud(cloud);
    est.setNumberOfThreads(t == 0 ? 1 : 3);
    Frames frames;
    est.compute(frames);
    expectWellFormed(frames);
    strays[t] = est.getReport().strays;
    for (const auto& f : frames)
      valid[t].push_back(f.valid);
  }
  EXPECT_EQ(valid[0], valid[1]);
  EXPECT_EQ(strays[0], strays[1]);
  const std::size_t framed_strays = static_cast<std::size_t>(
    std::count(valid[0].begin() + surface, valid[0].end(), std::uint8_t{ 1 }));
  EXPECT_EQ(std::count(valid[0].begin(), valid[0].begin() + surface, std::uint8_t{ 0 }), 0);
  EXPECT_EQ(strays[0], cloud->size() - surface - framed_strays);
  EXPECT_GE(strays[0], (cloud->size() - surface) * 3 / 4);
}

TEST(RibbonEstimation, StraysAreFramedWhenKept)
{
  // Without stray rejection (EstimationParams::reject_strays) every point has a frame.
  const Frames kept = estimateXYZ(strayCloud(), [](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) { p.reject_strays = false; });
  });
  for (const auto& f : kept)
    EXPECT_TRUE(f.valid);
}

namespace {

/** The share of a cloud's frames whose neighbourhood lies along one line, with wide_k nearest. */
double
linearShare(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, int wide_k)
{
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.wide_k = wide_k; });
  Frames frames;
  est.compute(frames);
  std::size_t valid = 0;
  for (const auto& f : frames)
    valid += f.valid;
  return static_cast<double>(est.getReport().linear) / static_cast<double>(valid);
}

/** Scan lines 16 spacings apart: beyond the 32 nearest (16 each side along the line). */
pcl::PointCloud<pcl::PointXYZ>::Ptr
scanLinesFarApart()
{
  return quality_clouds::singleViewScan(test_clouds::dataPath("bun_zipper.ply"), 520, 1e-4f, 7, 16);
}

} // namespace

TEST(RibbonEstimation, NeighbourhoodsOfScanLinesFarApartAreCountedAsAlongOneLine)
{
  // Most neighbourhoods of the 32 nearest stay on one line, and are counted.
  EXPECT_GT(linearShare(scanLinesFarApart(), 32), pcl_ribbons::linear_warning_share);
}

TEST(RibbonEstimation, SixtyFourNearestReachTheNextScanLines)
{
  EXPECT_LT(linearShare(scanLinesFarApart(), 64), 0.1);
}

TEST(RibbonEstimation, ALineScanHasFewNeighbourhoodsAlongOneLine)
{
  // The lines 6 apart of lineScan.
  EXPECT_LT(linearShare(quality_clouds::lineScan(test_clouds::dataPath("bun_zipper.ply")), 32),
            0.1);
}

TEST(RibbonEstimation, TheBunnysVerticesHaveNextToNoNeighbourhoodAlongOneLine)
{
  EXPECT_LT(linearShare(test_clouds::bunnyMesh().cloud, 32), 0.001);
}

TEST(RibbonEstimation, NanRowsOfAnOrganizedCloud)
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZRGBA>>();
  ASSERT_EQ(
    pcl::io::loadPCDFile(test_clouds::dataPath("table_scene_mug_stereo_textured.pcd"), *cloud), 0);
  ASSERT_FALSE(cloud->is_dense);
  const Frames frames = estimate<pcl::PointXYZRGBA>(cloud);
  ASSERT_EQ(frames.size(), cloud->size());
  EXPECT_EQ(frames.width, cloud->width);
  EXPECT_EQ(frames.height, cloud->height);
  EXPECT_FALSE(frames.is_dense);
  expectWellFormed(frames);
  std::size_t valid = 0;
  for (std::size_t r = 0; r < cloud->size(); ++r) {
    if (!pcl::isXYZFinite((*cloud)[r])) {
      EXPECT_FALSE(frames[r].valid) << "row " << r;
    }
    valid += frames[r].valid;
  }
  EXPECT_GT(valid, 200000u);
}

TEST(RibbonEstimation, IndicesSelectTheRowsAndTheCandidates)
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZRGBA>>();
  ASSERT_EQ(
    pcl::io::loadPCDFile(test_clouds::dataPath("table_scene_mug_stereo_textured.pcd"), *cloud), 0);
  // Every third point of the middle rows, NaN ones among them.
  auto indices = pcl::make_shared<pcl::Indices>();
  for (int r = 200 * 640; r < 280 * 640; r += 3)
    indices->push_back(r);
  const Frames frames = estimate<pcl::PointXYZRGBA>(cloud, [&](auto& e) { e.setIndices(indices); });
  ASSERT_EQ(frames.size(), indices->size());
  EXPECT_EQ(frames.height, 1u);
  expectWellFormed(frames);

  pcl::PointCloud<pcl::PointXYZRGBA>::Ptr sub(new pcl::PointCloud<pcl::PointXYZRGBA>);
  pcl::copyPointCloud(*cloud, *indices, *sub);
  const Frames same = estimate<pcl::PointXYZRGBA>(sub);
  ASSERT_EQ(same.size(), frames.size());
  for (std::size_t r = 0; r < frames.size(); ++r) {
    ASSERT_EQ(frames[r].valid, same[r].valid);
    ASSERT_EQ(frames[r].left, same[r].left);
    ASSERT_EQ(frames[r].up, same[r].up);
    if (frames[r].valid) {
      ASSERT_EQ(frames[r].getNormalVector3fMap(), same[r].getNormalVector3fMap());
    }
  }
}

TEST(RibbonEstimation, UserSearchMethodGivesTheSameFrames)
{
  const auto cloud = test_clouds::sphere(3000, 1.f, 7);
  const Frames ours = estimateXYZ(cloud);
  const Frames theirs = estimateXYZ(cloud, [](auto& e) {
    e.setSearchMethod(pcl::make_shared<pcl::search::KdTree<pcl::PointXYZ>>());
  });
  ASSERT_EQ(ours.size(), theirs.size());
  for (std::size_t r = 0; r < ours.size(); ++r) {
    EXPECT_EQ(ours[r].left, theirs[r].left);
    EXPECT_EQ(ours[r].up, theirs[r].up);
    EXPECT_NEAR(ours[r].scale, theirs[r].scale, 1e-6f);
  }
}

TEST(RibbonEstimation, EmptyCloudGivesEmptyOutput)
{
  const auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  Frames out;
  out.resize(3);
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  est.compute(out);
  EXPECT_TRUE(out.empty());
}

TEST(RibbonEstimation, FewerPointsThanKUseAllTheOthers)
{
  // Six points of a plane, k = 12: each point gets the five others.
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (const auto& p : { Eigen::Vector3f(0, 0, 0),
                         Eigen::Vector3f(1, 0, 0),
                         Eigen::Vector3f(0, 1, 0),
                         Eigen::Vector3f(1, 1, 0),
                         Eigen::Vector3f(2, 0.5f, 0),
                         Eigen::Vector3f(0.5f, 2, 0) })
    cloud->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  pcl_ribbons::detail::PointRows rows;
  for (const auto& p : *cloud) {
    rows.xyz.push_back(p.getVector3fMap());
    rows.finite.push_back(1);
  }
  const auto table = pcl_ribbons::detail::searchNeighbours(rows, { 12, 0.0 }, 1);
  for (std::size_t r = 0; r < rows.size(); ++r)
    EXPECT_EQ(table.count(r), 5u);
  const Frames out = estimateXYZ(cloud);
  ASSERT_EQ(out.size(), 6u);
  expectWellFormed(out);
  for (const auto& f : out) {
    ASSERT_TRUE(f.valid);
    EXPECT_NEAR(std::abs(f.normal_z), 1.f, 1e-5f);
  }
}

namespace {

/** Rows in spatial order, as RibbonEstimation runs the search. */
pcl_ribbons::detail::PointRows
spatialRows(const std::vector<Eigen::Vector3f>& points)
{
  pcl_ribbons::detail::PointRows all;
  for (const auto& p : points) {
    all.xyz.push_back(p);
    all.finite.push_back(1);
  }
  pcl_ribbons::detail::PointRows rows;
  for (const auto r : pcl_ribbons::detail::spatialOrder(all)) {
    rows.xyz.push_back(all.xyz[r]);
    rows.finite.push_back(1);
  }
  return rows;
}

} // namespace

TEST(RibbonEstimation, TheNeighbourSearchIsExactAndIndependentOfThreads)
{
  // The k-NN pass is warm-started from the previous row within chunks of 4096 rows: against a
  // brute force on 20,000 random points in spatial order (five chunks), the same distances.
  const auto cloud = test_clouds::sphere(20000, 1.f, 3);
  std::vector<Eigen::Vector3f> points;
  for (const auto& p : *cloud)
    points.push_back(p.getVector3fMap());
  const auto rows = spatialRows(points);
  const int k = 32;
  const auto one = pcl_ribbons::detail::searchNeighbours(rows, { k, 0.0 }, 1);
  const auto three = pcl_ribbons::detail::searchNeighbours(rows, { k, 0.0 }, 3);
  EXPECT_EQ(one.indices, three.indices);
  EXPECT_EQ(one.sqr_distances, three.sqr_distances);
  std::vector<float> d2(rows.size());
  for (std::size_t r = 0; r < rows.size(); r += 97) {
    for (std::size_t q = 0; q < rows.size(); ++q)
      d2[q] = (rows.xyz[q] - rows.xyz[r]).squaredNorm();
    d2[r] = std::numeric_limits<float>::infinity(); // not itself
    std::vector<float> sorted(d2);
    std::nth_element(sorted.begin(), sorted.begin() + k, sorted.end());
    std::sort(sorted.begin(), sorted.begin() + k);
    ASSERT_EQ(one.count(r), static_cast<std::size_t>(k));
    for (int j = 0; j < k; ++j) {
      EXPECT_FLOAT_EQ(one.sqr_distances[one.offsets[r] + j], sorted[j]) << r << " " << j;
      EXPECT_FLOAT_EQ(d2[one.indices[one.offsets[r] + j]], sorted[j]);
    }
  }
}

namespace {

/**
 * A cloud that every shortcut of a grid search trips on: an even sphere, a patch a hundred
 * times denser, 400 copies of one point, a flat square, a few far outliers.
 */
std::vector<Eigen::Vector3f>
awkwardCloud()
{
  std::vector<Eigen::Vector3f> points;
  const auto sphere = test_clouds::sphere(15000, 1.f, 5);
  for (const auto& p : *sphere)
    points.push_back(p.getVector3fMap());
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> unit(-1.f, 1.f);
  for (int i = 0; i < 3000; ++i)
    points.emplace_back(1.5f + 0.02f * unit(rng), 0.02f * unit(rng), 0.02f * unit(rng));
  for (int i = 0; i < 400; ++i)
    points.emplace_back(-1.2f, 0.3f, 0.1f);
  for (int i = 0; i < 2000; ++i)
    points.emplace_back(unit(rng), unit(rng) - 3.f, 0.5f);
  for (int i = 0; i < 30; ++i)
    points.emplace_back(100.f * unit(rng), 100.f * unit(rng), 100.f * unit(rng));
  return points;
}

/** A square lattice, exact in floats: equal distances everywhere, to be ordered by index. */
std::vector<Eigen::Vector3f>
latticeCloud()
{
  std::vector<Eigen::Vector3f> points;
  for (int i = 0; i < 80; ++i)
    for (int j = 0; j < 80; ++j)
      points.emplace_back(static_cast<float>(i) / 64.f, static_cast<float>(j) / 64.f, 0.25f);
  return points;
}

} // namespace

namespace {

/** An even sphere of 20,000 points. */
std::vector<Eigen::Vector3f>
evenSphere()
{
  std::vector<Eigen::Vector3f> points;
  const auto sphere = test_clouds::sphere(20000, 1.f, 3);
  for (const auto& p : *sphere)
    points.push_back(p.getVector3fMap());
  return points;
}

/**
 * The grid search on `points` in spatial order: each row answered once or left to the tree
 * (HardRow), and at most one row in a hundred left.
 */
void
expectTheGridAnswersMostRows(const std::vector<Eigen::Vector3f>& points)
{
  struct Count : pcl_ribbons::detail::KnnRowSink
  {
    std::vector<int> written;
    void write(std::uint32_t row, const std::uint32_t*, const float*, std::size_t) override
    {
      ++written[row];
    }
  };
  const auto rows = spatialRows(points);
  std::vector<float> xyz;
  for (const auto& p : rows.xyz)
    xyz.insert(xyz.end(), { p.x(), p.y(), p.z() });
  Count count;
  count.written.assign(rows.size(), 0);
  std::vector<pcl_ribbons::detail::HardRow> hard;
  ASSERT_TRUE(pcl_ribbons::detail::gridNearest(xyz.data(), rows.size(), 33, 2, count, hard));
  for (const auto& h : hard)
    EXPECT_EQ(count.written[h.row], 0);
  std::size_t answered = 0;
  for (const int w : count.written) {
    EXPECT_LE(w, 1);
    answered += static_cast<std::size_t>(w);
  }
  EXPECT_EQ(answered + hard.size(), rows.size());
  EXPECT_LE(hard.size(), rows.size() / 100);
}

} // namespace

TEST(RibbonEstimation, TheGridSearchAnswersNearlyEveryRowOfAnEvenSphere)
{
  expectTheGridAnswersMostRows(evenSphere());
}

TEST(RibbonEstimation, TheGridSearchAnswersMostRowsOfTheAwkwardCloudAndLeavesTheRestToTheTree)
{
  // The dense patch takes a second level of finer cells; a few rows (the far outliers) are left.
  expectTheGridAnswersMostRows(awkwardCloud());
}

TEST(RibbonEstimation, TheGridSearchAnswersMostRowsOfTwoSpheresFarApart)
{
  // A second sphere 30,000 units away: some 400,000 cells of the grid apart (only the cells that
  // hold points are stored).
  std::vector<Eigen::Vector3f> points = evenSphere();
  const std::size_t n = points.size();
  for (std::size_t i = 0; i < n; ++i)
    points.push_back(points[i] + Eigen::Vector3f(30000.f, 0.f, 0.f));
  expectTheGridAnswersMostRows(points);
}

namespace {

/**
 * Both searches are exact with ties to the lower index: the same table to the bit, with one
 * thread and with three, with the grid's AVX2 loops and without, and the brute force's answer on
 * a sample of rows (distances between the points centred on their box, as the search takes them).
 */
void
expectTheGridAndTheTreeAgree(const pcl_ribbons::detail::PointRows& rows)
{
  Eigen::Vector3f lo = rows.xyz[0], hi = rows.xyz[0];
  for (const auto& p : rows.xyz) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Eigen::Vector3f centre = 0.5f * (lo + hi);
  using pcl_ribbons::detail::KnnMethod;
  for (const int k : { 12, 32 }) {
    SCOPED_TRACE(k);
    const auto grid = pcl_ribbons::detail::searchNeighbours(rows, { k, 0.0, KnnMethod::grid }, 1);
    const auto grid3 = pcl_ribbons::detail::searchNeighbours(rows, { k, 0.0, KnnMethod::grid }, 3);
    const auto tree =
      pcl_ribbons::detail::searchNeighbours(rows, { k, 0.0, KnnMethod::kd_tree }, 2);
    EXPECT_EQ(grid.offsets, tree.offsets);
    EXPECT_EQ(grid.indices, tree.indices);
    EXPECT_EQ(grid.sqr_distances, tree.sqr_distances);
    EXPECT_EQ(grid.indices, grid3.indices);
    EXPECT_EQ(grid.sqr_distances, grid3.sqr_distances);
    // The grid's loops for the baseline CPU, where the AVX2 ones ran above (on a CPU with it).
    pcl_ribbons::detail::useBaselineKnnLoops(true);
    const auto baseline =
      pcl_ribbons::detail::searchNeighbours(rows, { k, 0.0, KnnMethod::grid }, 2);
    pcl_ribbons::detail::useBaselineKnnLoops(false);
    EXPECT_EQ(grid.indices, baseline.indices);
    EXPECT_EQ(grid.sqr_distances, baseline.sqr_distances);
    std::vector<std::pair<float, int>> d2(rows.size());
    for (std::size_t r = 0; r < rows.size(); r += 61) {
      for (std::size_t q = 0; q < rows.size(); ++q) {
        const Eigen::Vector3f e = (rows.xyz[r] - centre) - (rows.xyz[q] - centre);
        d2[q] = { e.x() * e.x() + e.y() * e.y() + e.z() * e.z(), static_cast<int>(q) };
      }
      d2[r].first = std::numeric_limits<float>::infinity(); // not itself
      std::partial_sort(d2.begin(), d2.begin() + k, d2.end());
      ASSERT_EQ(grid.count(r), static_cast<std::size_t>(k));
      for (int j = 0; j < k; ++j) {
        EXPECT_EQ(grid.sqr_distances[grid.offsets[r] + j], d2[j].first) << r << " " << j;
        EXPECT_EQ(grid.indices[grid.offsets[r] + j], d2[j].second) << r << " " << j;
      }
    }
  }
}

} // namespace

TEST(RibbonEstimation, TheGridAndTheTreeGiveTheSameNeighboursOnAnAwkwardCloud)
{
  expectTheGridAndTheTreeAgree(spatialRows(awkwardCloud()));
}

TEST(RibbonEstimation, TheGridAndTheTreeGiveTheSameNeighboursOnALatticeWhichTheGridAnswers)
{
  // Equal distances everywhere, ordered by index: the grid answers them itself.
  const auto rows = spatialRows(latticeCloud());
  std::vector<float> xyz;
  for (const auto& p : rows.xyz)
    xyz.insert(xyz.end(), { p.x(), p.y(), p.z() });
  struct Ignore : pcl_ribbons::detail::KnnRowSink
  {
    void write(std::uint32_t, const std::uint32_t*, const float*, std::size_t) override {}
  } ignore;
  std::vector<pcl_ribbons::detail::HardRow> hard;
  ASSERT_TRUE(pcl_ribbons::detail::gridNearest(xyz.data(), rows.size(), 33, 2, ignore, hard));
  EXPECT_LE(hard.size(), rows.size() / 100);
  expectTheGridAndTheTreeAgree(rows);
}

TEST(RibbonEstimation, IdenticalPointsAreInvalid)
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  cloud->resize(40, pcl::PointXYZ(1.f, 2.f, 3.f));
  const Frames out = estimateXYZ(cloud);
  ASSERT_EQ(out.size(), 40u);
  EXPECT_FALSE(out.is_dense);
  expectWellFormed(out);
  for (const auto& f : out)
    EXPECT_FALSE(f.valid);
}

TEST(RibbonEstimation, CollinearPointsAreInvalid)
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (int i = 0; i < 50; ++i)
    cloud->push_back(pcl::PointXYZ(0.1f * i, 0.2f * i, -0.05f * i));
  const Frames out = estimateXYZ(cloud);
  ASSERT_EQ(out.size(), 50u);
  expectWellFormed(out);
  for (const auto& f : out)
    EXPECT_FALSE(f.valid);
}

TEST(RibbonEstimation, OnePointAndTwoPointsAreInvalid)
{
  for (const int n : { 1, 2 }) {
    auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
    for (int i = 0; i < n; ++i)
      cloud->push_back(pcl::PointXYZ(i, 0, 0));
    const Frames out = estimateXYZ(cloud);
    ASSERT_EQ(out.size(), static_cast<std::size_t>(n));
    expectWellFormed(out);
    for (const auto& f : out)
      EXPECT_FALSE(f.valid);
  }
}

TEST(RibbonEstimation, BothOrNeitherOfKAndRadiusIsRefused)
{
  const auto cloud = test_clouds::sphere(100, 1.f);
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  est.setKSearch(0);
  Frames out;
  est.compute(out);
  EXPECT_TRUE(out.empty());
  est.setRadiusSearch(0.5);
  est.compute(out);
  EXPECT_EQ(out.size(), 100u);
}

TEST(RibbonEstimation, RadiusSearchGivesFrames)
{
  const auto cloud = test_clouds::sphere(5000, 1.f);
  const Frames frames = estimateXYZ(cloud, [](auto& e) { e.setRadiusSearch(0.08); });
  expectWellFormed(frames);
  double sum = 0.0;
  for (std::size_t r = 0; r < cloud->size(); ++r)
    sum += lineAngle(frames[r].getNormalVector3fMap(), (*cloud)[r].getVector3fMap());
  EXPECT_LT(sum / cloud->size(), 2.0);
}

TEST(RibbonEstimation, SameSeedSameOutputWithOneAndTwoThreads)
{
  const auto bunny = test_clouds::bunnyMesh();
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(bunny.cloud);
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.seed = 42; });
  Frames one, two;
  est.setNumberOfThreads(1);
  est.compute(one);
  EXPECT_EQ(est.getReport().threads_used, 1);
  est.setNumberOfThreads(2);
  est.compute(two);
  EXPECT_EQ(est.getReport().threads_used, 2);
  EXPECT_TRUE(sameFrames(one, two));
}

TEST(RibbonEstimation, AnotherSeedGivesOtherFrames)
{
  const auto bunny = test_clouds::bunnyMesh();
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(bunny.cloud);
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.seed = 42; });
  Frames one;
  est.setNumberOfThreads(1);
  est.compute(one);
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.seed = 43; });
  est.setNumberOfThreads(2);
  Frames other;
  est.compute(other);
  EXPECT_FALSE(sameFrames(one, other));
}

TEST(RibbonEstimation, AlignmentIsTheSameOnAnyThreadCountOverManyPieces)
{
  // Alg. 1 walks on one thread while another turns the frames behind it, and the mutual
  // matching runs on one thread as the others hand it rows with their candidates: pieces apart
  // (each a new seed, a new walk) and any thread count give the frames and links of one thread,
  // to the bit.
  const auto bunny = test_clouds::bunnyMesh();
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (int copy = 0; copy < 3; ++copy)
    for (const auto& p : *bunny.cloud)
      cloud->push_back(pcl::PointXYZ(p.x + 0.5f * copy, p.y, p.z));
  for (int i = 0; i < 40; ++i) // small clumps far from everything
    cloud->push_back(pcl::PointXYZ(5.f + 0.3f * (i / 8), 0.001f * (i % 8), 0.f));
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  Frames one, two, four;
  est.setNumberOfThreads(1);
  est.compute(one);
  est.setNumberOfThreads(2);
  est.compute(two);
  est.setNumberOfThreads(4);
  est.compute(four);
  EXPECT_TRUE(sameFrames(one, two));
  EXPECT_TRUE(sameFrames(one, four));
}

namespace {

/**
 * The mutual candidates and the one-sided rest have SSE versions, used where the compiler targets
 * SSE2; the portable loops serve elsewhere: whether both give the same frames and links to the
 * bit on `cloud` estimated as `configure` says.
 */
template<typename PointT>
bool
portableAndSseLinksAgree(const typename pcl::PointCloud<PointT>::ConstPtr& cloud,
                         const std::function<void(RibbonEstimation<PointT>&)>& configure = {})
{
  pcl_ribbons::detail::usePortableLinkLoops(true);
  const Frames portable = estimate<PointT>(cloud, configure);
  pcl_ribbons::detail::usePortableLinkLoops(false);
  const Frames fast = estimate<PointT>(cloud, configure);
  expectWellFormed(fast);
  return sameFrames(portable, fast);
}

} // namespace

TEST(RibbonEstimation, TheSseLinkLoopsGiveThePortableLoopsLinksOnAnAwkwardCloudUnderEveryRule)
{
  // Rows invalid (NaN points, duplicates, a line, too few neighbours), under the default rule, the
  // paper's smallest-projection rule and without the lateral weight.
  const auto bunny = test_clouds::bunnyMesh();
  auto awkward = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>(*bunny.cloud);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < awkward->size(); i += 97)
    (*awkward)[i].x = nan;
  for (std::size_t i = 5; i < 2000; i += 50) // duplicates
    awkward->push_back((*awkward)[i]);
  for (int i = 0; i < 30; ++i) // a line, beside the bunny
    awkward->push_back(pcl::PointXYZ(0.3f + 0.001f * i, 0.1f, 0.f));
  for (int i = 0; i < 40; ++i) // small clumps far from everything
    awkward->push_back(pcl::PointXYZ(5.f + 0.3f * (i / 8), 0.001f * (i % 8), 0.f));
  awkward->is_dense = false;
  EXPECT_TRUE(portableAndSseLinksAgree<pcl::PointXYZ>(awkward));
  EXPECT_TRUE(portableAndSseLinksAgree<pcl::PointXYZ>(awkward, [](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) {
      p.links.rule = pcl_ribbons::LinkRule::paper_projection;
    });
  }));
  EXPECT_TRUE(portableAndSseLinksAgree<pcl::PointXYZ>(awkward, [](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) { p.links.lateral_weight = 0.f; });
  }));
}

TEST(RibbonEstimation, TheSseLinkLoopsGiveThePortableLoopsLinksOnLongRadiusRows)
{
  auto grid = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> jitter(-0.25f, 0.25f);
  for (int j = 0; j < 40; ++j)
    for (int i = 0; i < 40; ++i)
      grid->push_back(pcl::PointXYZ(i + jitter(rng), j + jitter(rng), 0.f));
  EXPECT_TRUE(
    portableAndSseLinksAgree<pcl::PointXYZ>(grid, [](auto& e) { e.setRadiusSearch(9.5); }));
}

TEST(RibbonEstimation, TheSseLinkLoopsGiveThePortableLoopsLinksAmidRowsWithTooFewNeighbours)
{
  // A radius search on a sphere leaves rows with too few neighbours invalid amid valid ones.
  EXPECT_TRUE(portableAndSseLinksAgree<pcl::PointXYZ>(test_clouds::sphere(5000, 1.f),
                                                      [](auto& e) { e.setRadiusSearch(0.08); }));
}

TEST(RibbonEstimation, TheSseLinkLoopsGiveThePortableLoopsLinksOnRowsOrientedByGivenNormals)
{
  auto chef = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
  ASSERT_EQ(pcl::io::loadPCDFile(test_clouds::dataPath("chef.pcd"), *chef), 0);
  pcl_ribbons::detail::usePortableLinkLoops(true);
  const Frames portable = estimate<pcl::PointNormal>(chef);
  pcl_ribbons::detail::usePortableLinkLoops(false);
  const Frames fast = estimate<pcl::PointNormal>(chef);
  EXPECT_TRUE(sameFrames(portable, fast));
}

TEST(RibbonEstimation, FarFromTheOriginLikeAtTheOrigin)
{
  auto car = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  ASSERT_EQ(pcl::io::loadPCDFile(test_clouds::dataPath("car6.pcd"), *car), 0);
  auto moved = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>(*car);
  const Eigen::Vector3f shift = (*car)[0].getVector3fMap();
  for (auto& p : *moved)
    p.getVector3fMap() -= shift;
  const Frames far = estimateXYZ(car), near = estimateXYZ(moved);
  ASSERT_EQ(far.size(), near.size());
  int close = 0, valid = 0;
  for (std::size_t r = 0; r < far.size(); ++r) {
    ASSERT_EQ(far[r].valid, near[r].valid);
    if (!far[r].valid)
      continue;
    ++valid;
    EXPECT_NEAR(far[r].scale, near[r].scale, 1e-4f * near[r].scale + 1e-6f);
    close += lineAngle(far[r].getNormalVector3fMap(), near[r].getNormalVector3fMap()) < 0.1;
  }
  // Moving the cloud rounds its float coordinates (about 4e-6 m out here): the normals agree to
  // a tenth of a degree for all but a few nearly degenerate neighbourhoods.
  EXPECT_GE(close, 0.995 * valid);
}

TEST(RibbonEstimation, GivenNormalsBecomeOrientedAlpha3)
{
  auto chef = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
  ASSERT_EQ(pcl::io::loadPCDFile(test_clouds::dataPath("chef.pcd"), *chef), 0);
  const Frames frames = estimate<pcl::PointNormal>(chef);
  expectWellFormed(frames);
  int oriented = 0;
  for (std::size_t r = 0; r < chef->size(); ++r) {
    if (!frames[r].valid)
      continue;
    ASSERT_TRUE(frames[r].oriented);
    ++oriented;
    const Eigen::Vector3f given = (*chef)[r].getNormalVector3fMap().normalized();
    EXPECT_LT((frames[r].getNormalVector3fMap() - given).norm(), 1e-5f);
  }
  EXPECT_GT(oriented, 5000);
}

TEST(RibbonEstimation, NormalsGivenBesideTheCloudAreTheCloudsOwn)
{
  // The same normals through setInputNormals on a PointXYZ cloud.
  auto chef = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
  ASSERT_EQ(pcl::io::loadPCDFile(test_clouds::dataPath("chef.pcd"), *chef), 0);
  const Frames frames = estimate<pcl::PointNormal>(chef);
  auto xyz = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  auto normals = pcl::make_shared<pcl::PointCloud<pcl::Normal>>();
  pcl::copyPointCloud(*chef, *xyz);
  pcl::copyPointCloud(*chef, *normals);
  const Frames viaNormals = estimateXYZ(xyz, [&](auto& e) { e.setInputNormals(normals); });
  for (std::size_t r = 0; r < chef->size(); ++r)
    if (frames[r].valid) {
      ASSERT_EQ(frames[r].getNormalVector3fMap(), viaNormals[r].getNormalVector3fMap());
    }
}

TEST(RibbonEstimation, GivenNormalsAreIgnoredWhenAskedTo)
{
  auto chef = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
  ASSERT_EQ(pcl::io::loadPCDFile(test_clouds::dataPath("chef.pcd"), *chef), 0);
  const Frames ignored = estimate<pcl::PointNormal>(chef, [](auto& e) {
    editParams(e, [&](pcl_ribbons::EstimationParams& p) { p.use_input_normals = false; });
  });
  for (const auto& f : ignored)
    EXPECT_FALSE(f.oriented);
}

namespace {

/** An estimation with given normals: what it says of their signs, and what it did with them. */
struct GivenNormals
{
  bool dropped;         ///< their signs were not used
  double opposite;      ///< the share of neighbouring pairs whose normals oppose
  std::size_t oriented; ///< valid rows oriented
  std::size_t along;    ///< valid rows whose normal is the given direction
  std::size_t valid;    ///< valid rows
};

GivenNormals
estimateWithNormals(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& xyz,
                    const pcl::PointCloud<pcl::Normal>::ConstPtr& normals)
{
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(xyz);
  est.setInputNormals(normals);
  Frames frames;
  est.compute(frames);
  GivenNormals g{
    est.getReport().normal_signs_dropped, est.getReport().normals_opposite_share, 0, 0, 0
  };
  for (std::size_t r = 0; r < frames.size(); ++r) {
    if (!frames[r].valid)
      continue;
    ++g.valid;
    g.oriented += frames[r].oriented;
    const Eigen::Vector3f given = (*normals)[r].getNormalVector3fMap();
    if (given.norm() > 0.f && std::isfinite(given.norm()))
      g.along += std::abs(frames[r].getNormalVector3fMap().dot(given.normalized())) > 0.9999f;
  }
  return g;
}

/** PCL's NormalEstimation (k = 12), each normal turned towards `viewpoint`. */
pcl::PointCloud<pcl::Normal>::Ptr
pclNormalsTowards(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& xyz,
                  const Eigen::Vector3f& viewpoint)
{
  pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne(2);
  ne.setInputCloud(xyz);
  ne.setKSearch(12);
  ne.setViewPoint(viewpoint.x(), viewpoint.y(), viewpoint.z());
  auto n = pcl::make_shared<pcl::PointCloud<pcl::Normal>>();
  ne.compute(*n);
  return n;
}

/** bun_zipper's face normals at its vertices, outwards (zero where a vertex has no face). */
pcl::PointCloud<pcl::Normal>::Ptr
outwardNormals(const test_clouds::BunnyMesh& bunny)
{
  auto outwards = pcl::make_shared<pcl::PointCloud<pcl::Normal>>();
  for (const auto& f : test_clouds::vertexNormals(bunny)) {
    const Eigen::Vector3f u = f.norm() > 0.f ? f.normalized() : Eigen::Vector3f::Zero();
    outwards->push_back(pcl::Normal(u.x(), u.y(), u.z()));
  }
  return outwards;
}

} // namespace

// PCL's NormalEstimation turns each normal towards the viewpoint (the origin by default): on an
// object seen from around they flip along the curve where its surface turns away, and a picture
// trusting their signs shaded whole regions from behind. So do normals with random signs. Their
// directions are kept; no row is oriented; the report says so. Normals oriented outwards
// (bun_zipper's faces'), or turned towards the sensor of a single-view scan, stay.

TEST(RibbonEstimation, PclsNormalsTurnedTowardsTheOriginAreTakenUnoriented)
{
  const auto bunny = test_clouds::bunnyMesh();
  const GivenNormals g =
    estimateWithNormals(bunny.cloud, pclNormalsTowards(bunny.cloud, Eigen::Vector3f::Zero()));
  EXPECT_TRUE(g.dropped);
  EXPECT_GT(g.opposite, 0.01);
  EXPECT_EQ(g.oriented, 0u);
  EXPECT_GT(g.along, g.valid - g.valid / 100); // the directions are the given ones
}

TEST(RibbonEstimation, PclsNormalsAreTakenUnorientedWhereverTheSensorIs)
{
  // PCL's default viewpoint is the origin whatever the sensor.
  const auto bunny = test_clouds::bunnyMesh();
  auto elsewhere = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>(*bunny.cloud);
  elsewhere->sensor_origin_ = Eigen::Vector4f(1.f, 2.f, 3.f, 0.f);
  EXPECT_TRUE(
    estimateWithNormals(elsewhere, pclNormalsTowards(bunny.cloud, Eigen::Vector3f::Zero()))
      .dropped);
}

TEST(RibbonEstimation, NormalsFacingOutwardsStayOriented)
{
  const auto bunny = test_clouds::bunnyMesh();
  const GivenNormals g = estimateWithNormals(bunny.cloud, outwardNormals(bunny));
  EXPECT_FALSE(g.dropped);
  EXPECT_GT(g.oriented, g.valid - g.valid / 25); // 1,100 vertices have no face, so no normal
}

TEST(RibbonEstimation, NormalsWithRandomSignsAreTakenUnoriented)
{
  const auto bunny = test_clouds::bunnyMesh();
  auto random = outwardNormals(bunny);
  std::mt19937 rng(3);
  for (auto& n : *random)
    if (rng() & 1)
      n.getNormalVector3fMap() *= -1.f;
  const GivenNormals g = estimateWithNormals(bunny.cloud, random);
  EXPECT_TRUE(g.dropped);
  EXPECT_EQ(g.oriented, 0u);
}

TEST(RibbonEstimation, NormalsTurnedTowardsASingleViewScansSensorStayOriented)
{
  // A scan from +z with its normals turned towards its sensor: right as they are.
  const auto scan = quality_clouds::singleViewScan(test_clouds::dataPath("bun_zipper.ply"));
  const GivenNormals g =
    estimateWithNormals(scan, pclNormalsTowards(scan, Eigen::Vector3f(0.f, 0.1f, 10.f)));
  EXPECT_FALSE(g.dropped);
  EXPECT_EQ(g.oriented, g.valid);
}

TEST(RibbonEstimation, ASearchSurfaceOtherThanTheInputIsRefused)
{
  const auto cloud = test_clouds::grid(10, 10, 1.f, 1.3f);
  const auto other = test_clouds::grid(12, 12, 1.f, 1.3f);
  RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  est.setSearchSurface(other);
  Frames out;
  est.compute(out);
  EXPECT_TRUE(out.empty());
  EXPECT_FALSE(est.getGraph());
  // The input itself as the surface is what PCL's features do without one: accepted.
  est.setSearchSurface(cloud);
  est.compute(out);
  EXPECT_EQ(out.size(), cloud->size());
  ASSERT_TRUE(est.getGraph());
  EXPECT_EQ(est.getGraph()->rows(), cloud->size());
}

TEST(RibbonEstimation, APointGivenSeveralTimesIsOnePointWithOneFrame)
{
  // Merged scans repeat points. Each repeat made the k nearest mostly copies at distance zero
  // (the bunny given four times drew short, dark ribbons). Now a point's later rows are its first
  // row's node: the same graph, ribbons and frames as the cloud given once, the frames copied to
  // the later rows. Copies in order and shuffled, a pile of 40 copies (a long run of equal keys)
  // among them, and a point whose copy differs in the sign of a zero (the same point).
  const auto once = test_clouds::sphere(3000, 1.f, 11);
  (*once)[7].x = 0.f;
  auto repeated = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>(*once);
  std::mt19937 rng(5);
  std::vector<std::pair<std::size_t, std::size_t>> copies; // (row, first row)
  for (int c = 0; c < 3000; ++c) {
    const std::size_t of = (c < 40) ? 100 : rng() % once->size();
    copies.emplace_back(repeated->size(), of);
    repeated->push_back((*once)[of]);
  }
  copies.emplace_back(repeated->size(), 7);
  repeated->push_back(pcl::PointXYZ(-0.f, (*once)[7].y, (*once)[7].z));
  const pipeline::Estimated a = pipeline::estimate(once), b = pipeline::estimate(repeated);
  ASSERT_EQ(b.graph->size(), a.graph->size());
  EXPECT_EQ(b.graph->row, a.graph->row); // each point at its first row
  EXPECT_EQ(b.graph->xyz, a.graph->xyz);
  EXPECT_EQ(b.graph->normal, a.graph->normal);
  EXPECT_EQ(b.graph->left, a.graph->left);
  EXPECT_EQ(b.graph->up, a.graph->up);
  EXPECT_EQ(b.graph->duplicateRows(), copies.size());
  for (const pcl_ribbons::RibbonDirection d :
       { pcl_ribbons::RibbonDirection::u, pcl_ribbons::RibbonDirection::v }) {
    const auto sa = pipeline::link(*a.graph, d), sb = pipeline::link(*b.graph, d);
    EXPECT_EQ(sb->points, sa->points);
    EXPECT_EQ(sb->offsets, sa->offsets);
  }
  EXPECT_TRUE(b.frames.is_dense);
  // Field by field, bit for bit (NaN included): the struct's padding holds whatever was there.
  const auto sameBits = [](const RibbonFrame& x, const RibbonFrame& y) {
    const auto eq = [](const auto& f, const auto& g) { return std::memcmp(&f, &g, sizeof f) == 0; };
    for (int c = 0; c < 3; ++c)
      if (!eq(x.data_n[c], y.data_n[c]) || !eq(x.data_u[c], y.data_u[c]) ||
          !eq(x.data_v[c], y.data_v[c]))
        return false;
    return eq(x.scale, y.scale) && eq(x.curvature, y.curvature) && eq(x.k1, y.k1) &&
           eq(x.k2, y.k2) && x.left == y.left && x.right == y.right && x.up == y.up &&
           x.down == y.down && x.valid == y.valid && x.oriented == y.oriented;
  };
  for (std::size_t r = 0; r < once->size(); ++r)
    ASSERT_TRUE(sameBits(b.frames[r], a.frames[r])) << r;
  for (const auto& [row, first] : copies) {
    EXPECT_EQ(b.graph->node[row], b.graph->node[first]) << row;
    const RibbonFrame &x = b.frames[row], &y = b.frames[first];
    EXPECT_EQ(x.getNormalVector3fMap(), y.getNormalVector3fMap()) << row;
    EXPECT_EQ(x.right, y.right) << row;
    EXPECT_EQ(x.valid, 1) << row;
  }
  // The frames alone give the same graph (makeRibbonGraph drops the same copies).
  const pcl_ribbons::RibbonGraph again = pcl_ribbons::makeRibbonGraph(*repeated, b.frames);
  EXPECT_EQ(again.node, b.graph->node);
  EXPECT_EQ(again.row, b.graph->row);
  EXPECT_NO_THROW(again.check());
}
