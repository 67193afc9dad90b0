// Direction fields (§6, issue "Ribbons along any direction field"): principal curvature
// directions and curvatures on analytic surfaces, a user-given field, the smoothing, and the
// same output for any thread count.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/ribbon_statistics.h>

#include "pipeline.h"
#include "test_clouds.h"

using pcl_ribbons::DirectionField;

namespace {

/** A sample of an analytic surface with what is known there. */
struct Truth
{
  Eigen::Vector3f p;      ///< on the surface, before noise
  Eigen::Vector3f normal; ///< unit
  Eigen::Vector3f e_max;  ///< unit tangent of the larger |principal curvature|
  float k_max, k_min;     ///< against `normal` (curving away from it: negative)
  bool judged;            ///< away from boundaries and where |k1 - k2| is not tiny
};

struct Surface
{
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud;
  std::vector<Truth> truth;
};

/** Moves every point along its normal by Gaussian noise of `sigma`. */
Surface
withNoise(std::vector<Truth> truth, float sigma, unsigned seed)
{
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  Surface s;
  s.cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (const Truth& t : truth) {
    const Eigen::Vector3f q = t.p + sigma * g(rng) * t.normal;
    s.cloud->push_back(pcl::PointXYZ(q.x(), q.y(), q.z()));
  }
  s.truth = std::move(truth);
  return s;
}

/** Torus about z, radii R (of the centre circle) and r (of the tube), uniform in area. */
std::vector<Truth>
torus(int n, float R, float r, unsigned seed)
{
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> angle(0.f, 2.f * float(M_PI)), accept(0.f, 1.f);
  std::vector<Truth> out;
  while (static_cast<int>(out.size()) < n) {
    const float theta = angle(rng), phi = angle(rng);
    if (accept(rng) * (R + r) > R + r * std::cos(theta))
      continue; // area element (R + r cos theta)
    const Eigen::Vector3f normal(
      std::cos(theta) * std::cos(phi), std::cos(theta) * std::sin(phi), std::sin(theta));
    const Eigen::Vector3f centre(R * std::cos(phi), R * std::sin(phi), 0.f);
    Truth t;
    t.p = centre + r * normal;
    t.normal = normal;
    // Along the tube's meridian (theta): -1/r; along the parallel: -cos(theta) / (R + r cos).
    t.e_max = Eigen::Vector3f(
      -std::sin(theta) * std::cos(phi), -std::sin(theta) * std::sin(phi), std::cos(theta));
    t.k_max = -1.f / r;
    t.k_min = -std::cos(theta) / (R + r * std::cos(theta));
    t.judged = true;
    out.push_back(t);
  }
  return out;
}

/** Open cylinder about z, radius r, height h; judged away from its two rims. */
std::vector<Truth>
cylinder(int n, float r, float h, unsigned seed)
{
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> angle(0.f, 2.f * float(M_PI)), z(0.f, h);
  std::vector<Truth> out;
  for (int i = 0; i < n; ++i) {
    const float a = angle(rng), zz = z(rng);
    Truth t;
    t.normal = Eigen::Vector3f(std::cos(a), std::sin(a), 0.f);
    t.p = r * t.normal + Eigen::Vector3f(0.f, 0.f, zz);
    t.e_max = Eigen::Vector3f(-std::sin(a), std::cos(a), 0.f);
    t.k_max = -1.f / r;
    t.k_min = 0.f;
    t.judged = zz > 0.15f * h && zz < 0.85f * h;
    out.push_back(t);
  }
  return out;
}

/**
 * The saddle z = (x^2 - y^2) / 2 over [-2, 2]^2, sampled uniformly in x and y; judged away from
 * the square's edges and from the origin (where |k1| = |k2|).
 */
std::vector<Truth>
saddle(int n, unsigned seed)
{
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> c(-2.f, 2.f);
  std::vector<Truth> out;
  for (int i = 0; i < n; ++i) {
    const float x = c(rng), y = c(rng);
    const double fx = x, fy = -y;
    const double g = std::sqrt(1.0 + fx * fx + fy * fy);
    Eigen::Matrix2d first, second;
    first << 1.0 + fx * fx, fx * fy, fx * fy, 1.0 + fy * fy;
    second << 1.0, 0.0, 0.0, -1.0;
    second /= g;
    const Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::Matrix2d> es(second, first);
    const int big = std::abs(es.eigenvalues()[1]) >= std::abs(es.eigenvalues()[0]) ? 1 : 0;
    const Eigen::Vector2d e = es.eigenvectors().col(big);
    const Eigen::Vector3d dir =
      e.x() * Eigen::Vector3d(1.0, 0.0, fx) + e.y() * Eigen::Vector3d(0.0, 1.0, fy);
    Truth t;
    t.p = Eigen::Vector3f(x, y, 0.5f * (x * x - y * y));
    t.normal = Eigen::Vector3d(-fx, -fy, 1.0).normalized().cast<float>();
    t.e_max = dir.normalized().cast<float>();
    t.k_max = static_cast<float>(es.eigenvalues()[big]);
    t.k_min = static_cast<float>(es.eigenvalues()[1 - big]);
    t.judged = std::abs(x) < 1.7f && std::abs(y) < 1.7f && std::hypot(x, y) > 0.6f &&
               std::abs(t.k_max) - std::abs(t.k_min) > 0.2f * std::abs(t.k_max);
    out.push_back(t);
  }
  return out;
}

pipeline::Estimated
estimateField(const Surface& s,
              DirectionField field,
              pcl_ribbons::thread_count threads = 2,
              const pcl::PointCloud<pcl_ribbons::Direction>::ConstPtr& directions = nullptr)
{
  return pipeline::estimateWith<pcl::PointXYZ>(s.cloud, [&](auto& est) {
    editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.field = field; });
    est.setNumberOfThreads(threads);
    if (directions)
      est.setInputDirections(directions);
  });
}

