// Stage "depth steps": depth quantised in steps coarser than the spacing, found and mended.
#include "stages.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

namespace pcl_ribbons {
namespace detail {

DepthTerrace
terraceOf(const std::vector<Eigen::Vector3d>& offsets,
          const Eigen::Vector3d& axis,
          double h,
          double tolerance,
          std::vector<double>& depth,
          bool roughness)
{
  DepthTerrace out;
  out.h = h;
  depth.assign(1, 0.0); // the row itself
  std::size_t same = 0; // neighbours on the row's own level
  for (const Eigen::Vector3d& d : offsets) {
    depth.push_back(axis.dot(d));
    same += std::abs(depth.back()) <= tolerance;
  }
  // A terraced row shares its level with a few of its neighbours; where fewer than two do (every
  // row of a cloud whose depths are not rounded), nothing more is looked at.
  if (same < 2)
    return out;
  std::sort(depth.begin(), depth.end());
  std::size_t levels = 1;
  double level = depth[0], step = std::numeric_limits<double>::infinity();
  for (std::size_t i = 1; i < depth.size(); ++i) {
    if (depth[i] - depth[i - 1] <= tolerance)
      continue; // the same level
    step = std::min(step, depth[i] - level);
    level = depth[i];
    ++levels;
  }
  out.step = levels >= 2 ? step : 0.0;
  out.terraced =
    levels >= 2 && levels * depth_step_points <= depth.size() && step >= depth_step_spacing * h;
  if (!out.terraced)
    return out;
  // The plane of the row and its neighbours, in double.
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& d : offsets) {
    sum += d;
    second += d * d.transpose();
  }
  const auto count = static_cast<double>(offsets.size() + 1);
  out.centroid = sum / count;
  const Eigen::Matrix3d cov = second / count - out.centroid * out.centroid.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
  solver.computeDirect(cov);
  out.normal = solver.eigenvectors().col(0);
  const double along = std::abs(out.normal.dot(axis));
  out.roughness = std::numeric_limits<double>::quiet_NaN();
  if (!roughness || along <= 0.3)
    return out;
  // The spread off a quadric over the plane (z = ax^2 + bxy + cy^2 + dx + ey + f), not off the
  // plane: a curved surface sampled exactly (rings of a lathed model) lies on it, points rounded to
  // a step do not.
  const Eigen::Vector3d eu = solver.eigenvectors().col(2), ev = solver.eigenvectors().col(1);
  Eigen::Matrix<double, 6, 6> ata = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> atz = Eigen::Matrix<double, 6, 1>::Zero();
  double zz = 0.0;
  const auto add = [&](const Eigen::Vector3d& d) {
    const Eigen::Vector3d q = d - out.centroid;
    const double x = q.dot(eu), y = q.dot(ev), z = q.dot(out.normal);
    Eigen::Matrix<double, 6, 1> row;
    row << x * x, x * y, y * y, x, y, 1.0;
    ata += row * row.transpose();
    atz += row * z;
    zz += z * z;
  };
  add(Eigen::Vector3d::Zero());
  for (const Eigen::Vector3d& d : offsets)
    add(d);
  const Eigen::Matrix<double, 6, 1> coef = ata.ldlt().solve(atz);
  // Least squares: the residual's sum of squares is z.z - coef.(A^T z).
  const double residual = std::max(0.0, zz - coef.dot(atz)) / count;
  out.roughness = std::sqrt(residual) / (step * along);
  return out;
}

namespace {

/** Row r's DepthTerrace (not terraced where it is not finite or has fewer than 8 neighbours). */
DepthTerrace
terraceOfRow(const PointRows& points,
             const NeighbourTable& neighbours,
             std::size_t r,
             const Eigen::Vector3d& origin,
             const Eigen::Vector3d& axis,
             const FrameScale& scale,
             std::vector<Eigen::Vector3d>& offsets,
             std::vector<double>& depth,
             bool roughness)
{
  const std::size_t m = neighbours.count(r);
  if (!points.finite[r] || m < 8)
    return {};
  const Eigen::Vector3d p = points.xyz[r].cast<double>();
  const double tolerance = depth_step_tolerance * (p - origin).norm();
  // terraceOf's first test, before the rest is gathered: most clouds fail it at every row.
  std::size_t same = 0;
  for (std::size_t j = neighbours.offsets[r]; j < neighbours.offsets[r + 1] && same < 2; ++j)
    same += std::abs(axis.dot(points.xyz[neighbours.indices[j]].cast<double>() - p)) <= tolerance;
  if (same < 2)
    return {};
  const std::size_t h_count = scale.h_neighbours > 0 ? std::min(scale.h_neighbours, m) : m;
  double h = 0.0;
  offsets.clear();
  for (std::size_t j = 0; j < m; ++j) {
    const std::size_t at = neighbours.offsets[r] + j;
    offsets.push_back(points.xyz[neighbours.indices[at]].cast<double>() - p);
    if (j < h_count)
      h += std::sqrt(static_cast<double>(neighbours.sqr_distances[at]));
  }
  return terraceOf(offsets, axis, h / static_cast<double>(h_count), tolerance, depth, roughness);
}

} // namespace

DepthSteps
depthStepsOf(std::vector<double> steps, std::vector<double> roughness, std::size_t sampled)
{
  DepthSteps out;
  out.sampled = sampled;
  if (sampled > 0)
    out.share = static_cast<double>(steps.size()) / static_cast<double>(sampled);
  out.step = medianOf(steps);
  roughness.erase(
    std::remove_if(roughness.begin(), roughness.end(), [](double x) { return std::isnan(x); }),
    roughness.end());
  out.roughness = medianOf(roughness);
  return out;
}

DepthSteps
depthSteps(const PointRows& points,
           const NeighbourTable& neighbours,
           const FrameScale& scale,
           const Eigen::Vector3f& origin,
           const Eigen::Vector3f& axis,
           std::size_t rows)
{
  std::size_t sampled = 0;
  std::vector<Eigen::Vector3d> offsets;
  std::vector<double> depth, steps, roughness;
  const Eigen::Vector3d o = origin.cast<double>(), a = axis.cast<double>().normalized();
  for (std::size_t r = 0; r < std::min(rows, points.size()); r += depth_step_stride) {
    if (!points.finite[r] || neighbours.count(r) < 8)
      continue;
    ++sampled;
    const DepthTerrace t = terraceOfRow(points, neighbours, r, o, a, scale, offsets, depth, true);
    if (t.terraced) {
      steps.push_back(t.step / t.h);
      roughness.push_back(t.roughness);
    }
  }
  return depthStepsOf(std::move(steps), std::move(roughness), sampled);
}

PointRows
mendDepthSteps(const PointRows& points,
               const NeighbourTable& neighbours,
               const FrameScale& scale,
               const Eigen::Vector3f& origin,
               const Eigen::Vector3f& axis,
               thread_count threads,
               DepthSteps& steps,
               std::size_t counted_rows)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = points.size();
  const Eigen::Vector3d o = origin.cast<double>(), a = axis.cast<double>().normalized();
  PointRows out = points;
  std::size_t mended = 0;
  // One pass, on the points as given, not a second on the moved points (its ribbons are
  // shorter); chosen as measured: docs/tuning.md.
#pragma omp parallel num_threads(threads) reduction(+ : mended)
  {
    std::vector<Eigen::Vector3d> offsets;
    std::vector<double> depth;
#pragma omp for schedule(static, 256)
    for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(n); ++r) {
      const auto row = static_cast<std::size_t>(r);
      const DepthTerrace t =
        terraceOfRow(points, neighbours, row, o, a, scale, offsets, depth, false);
      if (!t.terraced)
        continue;
      mended += row < counted_rows;
      const double along = t.normal.dot(a);
      if (std::abs(along) < 1e-3)
        continue; // the plane runs along the axis: no point on it along the axis
      // Onto the plane along the axis, within the point's own level.
      const double half = 0.5 * t.step;
      out.xyz[row] = (points.xyz[row].cast<double>() +
                      std::clamp(t.normal.dot(t.centroid) / along, -half, half) * a)
                       .cast<float>();
    }
  }
  steps.mended = mended;
  return out;
}

} // namespace detail
} // namespace pcl_ribbons
