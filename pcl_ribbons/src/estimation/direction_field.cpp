// Stage "direction field" (§6): curvature directions or a user's field, smoothed as a cross field.
#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <pcl_ribbons/detail/large_buffers.h>

#include "float_points.h"

#include "stages.h"

namespace pcl_ribbons {
namespace detail {

namespace {

using Complex = std::complex<float>;

/** z / |z| (0 for 0), without the hypot of std::abs. */
Complex
unit(Complex z)
{
  const float n = std::norm(z);
  return n > 1e-30f ? z * (1.f / std::sqrt(n)) : Complex(0.f, 0.f);
}

/**
 * A curvature tensor in a row's basis (alpha1, alpha2): its mean curvature h = (k_a + k_b) / 2
 * and deviator D = (k_a - k_b) / 2 exp(2i theta_a), k_a >= k_b, theta_a the angle of k_a's
 * direction; signed against the row's normal (a surface curving away from it is negative).
 */
struct Tensor
{
  bool ok = false;
  float h = 0.f;
  Complex dev{ 0.f, 0.f };
};

/**
 * The quadric z = a x^2 + b xy + c y^2 + d x + e y + f through the row's neighbours, in its PCA
 * frame (x along alpha1, y along alpha2, z along the normal), weighted exp(-r^2 / R^2) with R^2
 * the row's mean squared neighbour distance; the point itself counts once. Its shape operator
 * I^-1 II at the point (x = y = 0), as a Tensor.
 */
Tensor
curvatureAt(std::size_t r,
            const PointRows& points,
            const NeighbourTable& neighbours,
            const LocalFrames& frames)
{
  Tensor out;
  const std::size_t first = neighbours.offsets[r], last = neighbours.offsets[r + 1];
  if (last - first < 6)
    return out;
  float r2 = 0.f;
  for (std::size_t j = first; j < last; ++j)
    r2 += neighbours.sqr_distances[j];
  r2 /= static_cast<float>(last - first);
  if (!(r2 > 0.f))
    return out;
  const float inv_r = 1.f / std::sqrt(r2), inv_r2 = 1.f / r2; // in units of R: well scaled
  const Eigen::Vector3f& p = points.xyz[r];
  const Eigen::Vector3f t = frames.alpha1[r] * inv_r, b = frames.alpha2[r] * inv_r,
                        n = frames.alpha3[r] * inv_r;
  // The normal equations, their 21 distinct sums (phi = x^2, xy, y^2, x, y, 1) and the right
  // side, over the point itself (at the origin, weight 1) and its neighbours. The neighbours'
  // terms go to arrays first, so that each sum is a dot product over them, summed in four lanes
  // (vectorised, and the same on every machine).
  // At most the 64 nearest (wide k is 32 by default).
  constexpr std::size_t lanes = 4, most = 64;
  const std::size_t count = std::min<std::size_t>(last - first, most);
  const std::size_t padded = (count + lanes - 1) / lanes * lanes;
  alignas(16) float phi[7][most], weight[most];
  for (std::size_t j = 0; j < padded; ++j) {
    if (j >= count) {
      for (int i = 0; i < 7; ++i)
        phi[i][j] = 0.f;
      weight[j] = 0.f;
      continue;
    }
    const Eigen::Vector3f d = points.xyz[neighbours.indices[first + j]] - p;
    const float x = d.dot(t), y = d.dot(b), z = d.dot(n);
    phi[0][j] = x * x;
    phi[1][j] = x * y;
    phi[2][j] = y * y;
    phi[3][j] = x;
    phi[4][j] = y;
    phi[5][j] = 1.f;
    phi[6][j] = z;
    // exp(-x) by the reciprocal of its Taylor polynomial (within 0.03 of it up to x = 2.5, the
    // 32nd neighbour), cheaper than expf; chosen as measured: docs/tuning.md.
    const float e = neighbours.sqr_distances[first + j] * inv_r2;
    weight[j] = 1.f / (1.f + e * (1.f + e * (0.5f + e * (1.f / 6.f))));
  }
  const auto weightedDot = [&](const float* a, const float* c) {
    float acc[lanes] = { 0.f, 0.f, 0.f, 0.f };
    for (std::size_t j = 0; j < padded; j += lanes)
      for (std::size_t l = 0; l < lanes; ++l)
        acc[l] += weight[j + l] * a[j + l] * c[j + l];
    return (acc[0] + acc[1]) + (acc[2] + acc[3]);
  };
  float s[6][6] = {}, rhs[6] = {};
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j <= i; ++j)
      s[i][j] = weightedDot(phi[i], phi[j]);
    rhs[i] = weightedDot(phi[i], phi[6]);
  }
  s[5][5] += 1.f; // the point itself: phi = (0, 0, 0, 0, 0, 1), z = 0
  Eigen::Matrix<double, 6, 6> m;
  Eigen::Matrix<double, 6, 1> v;
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j <= i; ++j)
      m(i, j) = m(j, i) = s[i][j];
    v[i] = rhs[i];
  }
  const Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(m);
  if (llt.info() != Eigen::Success)
    return out;
  // A neighbourhood without a quadric's worth of spread (collinear, or coincident points): a
  // pivot of the factor tiny against the largest.
  const Eigen::Matrix<double, 6, 1> pivots = llt.matrixLLT().diagonal().cwiseAbs();
  if (!(pivots.minCoeff() > 1e-5 * pivots.maxCoeff()))
    return out;
  const Eigen::Matrix<double, 6, 1> c = llt.solve(v);
  if (!c.allFinite())
    return out;
  // S = I^-1 II at the origin: I = [1 + fx^2, fx fy; fx fy, 1 + fy^2], II = Hessian / g.
  const double fx = c[3], fy = c[4];
  const double g = std::sqrt(1.0 + fx * fx + fy * fy);
  const double i00 = 1.0 + fx * fx, i01 = fx * fy, i11 = 1.0 + fy * fy;
  const double det_i = i00 * i11 - i01 * i01;
  const double h00 = 2.0 * c[0] / g, h01 = c[1] / g, h11 = 2.0 * c[2] / g;
  const double s00 = (i11 * h00 - i01 * h01) / det_i, s01 = (i11 * h01 - i01 * h11) / det_i;
  const double s10 = (i00 * h01 - i01 * h00) / det_i, s11 = (i00 * h11 - i01 * h01) / det_i;
  const double mean = 0.5 * (s00 + s11);
  const double half = std::sqrt(std::max(0.0, 0.25 * (s00 - s11) * (s00 - s11) + s01 * s10));
  // The eigenvector of k_a = mean + half; its projection onto the plane has the same (x, y).
  const double ka = mean + half;
  double ex = s01, ey = ka - s00;
  if (ex * ex + ey * ey < 1e-24 * (1.0 + ka * ka)) {
    ex = ka - s11;
    ey = s10;
  }
  const Complex e2 = unit(Complex(static_cast<float>(ex), static_cast<float>(ey)));
  out.ok = true;
  out.h = static_cast<float>(mean) * inv_r; // per R, back to the cloud's units
  out.dev = static_cast<float>(half) * inv_r * (half > 0.0 ? e2 * e2 : Complex(1.f, 0.f));
  return out;
}