/** The angle between two lines (directions up to sign), degrees. */
double
lineAngleDeg(const Eigen::Vector3f& a, const Eigen::Vector3f& b)
{
  const double c = std::min(1.0, std::abs(static_cast<double>(a.normalized().dot(b.normalized()))));
  return std::acos(c) * 180.0 / M_PI;
}

struct FieldErrors
{
  double angle_deg = 0.0; ///< mean angle between u and e_max
  double k1 = 0.0;        ///< mean |k1 - true| / mean |true k1|
  double k2 = 0.0;        ///< mean |k2 - true| / mean |true k1| (k2 may be 0)
  std::size_t judged = 0;
};

/** u against the true e_max, k1 and k2 against the true curvatures along u and v. */
FieldErrors
errorsOf(const Surface& s, const pcl_ribbons::RibbonGraph& g)
{
  FieldErrors e;
  double k1_err = 0.0, k2_err = 0.0, k1_true = 0.0;
  for (std::size_t i = 0; i < g.size(); ++i) {
    const Truth& t = s.truth[g.row[i]];
    if (!t.judged || !g.valid[i])
      continue;
    ++e.judged;
    e.angle_deg += lineAngleDeg(g.u[i], t.e_max);
    // The truth's curvatures against the estimate's normal, along the estimate's u and v.
    const float sign = g.normal[i].dot(t.normal) >= 0.f ? 1.f : -1.f;
    const float c = g.u[i].dot(t.e_max), c2 = c * c;
    const float along_u = sign * (t.k_max * c2 + t.k_min * (1.f - c2));
    const float along_v = sign * (t.k_max * (1.f - c2) + t.k_min * c2);
    k1_err += std::abs(g.k1[i] - along_u);
    k2_err += std::abs(g.k2[i] - along_v);
    k1_true += std::abs(along_u);
  }
  e.angle_deg /= static_cast<double>(e.judged);
  e.k1 = k1_err / k1_true;
  e.k2 = k2_err / k1_true;
  return e;
}

} // namespace

