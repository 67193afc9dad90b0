// RibbonDecimator: level of detail by reverse Chaikin subdivision along each ribbon (§5.3).
#include <pcl_ribbons/ribbon_decimator.h>

#include <algorithm>
#include <limits>
#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Geometry>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/errors.h>

#include "estimation/stages.h"

namespace pcl_ribbons {

using detail::reserveLarge;
using detail::resizeLarge;

namespace detail {

void
throwShortCurve(std::size_t n, const char* what)
{
  throw InvalidInputError(std::string(what) + ": got " + std::to_string(n) + " points.");
}

} // namespace detail

DecimationRule
decimationRule(std::size_t length, std::size_t* coarse_length)
{
  DecimationRule rule = DecimationRule::unchanged;
  std::size_t kept = length;
  if (length % 2 == 0 && length >= min_reversible_length) {
    rule = DecimationRule::even;
    kept = length / 2 + 1;
  }
  else if (length % 2 == 1 && length >= min_reversible_length + 1) {
    rule = DecimationRule::odd_last_kept;
    kept = (length - 1) / 2 + 1 + 1;
  }
  if (coarse_length)
    *coarse_length = kept;
  return rule;
}

void
RibbonDecimator::setInput(std::shared_ptr<const RibbonGraph> graph,
                          std::shared_ptr<const RibbonSet> ribbons)
{
  graph_ = std::move(graph);
  ribbons_ = std::move(ribbons);
}

void
RibbonDecimator::checkInput() const
{
  if (!graph_ || !ribbons_)
    throw InvalidInputError(
      "RibbonDecimator::compute: no graph and ribbons were given (setInput).");
  if (levels_ < 1)
    throw InvalidInputError("RibbonDecimator: the number of levels must be at least 1; got " +
                            std::to_string(levels_) + ".");
}

std::vector<DecimationLevel>
RibbonDecimator::compute() const
{
  checkInput();
  std::vector<DecimationLevel> out;
  out.reserve(static_cast<std::size_t>(levels_));
  out.push_back(decimateOnce(*graph_, *ribbons_, threads_));
  for (int l = 1; l < levels_; ++l)
    out.push_back(decimateOnce(out.back().graph, out.back().ribbons, threads_));
  return out;
}

DecimationLevel
RibbonDecimator::computeCoarsest() const
{
  checkInput();
  DecimationLevel level = decimateOnce(*graph_, *ribbons_, threads_);
  for (int l = 1; l < levels_; ++l)
    level = decimateOnce(level.graph, level.ribbons, threads_);
  return level;
}

namespace {

/** Asks for the cache lines of point p of a level (a hint; nothing where the compiler has none). */
inline void
prefetch(const RibbonGraph& level, index_t p)
{
#if defined(__GNUC__)
  __builtin_prefetch(&level.normal[p]);
  __builtin_prefetch(&level.xyz[p]);
#else
  (void)level;
  (void)p;
#endif
}

/**
 * Everything a point carries through a level, in one vector, so that one pass of the filters
 * treats them all with the same weights: position (0-2), normal (3-5), u (6-8), v (9-11) and
 * H_p (12); three floats of padding make it four SIMD registers.
 */
using Attributes = Eigen::Matrix<float, 16, 1>;

/** A ribbon's attributes, the signs of n, u and v made consistent point to point along it. */
void
gather(const RibbonGraph& level, const index_t* pts, std::size_t len, std::vector<Attributes>& a)
{
  a.resize(len);
  // The points of a ribbon lie anywhere in the cloud's order: ask for them a few ahead.
  // How many ahead: chosen as measured: docs/tuning.md.
  constexpr std::size_t ahead = 8;
  for (std::size_t i = 0; i < len; ++i) {
    if (i + ahead < len)
      prefetch(level, pts[i + ahead]);
    const index_t p = pts[i];
    Attributes& x = a[i];
    x.segment<3>(0) = level.xyz[p];
    x.segment<3>(3) = level.normal[p];
    x.segment<3>(6) = level.u[p];
    x.segment<3>(9) = level.v[p];
    x(12) = level.scale[p];
    x.tail<3>().setZero();
    if (i > 0) {
      const Attributes& before = a[i - 1];
      for (const int at : { 3, 6, 9 })
        if (x.segment<3>(at).dot(before.segment<3>(at)) < 0.f)
          x.segment<3>(at) = -x.segment<3>(at);
    }
  }
}

/** What one thread reuses from ribbon to ribbon. */
struct Scratch
{
  std::vector<Attributes> fine, coarse, details;
};

/** Node i of a level from interpolated vectors: unit normal, u made tangent, v = n x u. */
void
orthonormalFrame(const Eigen::Vector3f& n_in,
                 const Eigen::Vector3f& u_in,
                 const Eigen::Vector3f& v_in,
                 float scale,
                 std::uint8_t oriented,
                 RibbonGraph& g,
                 std::size_t i)
{
  Eigen::Vector3f n = n_in.normalized();
  Eigen::Vector3f u = u_in - u_in.dot(n) * n;
  if (u.norm() < 1e-6f)
    u = n.unitOrthogonal();
  u.normalize();
  Eigen::Vector3f v = n.cross(u);
  if (v.dot(v_in) < 0.f)
    v = -v;
  g.normal[i] = n;
  g.u[i] = u;
  g.v[i] = v;
  g.scale[i] = std::abs(scale);
  g.curvature[i] = 0.f;
  // Not filtered: a coarse point's principal curvatures are not its fine points' mean.
  g.k1[i] = g.k2[i] = std::numeric_limits<float>::quiet_NaN();
  g.valid[i] = 1;
  g.oriented[i] = oriented;
}

} // namespace

/** One level of detail (§5.3): each ribbon of the set reversed by its rule into the new graph. */
DecimationLevel
decimateOnce(const RibbonGraph& finer, const RibbonSet& set, thread_count threads_asked)
{
  finer.checkSet(set);
  const int threads = detail::resolveThreadCount(threads_asked);
  const std::size_t count = set.size();
  DecimationLevel out;
  out.rules.resize(count);
  std::vector<std::size_t> point_at(count + 1, 0);
  out.detail_offsets.assign(count + 1, 0);
  for (std::size_t r = 0; r < count; ++r) {
    std::size_t kept = 0;
    out.rules[r] = decimationRule(set[r].size(), &kept);
    point_at[r + 1] = point_at[r] + kept;
    out.detail_offsets[r + 1] =
      out.detail_offsets[r] +
      (out.rules[r] == DecimationRule::unchanged
         ? 0
         : kept - 2 - (out.rules[r] == DecimationRule::odd_last_kept ? 1 : 0));
  }
  const std::size_t m = point_at[count];
  RibbonGraph& g = out.graph;
  g.resizeIdentity(m);
  resizeLarge(out.details, out.detail_offsets[count]);
  // The new set's ribbons are runs of consecutive points: the loop writes its maps too.
  RibbonSet& ribbons = out.ribbons;
  ribbons.direction = set.direction;
  ribbons.offsets = point_at;
  resizeLarge(ribbons.points, m);
  resizeLarge(ribbons.ribbon_of, m);
  resizeLarge(ribbons.position_of, m);

  Scratch scratch;
#pragma omp parallel for num_threads(threads) schedule(dynamic, 64) firstprivate(scratch)
  for (std::ptrdiff_t rs = 0; rs < static_cast<std::ptrdiff_t>(count); ++rs) {
    const auto r = static_cast<std::size_t>(rs);
    const RibbonView rib = set[r];
    if (r + 1 < count) {
      // Ribbons are short: the next one's points are asked for while this one is filtered.
      const RibbonView next = set[r + 1];
      for (std::size_t i = 0; i < std::min<std::size_t>(next.size(), 8); ++i)
        prefetch(finer, next[i]);
    }
    gather(finer, rib.begin(), rib.size(), scratch.fine);
    chaikinReverseByRule(scratch.fine, scratch.coarse, scratch.details);
    const std::vector<Attributes>& k = scratch.coarse;
    const std::uint8_t oriented = finer.oriented[rib[0]];
    const std::size_t base = point_at[r];
    for (std::size_t i = 0; i < k.size(); ++i) {
      g.xyz[base + i] = k[i].segment<3>(0);
      orthonormalFrame(k[i].segment<3>(3),
                       k[i].segment<3>(6),
                       k[i].segment<3>(9),
                       k[i](12),
                       oriented,
                       g,
                       base + i);
      const auto self = static_cast<index_t>(base + i);
      const index_t prev = i > 0 ? self - 1 : self;
      const index_t next = i + 1 < k.size() ? self + 1 : self;
      const bool along_u = set.direction == RibbonDirection::u;
      g.left[base + i] = along_u ? prev : self;
      g.right[base + i] = along_u ? next : self;
      g.up[base + i] = along_u ? self : prev;
      g.down[base + i] = along_u ? self : next;
      ribbons.points[base + i] = self;
      ribbons.ribbon_of[base + i] = static_cast<index_t>(r);
      ribbons.position_of[base + i] = static_cast<index_t>(i);
    }
    const std::vector<Attributes>& details = scratch.details;
    for (std::size_t j = 0; j < details.size(); ++j)
      out.details[out.detail_offsets[r] + j] = details[j].segment<3>(0);
  }
  return out;
}

std::vector<std::vector<Eigen::Vector3f>>
DecimationLevel::reconstructRibbons() const
{
  std::vector<std::vector<Eigen::Vector3f>> fine(ribbons.size());
  for (std::size_t r = 0; r < ribbons.size(); ++r) {
    const RibbonView rib = ribbons[r];
    std::vector<Eigen::Vector3f> c(rib.size());
    for (std::size_t i = 0; i < rib.size(); ++i)
      c[i] = graph.xyz[rib[i]];
    const std::vector<Eigen::Vector3f> d(details.begin() + detail_offsets[r],
                                         details.begin() + detail_offsets[r + 1]);
    switch (rules[r]) {
      case DecimationRule::unchanged:
        fine[r] = c;
        break;
      case DecimationRule::even:
        fine[r] = chaikinReconstruct(c, d);
        break;
      case DecimationRule::odd_last_kept: {
        const Eigen::Vector3f last = c.back();
        c.pop_back();
        fine[r] = chaikinReconstruct(c, d);
        fine[r].push_back(last);
        break;
      }
    }
  }
  return fine;
}

} // namespace pcl_ribbons