/**
 * How a neighbour q's tangent basis sits in row r's: the unit complex of q's alpha1 projected onto
 * r's plane (its angle from r's alpha1). A quantity at angle phi in q's basis lies at about that
 * angle + phi in r's; where q's normal points the other way q's basis is mirrored in r's (the
 * angle - phi, and curvatures change sign).
 */
Complex
turnBetween(std::size_t r, std::size_t q, const LocalFrames& frames)
{
  const Complex z(frames.alpha1[q].dot(frames.alpha1[r]), frames.alpha1[q].dot(frames.alpha2[r]));
  return std::norm(z) > 1e-12f ? unit(z) : Complex(1.f, 0.f);
}

/**
 * The curvature field of a dense cloud measured on an even sample: every step-th valid row along
 * the spatial order (so about max_points of them), with frames copied from the rows and a k-NN
 * of its own as wide as the rows'; each row then takes the field of its nearest sample point
 * (found among its own neighbours, nearest first, or else by a kd-tree over the sample), projected
 * onto its tangent plane, with the sample's curvatures (negated where the normals disagree).
 */
void
sampledCurvatureField(const PointRows& points,
                      const NeighbourTable& neighbours,
                      LocalFrames& frames,
                      const FieldParams& params,
                      std::size_t valid,
                      int threads)
{
  const std::size_t rows = frames.size();
  const std::size_t step = (valid + params.max_points - 1) / params.max_points;
  std::vector<index_t> sample_of(rows, -1); // a row's index in the sample, or -1
  std::vector<index_t> row_of;              // a sample point's row
  for (std::size_t r = 0, seen = 0; r < rows; ++r)
    if (frames.valid[r] && seen++ % step == 0) {
      sample_of[r] = static_cast<index_t>(row_of.size());
      row_of.push_back(static_cast<index_t>(r));
    }
  const std::size_t m = row_of.size();
  PointRows sub_points;
  sub_points.xyz.resize(m);
  sub_points.finite.assign(m, 1);
  LocalFrames sub;
  sub.resize(m);
  for (std::size_t i = 0; i < m; ++i) {
    const index_t r = row_of[i];
    sub_points.xyz[i] = points.xyz[r];
    sub.alpha1[i] = frames.alpha1[r];
    sub.alpha2[i] = frames.alpha2[r];
    sub.alpha3[i] = frames.alpha3[r];
    sub.scale[i] = frames.scale[r];
    sub.curvature[i] = frames.curvature[r];
    sub.valid[i] = 1;
    sub.oriented[i] = frames.oriented[r];
  }
  std::size_t wide = 0;
  for (std::size_t r = 0; r < rows; ++r)
    wide = std::max(wide, neighbours.count(r));
  const NeighbourTable sub_neighbours = searchNeighbours(
    sub_points, NeighbourQuery{ static_cast<int>(std::max<std::size_t>(wide, 6)), 0.0 }, threads);
  FieldParams whole = params;
  whole.max_points = 0;
  estimateDirectionField(sub_points,
                         sub_neighbours,
                         sub,
                         DirectionField::curvature,
                         whole,
                         nullptr,
                         static_cast<thread_count>(threads));

  // Each row's nearest sample point: among its neighbours (nearest first) where one is there,
  // else from a kd-tree over the sample.
  std::vector<index_t> nearest(rows, -1);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(rows); ++r) {
    if (!frames.valid[r])
      continue;
    if (sample_of[r] >= 0) {
      nearest[r] = sample_of[r];
      continue;
    }
    for (std::size_t j = neighbours.offsets[r]; j < neighbours.offsets[r + 1]; ++j)
      if (sample_of[neighbours.indices[j]] >= 0) {
        nearest[r] = sample_of[neighbours.indices[j]];
        break;
      }
  }
  std::vector<index_t> missing;
  for (std::size_t r = 0; r < rows; ++r)
    if (frames.valid[r] && nearest[r] < 0)
      missing.push_back(static_cast<index_t>(r));
  if (!missing.empty()) {
    // Eigen's 3-vectors of floats are three floats each, one after the other.
    static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float));
    const FloatPoints<> sample{ sub_points.xyz.data()->data(), sub_points.xyz.size() };
    FloatTree<> tree(3, sample, nanoflann::KDTreeSingleIndexAdaptorParams(16));
    tree.buildIndex();