namespace {

/**
 * The curvature field on a sample of an analytic surface with light noise (a tenth of the point
 * spacing, along the normal): u within 5 degrees of the larger principal direction, k1 and k2
 * within a tenth of |k1|.
 */
void
expectThePrincipalDirections(const std::vector<Truth>& truth, float spacing)
{
  const Surface s = withNoise(truth, 0.1f * spacing, 7);
  const pipeline::Estimated e = estimateField(s, DirectionField::curvature);
  ASSERT_TRUE(e.graph);
  const FieldErrors err = errorsOf(s, *e.graph);
  EXPECT_LE(err.angle_deg, 5.0) << err.judged << " points judged";
  EXPECT_LE(err.k1, 0.1);
  EXPECT_LE(err.k2, 0.1);
}

} // namespace

TEST(DirectionField, CurvatureFollowsThePrincipalDirectionsOfATorus)
{
  expectThePrincipalDirections(torus(30000, 3.f, 1.f, 1), 0.063f); // R 3, r 1
}

TEST(DirectionField, CurvatureFollowsThePrincipalDirectionsOfACylinder)
{
  expectThePrincipalDirections(cylinder(20000, 1.f, 4.f, 2), 0.035f); // r 1, h 4
}

TEST(DirectionField, CurvatureFollowsThePrincipalDirectionsOfASaddle)
{
  expectThePrincipalDirections(saddle(20000, 3), 0.03f);
}

TEST(DirectionField, ADenseCloudIsMeasuredOnASampleAndFollowsTheShapeNotItsBumps)
{
  // A torus with fine bumps (an egg-crate ripple 0.4 long, 0.012 high: its curvature three
  // times the tube's), densely sampled. Measured at every point, the wide neighbourhood spans a
  // quarter of a bump and the field follows the bumps; measured on a sample of an eighth
  // (max_points), the neighbourhood spans the bumps and the field follows the torus. Every point
  // gets the sample's field, the same for one thread and two.
  std::vector<Truth> truth = torus(120000, 3.f, 1.f, 4);
  for (Truth& t : truth) {
    const Eigen::Vector3f c = t.p - t.normal; // on the tube's centre circle
    const float phi = std::atan2(c.y(), c.x());
    const float theta = std::atan2(t.normal.z(), std::hypot(t.normal.x(), t.normal.y()));
    const float k = 2.f * float(M_PI) / 0.4f;
    t.p += 0.012f * std::sin(k * 3.f * phi) * std::sin(k * theta) * t.normal;
  }
  const Surface s = withNoise(truth, 0.f, 1);
  double full = 0.0, sampled = 0.0;
  std::vector<Eigen::Vector3f> u_one;
  for (const std::uint32_t cap : { 0u, 15000u, 15001u }) {
    const pipeline::Estimated e = pipeline::estimateWith<pcl::PointXYZ>(s.cloud, [&](auto& est) {
      editParams(est,
                 [&](pcl_ribbons::EstimationParams& p) { p.field = DirectionField::curvature; });
      pcl_ribbons::FieldParams params;
      params.max_points = cap == 15001u ? 15000u : cap;
      editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.field_params = params; });
      est.setNumberOfThreads(cap == 15001u ? 1 : 2);
    });
    ASSERT_TRUE(e.graph);
    const FieldErrors err = errorsOf(s, *e.graph);
    if (cap == 0u)
      full = err.angle_deg;
    else if (cap == 15000u) {
      sampled = err.angle_deg;
      u_one = e.graph->u;
      std::size_t framed = 0;
      for (std::size_t i = 0; i < e.graph->size(); ++i)
        framed += e.graph->valid[i] && std::isfinite(e.graph->k1[i]) ? 1 : 0;
      EXPECT_EQ(framed, e.graph->size());
    }
    else
      EXPECT_EQ(e.graph->u, u_one);
  }
  EXPECT_LE(sampled, 6.0);
  EXPECT_LE(sampled, 0.5 * full) << "measured at every point";
}