#pragma omp parallel for num_threads(threads) schedule(static, 256)
    for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(missing.size()); ++i) {
      std::uint32_t idx = 0;
      float d2 = 0.f;
      nanoflann::KNNResultSet<float, std::uint32_t> result(1);
      result.init(&idx, &d2);
      tree.findNeighbors(result, points.xyz[missing[i]].data(), nanoflann::SearchParams());
      nearest[missing[i]] = static_cast<index_t>(idx);
    }
  }

  assignLarge(frames.free_arm, rows, std::uint8_t{ 0 });
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(rows); ++r) {
    if (!frames.valid[r])
      continue;
    const index_t s = nearest[r];
    const Eigen::Vector3f normal = frames.alpha3[r];
    const Eigen::Vector3f along = sub.alpha1[s] - sub.alpha1[s].dot(normal) * normal;
    // The sample's u within 15 degrees of this normal says nothing of this tangent plane: the
    // row keeps its PCA axis, free for Alg. 1 to turn.
    const bool usable = along.norm() >= 0.25f;
    const Eigen::Vector3f u = usable ? along.normalized() : frames.alpha1[r];
    frames.alpha1[r] = u;
    frames.alpha2[r] = normal.cross(u);
    frames.free_arm[r] = usable ? sub.free_arm[s] : 1;
    const float sign = sub.alpha3[s].dot(normal) < 0.f ? -1.f : 1.f;
    frames.k1[r] = sign * sub.k1[s];
    frames.k2[r] = sign * sub.k2[s];
  }
  frames.field = true;
}