namespace {

/** The helix at `angle` from the circles about z through each point of a cylinder. */
Eigen::Vector3f
helical(const Truth& t, float angle_deg)
{
  const float a = angle_deg * float(M_PI) / 180.f;
  return std::cos(a) * t.e_max + std::sin(a) * Eigen::Vector3f::UnitZ();
}

/** The directions of a field, as RibbonEstimation::setInputDirections takes them. */
pcl::PointCloud<pcl_ribbons::Direction>::Ptr
directionsOf(const std::vector<Eigen::Vector3f>& d)
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl_ribbons::Direction>>();
  for (const Eigen::Vector3f& x : d)
    cloud->push_back(pcl_ribbons::Direction(x.x(), x.y(), x.z()));
  return cloud;
}

/** Mean angle (degrees) between u and the lines `want` at the judged points. */
double
meanAngleTo(const Surface& s,
            const pcl_ribbons::RibbonGraph& g,
            const std::vector<Eigen::Vector3f>& want)
{
  double sum = 0.0;
  std::size_t count = 0;
  for (std::size_t i = 0; i < g.size(); ++i)
    if (g.valid[i] && s.truth[g.row[i]].judged) {
      sum += lineAngleDeg(g.u[i], want[g.row[i]]);
      ++count;
    }
  return sum / static_cast<double>(count);
}

/**
 * Mean angle (degrees) between the crosses (u, v, -u, -v alike) of each valid node and of its
 * nearest neighbours (the graph's Left/Right/Up/Down): small for a smooth field.
 */
double
crossRoughness(const pcl_ribbons::RibbonGraph& g)
{
  double sum = 0.0;
  std::size_t count = 0;
  for (std::size_t i = 0; i < g.size(); ++i) {
    if (!g.valid[i])
      continue;
    for (const pcl_ribbons::index_t q : { g.left[i], g.right[i], g.up[i], g.down[i] }) {
      if (q == static_cast<pcl_ribbons::index_t>(i) || !g.valid[q])
        continue;
      const double a = lineAngleDeg(g.u[i], g.u[q]);
      sum += std::min(a, 90.0 - a);
      ++count;
    }
  }
  return sum / static_cast<double>(count);
}

} // namespace

TEST(DirectionField, InputFollowsAHelicalFieldOnACylinderWithLongRibbons)
{
  const Surface s = withNoise(cylinder(20000, 1.f, 4.f, 5), 0.0035f, 9);
  std::vector<Eigen::Vector3f> helix;
  for (const Truth& t : s.truth)
    helix.push_back(helical(t, 30.f));
  const pipeline::Estimated e = estimateField(s, DirectionField::input, 2, directionsOf(helix));
  ASSERT_TRUE(e.graph);
  const double angle = meanAngleTo(s, *e.graph, helix);
  const auto u = pipeline::link(*e.graph, pcl_ribbons::RibbonDirection::u);
  const auto stats = pcl_ribbons::computeRibbonStatistics(*u, *e.graph);
  EXPECT_LE(angle, 5.0);
  EXPECT_GE(stats.weighted_mean_length, 15.0);
}

TEST(DirectionField, InputPointsWithoutADirectionTakeTheirNeighbours)
{
  // A third of the points have no usable direction (NaN, zero, or along the normal).
  const Surface s = withNoise(cylinder(20000, 1.f, 4.f, 6), 0.0035f, 10);
  std::vector<Eigen::Vector3f> given, helix;
  for (std::size_t i = 0; i < s.truth.size(); ++i) {
    helix.push_back(helical(s.truth[i], 30.f));
    const int kind = static_cast<int>(i % 9);
    given.push_back(kind == 0   ? Eigen::Vector3f::Constant(std::nanf(""))
                    : kind == 1 ? Eigen::Vector3f::Zero()
                    : kind == 2 ? s.truth[i].normal
                                : helix.back());
  }
  const pipeline::Estimated e = estimateField(s, DirectionField::input, 2, directionsOf(given));
  ASSERT_TRUE(e.graph);
  const double angle = meanAngleTo(s, *e.graph, helix);
  EXPECT_LE(angle, 5.0);
}

TEST(DirectionField, SmoothingMovesFarLessThanTheNoiseInItsInput)
{
  // The helical field with 25 degrees of noise in its angle: the raw field (no smoothing) is off
  // by the noise; the smoothed one by a fraction of it.
  const Surface s = withNoise(cylinder(20000, 1.f, 4.f, 7), 0.0035f, 11);
  std::mt19937 rng(3);
  std::normal_distribution<float> g(0.f, 25.f);
  std::vector<Eigen::Vector3f> helix, noisy;
  for (const Truth& t : s.truth) {
    helix.push_back(helical(t, 30.f));
    noisy.push_back(helical(t, 30.f + g(rng)));
  }
  auto run = [&](int iterations) {
    return pipeline::estimateWith<pcl::PointXYZ>(s.cloud, [&](auto& est) {
      editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.field = DirectionField::input; });
      est.setInputDirections(directionsOf(noisy));
      pcl_ribbons::FieldParams p;
      p.smoothing_iterations = iterations;
      editParams(est, [&](pcl_ribbons::EstimationParams& e) { e.field_params = p; });
    });
  };
  const double raw = meanAngleTo(s, *run(0).graph, helix);
  const double smoothed =
    meanAngleTo(s, *run(pcl_ribbons::FieldParams{}.smoothing_iterations).graph, helix);
  EXPECT_GT(raw, 15.0);
  EXPECT_LT(smoothed, 0.4 * raw);
}

TEST(DirectionField, ASphereAllUmbilicGivesASmoothFieldNotNoise)
{
  // Every point of a sphere is umbilic: the raw principal directions are the noise's. The field
  // must be smooth all the same (neighbours' crosses close), as Alg. 1's is.
  Surface s;
  s.cloud = test_clouds::sphere(20000, 1.f, 4);
  auto run = [&](DirectionField f, int iterations, int sweeps) {
    return pipeline::estimateWith<pcl::PointXYZ>(s.cloud, [&](auto& est) {
      editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.field = f; });
      pcl_ribbons::FieldParams p;
      p.smoothing_iterations = iterations;
      p.tensor_sweeps = sweeps;
      editParams(est, [&](pcl_ribbons::EstimationParams& e) { e.field_params = p; });
    });
  };
  const pcl_ribbons::FieldParams defaults;
  const double raw = crossRoughness(*run(DirectionField::curvature, 0, 0).graph);
  const double smoothed = crossRoughness(
    *run(DirectionField::curvature, defaults.smoothing_iterations, defaults.tensor_sweeps).graph);
  EXPECT_GT(raw, 15.0);
  EXPECT_LT(smoothed, 0.4 * raw);
}

TEST(DirectionField, CylinderUribbonsAreCirclesAndVribbonsRunAlongTheAxis)
{
  const Surface s = withNoise(cylinder(20000, 1.f, 4.f, 8), 0.0035f, 12);
  const pipeline::Estimated e = estimateField(s, DirectionField::curvature);
  ASSERT_TRUE(e.graph);
  const auto& g = *e.graph;
  const auto u = pipeline::link(g, pcl_ribbons::RibbonDirection::u);
  const auto v = pipeline::link(g, pcl_ribbons::RibbonDirection::v);
  // A ribbon's tangent (over four steps) against the circle through its point (u) and the axis
  // (v): the mean angle over the ribbons' inner points away from the rims.
  auto meanAngle = [&](const pcl_ribbons::RibbonSet& set, bool along_circle) {
    double sum = 0.0;
    std::size_t count = 0;
    for (std::size_t r = 0; r < set.size(); ++r) {
      const auto rib = set[r];
      for (std::size_t i = 2; i + 2 < rib.size(); ++i) {
        const Truth& t = s.truth[g.row[rib[i]]];
        if (!t.judged)
          continue;
        const Eigen::Vector3f tangent = g.xyz[rib[i + 2]] - g.xyz[rib[i - 2]];
        sum += lineAngleDeg(tangent, along_circle ? t.e_max : Eigen::Vector3f::UnitZ());
        ++count;
      }
    }
    return sum / static_cast<double>(count);
  };
  const double u_angle = meanAngle(*u, true), v_angle = meanAngle(*v, false);
  const auto su = pcl_ribbons::computeRibbonStatistics(*u, g);
  const auto sv = pcl_ribbons::computeRibbonStatistics(*v, g);
  EXPECT_LT(u_angle, 10.0);
  EXPECT_LT(v_angle, 10.0);
  EXPECT_GE(su.weighted_mean_length, 30.0);
  EXPECT_GE(sv.weighted_mean_length, 30.0);
}