/** Row r's neighbours that a pass over at most `wanted` of them reads. */
std::size_t
edgeCount(const NeighbourTable& neighbours, std::ptrdiff_t r, int wanted)
{
  return std::min<std::size_t>(neighbours.offsets[r + 1] - neighbours.offsets[r],
                               static_cast<std::size_t>(wanted));
}

/**
 * A field before smoothing. Everything lives in each row's PCA basis (alpha1, alpha2) as complex
 * numbers: a direction at angle phi is exp(i phi); a line (u ~ -u) exp(2i phi); a cross
 * (u ~ v ~ -u ~ -v) exp(4i phi). A curvature tensor is its mean curvature h = (k_a + k_b) / 2 and
 * its deviator D = (k_a - k_b) / 2 exp(2i theta_a) (k_a >= k_b, theta_a the direction of k_a).
 * Per-point buffers sized as the other stages' (detail/large_buffers.h). The field's
 * design: docs/design.md, "Direction fields".
 */
struct RawField
{
  std::vector<float> h;
  std::vector<Complex> dev, cross_raw, line_raw; // raw: weighted by confidence
  std::vector<std::uint8_t> measured;
};

/** Each row's curvature tensor (the curvature field) or given direction (the input field). */
RawField
measureField(const PointRows& points,
             const NeighbourTable& neighbours,
             const LocalFrames& frames,
             DirectionField field,
             const std::vector<Eigen::Vector3f>* directions,
             int threads)
{
  const std::size_t rows = frames.size();
  const auto n = static_cast<std::ptrdiff_t>(rows);
  RawField raw;
  std::vector<float>& h = raw.h;
  std::vector<Complex>& dev = raw.dev;
  std::vector<Complex>& cross_raw = raw.cross_raw;
  std::vector<Complex>& line_raw = raw.line_raw;
  std::vector<std::uint8_t>& measured = raw.measured;
  assignLarge(h, rows, 0.f);
  assignLarge(dev, rows, Complex(0.f, 0.f));
  assignLarge(cross_raw, rows, Complex(0.f, 0.f));
  assignLarge(line_raw, rows, Complex(0.f, 0.f));
  assignLarge(measured, rows, std::uint8_t{ 0 });
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1024)
  for (std::ptrdiff_t r = 0; r < n; ++r) {
    if (!frames.valid[r])
      continue;
    if (field == DirectionField::curvature) {
      const Tensor c = curvatureAt(r, points, neighbours, frames);
      if (!c.ok)
        continue;
      h[r] = c.h;
      dev[r] = c.dev;
      measured[r] = 1;
      continue;
    }
    const Eigen::Vector3f& given = (*directions)[r];
    const Eigen::Vector3f& normal = frames.alpha3[r];
    if (!given.allFinite())
      continue;
    const float length = given.norm();
    const Eigen::Vector3f tangent = given - given.dot(normal) * normal;
    // Within about 15 degrees of the normal a direction says little about the tangent plane.
    if (!(length > 0.f) || !(tangent.norm() >= 0.25f * length))
      continue;
    const Complex e = unit(Complex(tangent.dot(frames.alpha1[r]), tangent.dot(frames.alpha2[r])));
    line_raw[r] = e * e;
    cross_raw[r] = line_raw[r] * line_raw[r];
    measured[r] = 1;
  }
  return raw;
}

/** Neighbours a point's mirrored bits cover (one word a point), and the sweeps at most read. */
constexpr std::size_t max_reach = 32;

/**
 * Which of a point's first 32 neighbours has its normal the other way (its basis mirrored, its
 * curvatures negated): a bit each, one word a point; both smoothings read it.
 */
std::vector<std::uint32_t>
mirroredNeighbours(const NeighbourTable& neighbours, const LocalFrames& frames, int threads)
{
  const auto n = static_cast<std::ptrdiff_t>(frames.size());
  std::vector<std::uint32_t> mirrored;
  assignLarge(mirrored, frames.size(), std::uint32_t{ 0 });
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t r = 0; r < n; ++r) {
    const std::size_t first = neighbours.offsets[r];
    const std::size_t m = std::min(neighbours.offsets[r + 1] - first, max_reach);
    const Eigen::Vector3f normal = frames.alpha3[r];
    std::uint32_t bits = 0;
    for (std::size_t j = 0; j < m; ++j)
      bits |=
        static_cast<std::uint32_t>(frames.alpha3[neighbours.indices[first + j]].dot(normal) < 0.f)
        << j;
    mirrored[r] = bits;
  }
  return mirrored;
}

/** A curvature tensor in 3D (k_a e_a e_a^T + k_b e_b e_b^T): xx xy xz yy yz zz. */
using Sym = Eigen::Matrix<float, 6, 1>;

/** Row r's tensor (h, D in its basis) as a Sym. */
Sym
toSym(const LocalFrames& frames, std::ptrdiff_t r, float hh, Complex d)
{
  const Eigen::Vector3f& t = frames.alpha1[r];
  const Eigen::Vector3f& b = frames.alpha2[r];
  const float m00 = hh + d.real(), m01 = d.imag(), m11 = hh - d.real();
  // m00 t t^T + m01 (t b^T + b t^T) + m11 b b^T, its six distinct entries.
  const Eigen::Vector3f p = m00 * t + m01 * b, q = m01 * t + m11 * b;
  Sym out;
  out << p[0] * t[0] + q[0] * b[0], p[1] * t[0] + q[1] * b[0], p[2] * t[0] + q[2] * b[0],
    p[1] * t[1] + q[1] * b[1], p[2] * t[1] + q[2] * b[1], p[2] * t[2] + q[2] * b[2];
  return out;
}

/**
 * Curvature: the tensors averaged over the neighbours in Jacobi sweeps (each reads the last
 * sweep's only, so the result is the same for any thread count). A raw fit is noisy at the wide
 * neighbourhood's scale; an average of tensors, unlike one of directions, also gives the
 * curvatures. The confidence of a direction is then the spread of the mean curvatures against the
 * standard error of the mean. Summed as 3D tensors (Sym), so that a neighbour costs six additions,
 * not a change of basis; the sum is projected onto the row's plane once.
 */
struct TensorAverage
{
  TensorAverage(const NeighbourTable& neighbours_in,
                const LocalFrames& frames_in,
                const FieldParams& params_in,
                const std::vector<std::uint32_t>& mirrored_in,
                int threads_in,
                RawField& raw_in)
    : neighbours(neighbours_in)
    , frames(frames_in)
    , params(params_in)
    , mirrored(mirrored_in)
    , threads(threads_in)
    , raw(raw_in)
    , rows(frames_in.size())
    , n(static_cast<std::ptrdiff_t>(rows))
  {
  }

  const NeighbourTable& neighbours;
  const LocalFrames& frames;
  const FieldParams& params;
  const std::vector<std::uint32_t>& mirrored;
  int threads;
  RawField& raw;
  std::size_t rows;
  std::ptrdiff_t n;
  std::vector<Sym> tensor, next;
  std::vector<float> norm2, error;
  std::size_t tensor_reach = 0;
  std::vector<std::uint8_t> measured_count;

  /** The averaged tensors into raw.h and raw.dev, then cross_raw and line_raw from them. */
  void run()
  {
    start();
    runSweeps();
    confidence();
  }

  /**
   * The fits as 3D tensors with their norms, and how many of a point's neighbours are measured
   * (the others' tensors stay zero and add nothing), the point itself counted.
   */
  void start()
  {
    const std::vector<float>& h = raw.h;
    const std::vector<Complex>& dev = raw.dev;
    const std::vector<std::uint8_t>& measured = raw.measured;
    assignLarge(tensor, rows, Sym::Zero());
    resizeLarge(next, rows);
    assignLarge(norm2, rows, 0.f);
    assignLarge(error, rows, 0.f);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
    for (std::ptrdiff_t r = 0; r < n; ++r)
      if (measured[r]) {
        tensor[r] = toSym(frames, r, h[r], dev[r]);
        norm2[r] = 2.f * (h[r] * h[r] + std::norm(dev[r])); // |M|^2 of its 2 x 2 form
      }
    tensor_reach = std::min<std::size_t>(
      max_reach, static_cast<std::size_t>(std::max(0, params.tensor_neighbours)));
    assignLarge(measured_count, rows, std::uint8_t{ 1 });
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
    for (std::ptrdiff_t r = 0; r < n; ++r) {
      const std::size_t first = neighbours.offsets[r];
      const std::size_t m =
        std::min(edgeCount(neighbours, r, params.tensor_neighbours), tensor_reach);
      for (std::size_t j = 0; j < m; ++j)
        measured_count[r] += measured[neighbours.indices[first + j]];
    }
  }