TEST(DirectionField, TheSameFramesForOneAndTwoThreads)
{
  const Surface s = withNoise(torus(20000, 3.f, 1.f, 13), 0.006f, 14);
  const pipeline::Estimated one = estimateField(s, DirectionField::curvature, 1);
  const pipeline::Estimated two = estimateField(s, DirectionField::curvature, 2);
  ASSERT_TRUE(one.graph && two.graph);
  EXPECT_EQ(one.graph->u, two.graph->u);
  EXPECT_EQ(one.graph->normal, two.graph->normal);
  EXPECT_EQ(one.graph->k1, two.graph->k1);
  EXPECT_EQ(one.graph->left, two.graph->left);
  EXPECT_EQ(one.graph->up, two.graph->up);
}

TEST(DirectionField, PaperIsTheDefaultAndUnchanged)
{
  const auto cloud = test_clouds::sphere(3000, 1.f, 15);
  const pipeline::Estimated plain = pipeline::estimate(cloud);
  const pipeline::Estimated paper = pipeline::estimateWith<pcl::PointXYZ>(cloud, [](auto& est) {
    editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.field = DirectionField::paper; });
  });
  EXPECT_EQ(plain.graph->u, paper.graph->u);
  EXPECT_EQ(plain.graph->left, paper.graph->left);
  for (const float k : plain.graph->k1)
    EXPECT_TRUE(std::isnan(k));
}

TEST(DirectionField, InputWithoutDirectionsIsAnErrorNotACrash)
{
  const auto cloud = test_clouds::sphere(500, 1.f, 16);
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.field = DirectionField::input; });
  pcl::PointCloud<pcl_ribbons::RibbonFrame> out;
  est.compute(out);
  EXPECT_TRUE(out.empty());
  EXPECT_FALSE(est.getGraph());
  est.setInputDirections(directionsOf(std::vector<Eigen::Vector3f>(10, Eigen::Vector3f::UnitX())));
  est.compute(out);
  EXPECT_TRUE(out.empty()); // 10 directions for 500 points
}

TEST(DirectionField, CurvaturesAreSignedAgainstTheNormalAlsoWhenOrientedToAViewpoint)
{
  // Normals turned towards a viewpoint on the axis of a cylinder: the surface curves towards
  // them, so k1 = +1/r (and -1/r against outward normals, as the torus test checks).
  const Surface s = withNoise(cylinder(20000, 1.f, 4.f, 17), 0.0035f, 18);
  const pipeline::Estimated e = pipeline::estimateWith<pcl::PointXYZ>(s.cloud, [](auto& est) {
    editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.field = DirectionField::curvature; });
    est.setViewPoint(0.f, 0.f, 2.f);
  });
  ASSERT_TRUE(e.graph);
  const auto& g = *e.graph;
  double sum = 0.0;
  std::size_t n = 0, inward = 0;
  for (std::size_t i = 0; i < g.size(); ++i) {
    if (!g.valid[i] || !s.truth[g.row[i]].judged)
      continue;
    ++n;
    inward += g.normal[i].dot(s.truth[g.row[i]].normal) < 0.f;
    sum += g.k1[i];
  }
  EXPECT_EQ(inward, n);
  EXPECT_NEAR(sum / static_cast<double>(n), 1.0, 0.1);
}