  /** The Jacobi sweeps; the last one also measures each row's standard error. */
  void runSweeps()
  {
    std::vector<float>& h = raw.h;
    std::vector<Complex>& dev = raw.dev;
    const std::vector<std::uint8_t>& measured = raw.measured;
    const int sweeps = params.tensor_sweeps;
    for (int sweep = 0; sweep < sweeps; ++sweep) {
      const bool last = sweep + 1 == sweeps;
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
      for (std::ptrdiff_t r = 0; r < n; ++r) {
        if (!measured[r]) {
          next[r] = tensor[r];
          continue;
        }
        Sym sum = tensor[r];
        const std::size_t first = neighbours.offsets[r];
        const std::size_t m =
          std::min(edgeCount(neighbours, r, params.tensor_neighbours), tensor_reach);
        for (std::size_t j = 0; j < m; ++j) {
          const index_t q = neighbours.indices[first + j];
          // Curvatures are signed against the normal: a neighbour whose normal points the other
          // way counts negated (by a factor, not a branch: PCA normals flip at random, so a
          // branch would be mispredicted half the time).
          const float sign = 1.f - 2.f * static_cast<float>(mirrored[r] >> j & 1u);
          sum += sign * tensor[q];
        }
        float sum_sq = 0.f; // the spread about the mean, on the last sweep
        if (last) {
          sum_sq = norm2[r];
          for (std::size_t j = 0; j < m; ++j)
            sum_sq += norm2[neighbours.indices[first + j]];
        }
        const float inv = 1.f / static_cast<float>(measured_count[r]);
        sum *= inv;
        // Onto the row's plane, in its basis.
        const Eigen::Vector3f& t = frames.alpha1[r];
        const Eigen::Vector3f& b = frames.alpha2[r];
        const Eigen::Vector3f st(sum[0] * t[0] + sum[1] * t[1] + sum[2] * t[2],
                                 sum[1] * t[0] + sum[3] * t[1] + sum[4] * t[2],
                                 sum[2] * t[0] + sum[4] * t[1] + sum[5] * t[2]);
        const Eigen::Vector3f sb(sum[0] * b[0] + sum[1] * b[1] + sum[2] * b[2],
                                 sum[1] * b[0] + sum[3] * b[1] + sum[4] * b[2],
                                 sum[2] * b[0] + sum[4] * b[1] + sum[5] * b[2]);
        const float m00 = t.dot(st), m01 = t.dot(sb), m11 = b.dot(sb);
        h[r] = 0.5f * (m00 + m11);
        dev[r] = Complex(0.5f * (m00 - m11), m01);
        next[r] = toSym(frames, r, h[r], dev[r]);
        if (last) {
          const float mean2 = 2.f * (h[r] * h[r] + std::norm(dev[r]));
          error[r] = std::sqrt(std::max(0.f, sum_sq * inv - mean2) * inv);
        }
      }
      tensor.swap(next);
      if (sweep + 2 == sweeps) // the norms the last sweep's spread needs
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
        for (std::ptrdiff_t r = 0; r < n; ++r)
          if (measured[r])
            norm2[r] = 2.f * (h[r] * h[r] + std::norm(dev[r]));
    }
  }

  /** Each measured row's cross and line, weighted by how far they stand out of the noise. */
  void confidence()
  {
    const std::vector<float>& h = raw.h;
    const std::vector<Complex>& dev = raw.dev;
    const std::vector<std::uint8_t>& measured = raw.measured;
    std::vector<Complex>& cross_raw = raw.cross_raw;
    std::vector<Complex>& line_raw = raw.line_raw;
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
    for (std::ptrdiff_t r = 0; r < n; ++r) {
      if (!measured[r])
        continue;
      const float dev_abs = std::sqrt(std::norm(dev[r]));
      const float spread = 2.f * dev_abs;
      const float faked = params.noise_factor * error[r] + 1e-20f;
      // The cross is measured where k_a and k_b differ; which of its arms is the larger in
      // magnitude, where |k_a| and |k_b| differ (by 2 min(|h|, |D|)).
      const float confidence = spread / (spread + faked);
      const float label = 2.f * std::min(std::abs(h[r]), dev_abs);
      const float label_confidence = label / (label + faked);
      const Complex a = unit(dev[r]); // exp(2i theta_a)
      cross_raw[r] = confidence * a * a;
      // The larger magnitude: k_a where h >= 0, else k_b (theta_a + 90 degrees: -a).
      line_raw[r] = label_confidence * (h[r] >= 0.f ? a : -a);
    }
  }
};

/** The cross field and the line field of u, smoothed together (smoothField). */
struct SmoothField
{
  std::vector<Complex> cross, line;
  std::vector<float> coherence; ///< of the line field, 0 to 1
};

/**
 * Each neighbour's turn, squared (a line's transport; a cross's is its square), kept for the
 * sweeps: 8 bytes an edge, zero for an invalid neighbour; and each row's count of valid ones.
 */
void
neighbourTurns(const NeighbourTable& neighbours,
               const LocalFrames& frames,
               const FieldParams& params,
               std::size_t reach,
               int threads,
               std::vector<Complex>& turn2,
               std::vector<std::uint8_t>& valid_count)
{
  const auto n = static_cast<std::ptrdiff_t>(frames.size());
  resizeLarge(turn2, frames.size() * reach);
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t r = 0; r < n; ++r) {
    Complex* t2 = turn2.data() + static_cast<std::size_t>(r) * reach;
    std::fill(t2, t2 + reach, Complex(0.f, 0.f));
    if (!frames.valid[r])
      continue;
    const std::size_t first = neighbours.offsets[r];
    const std::size_t m = std::min(edgeCount(neighbours, r, params.smoothing_neighbours), reach);
    for (std::size_t j = 0; j < m; ++j) {
      const index_t q = neighbours.indices[first + j];
      if (!frames.valid[q])
        continue;
      const Complex turn = turnBetween(r, q, frames);
      t2[j] = turn * turn;
      ++valid_count[r];
    }
  }
}

/**
 * The cross field and the line field of u smoothed together, Jacobi sweeps: each row averages
 * its nearest neighbours' and adds its own raw value with the data weight.
 */
SmoothField
smoothField(const NeighbourTable& neighbours,
            const LocalFrames& frames,
            const FieldParams& params,
            const std::vector<std::uint32_t>& mirrored,
            const RawField& raw,
            int threads)
{
  const std::size_t rows = frames.size();
  const auto n = static_cast<std::ptrdiff_t>(rows);
  const std::vector<Complex>& cross_raw = raw.cross_raw;
  const std::vector<Complex>& line_raw = raw.line_raw;
  const std::vector<std::uint8_t>& measured = raw.measured;
  SmoothField out;
  std::vector<Complex>& cross = out.cross;
  std::vector<Complex>& line = out.line;
  std::vector<float>& coherence = out.coherence;
  std::vector<Complex> cross_next, line_next;
  resizeLarge(cross, rows);
  resizeLarge(line, rows);
  resizeLarge(cross_next, rows);
  resizeLarge(line_next, rows);
  assignLarge(coherence, rows, 0.f);
  for (std::ptrdiff_t r = 0; r < n; ++r) {
    cross[r] = measured[r] ? unit(cross_raw[r]) : Complex(1.f, 0.f);
    line[r] = unit(line_raw[r]);
  }
  const std::size_t reach = std::min<std::size_t>(
    max_reach, static_cast<std::size_t>(std::max(0, params.smoothing_neighbours)));
  std::vector<Complex> turn2;
  std::vector<std::uint8_t> valid_count;
  assignLarge(valid_count, rows, std::uint8_t{ 0 });
  if (params.smoothing_iterations > 0)
    neighbourTurns(neighbours, frames, params, reach, threads, turn2, valid_count);
  const float w = params.data_weight;
  for (int sweep = 0; sweep < params.smoothing_iterations; ++sweep) {
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
    for (std::ptrdiff_t r = 0; r < n; ++r) {
      cross_next[r] = cross[r];
      line_next[r] = line[r];
      if (!frames.valid[r])
        continue;
      Complex sum_c(0.f, 0.f), sum_l(0.f, 0.f);
      const std::size_t first = neighbours.offsets[r];
      const std::size_t m = std::min(edgeCount(neighbours, r, params.smoothing_neighbours), reach);
      const Complex* t2 = turn2.data() + static_cast<std::size_t>(r) * reach;
      for (std::size_t j = 0; j < m; ++j) {
        const index_t q = neighbours.indices[first + j];
        // A mirrored neighbour's angles count conjugated (by a factor, not a branch, as in the
        // tensors' sweeps).
        const float sign = 1.f - 2.f * static_cast<float>(mirrored[r] >> j & 1u);
        sum_c += t2[j] * t2[j] * Complex(cross[q].real(), sign * cross[q].imag());
        sum_l += t2[j] * Complex(line[q].real(), sign * line[q].imag());
      }
      if (valid_count[r] > 0) {
        const float inv = 1.f / static_cast<float>(valid_count[r]);
        sum_c *= inv;
        sum_l *= inv;
      }
      sum_c += w * cross_raw[r];
      sum_l += w * line_raw[r];
      if (std::norm(sum_c) > 1e-20f)
        cross_next[r] = unit(sum_c);
      line_next[r] = unit(sum_l);
      if (sweep + 1 == params.smoothing_iterations)
        coherence[r] = std::sqrt(std::norm(sum_l)) / (1.f + w);
    }
    cross.swap(cross_next);
    line.swap(line_next);
  }
  if (params.smoothing_iterations == 0)
    for (std::ptrdiff_t r = 0; r < n; ++r)
      coherence[r] = std::sqrt(std::norm(line_raw[r]));
  return out;
}

/**
 * u: the arm of the cross nearest the line field where that is coherent; elsewhere any arm, free
 * for Alg. 1 to choose. With the curvature field, k1 and k2 along u and v.
 */
void
chooseArms(const RawField& raw,
           const SmoothField& smooth,
           DirectionField field,
           int threads,
           LocalFrames& frames)
{
  const std::size_t rows = frames.size();
  const auto n = static_cast<std::ptrdiff_t>(rows);
  const std::vector<float>& h = raw.h;
  const std::vector<Complex>& dev = raw.dev;
  const std::vector<std::uint8_t>& measured = raw.measured;
  const std::vector<Complex>& cross = smooth.cross;
  const std::vector<Complex>& line = smooth.line;
  const std::vector<float>& coherence = smooth.coherence;
  assignLarge(frames.free_arm, rows, std::uint8_t{ 0 });
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
  for (std::ptrdiff_t r = 0; r < n; ++r) {
    if (!frames.valid[r])
      continue;
    const Eigen::Vector3f t = frames.alpha1[r], b = frames.alpha2[r], normal = frames.alpha3[r];
    float theta = 0.25f * std::arg(cross[r]);
    if (coherence[r] >= 0.5f) {
      // Of the arms theta and theta + 90 degrees (as lines), the one nearer the line field's.
      const Complex arm = std::polar(1.f, 2.f * theta);
      if (std::real(arm * std::conj(line[r])) < 0.f)
        theta += 0.5f * float(M_PI);
    }
    else
      frames.free_arm[r] = 1;
    const Eigen::Vector3f u = (std::cos(theta) * t + std::sin(theta) * b).normalized();
    frames.alpha1[r] = u;
    frames.alpha2[r] = normal.cross(u);
    if (field == DirectionField::curvature && measured[r]) {
      // Euler: k(phi) = h + |D| cos 2(phi - theta_a) = h + Re(D exp(-2i phi)).
      const float along = std::real(dev[r] * std::polar(1.f, -2.f * theta));
      frames.k1[r] = h[r] + along;
      frames.k2[r] = h[r] - along;
    }
  }
}

} // namespace

void
estimateDirectionField(const PointRows& points,
                       const NeighbourTable& neighbours,
                       LocalFrames& frames,
                       DirectionField field,
                       const FieldParams& params,
                       const std::vector<Eigen::Vector3f>* directions,
                       thread_count threads_asked)
{
  if (field == DirectionField::paper)
    return;
  if (field == DirectionField::input && (!directions || directions->size() != frames.size()))
    throwInvalidInput("the input direction field needs one direction per point.");
  const int threads = resolveThreadCount(threads_asked);
  if (field == DirectionField::curvature && params.max_points > 0) {
    std::size_t valid = 0;
    for (const std::uint8_t v : frames.valid)
      valid += v;
    if (valid > params.max_points) {
      sampledCurvatureField(points, neighbours, frames, params, valid, threads);
      return;
    }
  }
  RawField raw = measureField(points, neighbours, frames, field, directions, threads);
  const std::vector<std::uint32_t> mirrored = mirroredNeighbours(neighbours, frames, threads);
  if (field == DirectionField::curvature)
    TensorAverage(neighbours, frames, params, mirrored, threads, raw).run();
  const SmoothField smooth = smoothField(neighbours, frames, params, mirrored, raw, threads);
  chooseArms(raw, smooth, field, threads, frames);
  frames.field = true;
}

} // namespace detail
} // namespace pcl_ribbons
