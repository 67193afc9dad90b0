// The numbers by which ribbons are judged: lengths, steps over H_p, turning and u/v crossing
// angles, and the float step against the spacing.
#include <pcl_ribbons/ribbon_statistics.h>
#include <pcl_ribbons/detail/large_buffers.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace pcl_ribbons {

namespace {

/** Where the q-quantile of n values lies once they are sorted. */
std::size_t
quantileAt(std::size_t n, double q)
{
  return static_cast<std::size_t>(q * static_cast<double>(n - 1) + 0.5);
}

/**
 * The q-quantile of the n values from `values` (reordered). Those before `from` must lie at or
 * below every one after it, as a quantile's selection leaves them, and the q-quantile's place at
 * or after it: only the rest is looked at.
 */
double
quantile(float* values, std::size_t n, double q, std::size_t from = 0)
{
  if (n == 0)
    return 0.0;
  const std::size_t k = quantileAt(n, q);
  std::nth_element(values + from, values + k, values + n);
  return values[k];
}

/** Unit tangent of a ribbon at position i: central difference, one-sided at the ends. */
bool
tangentAt(const RibbonView& r, std::size_t i, const RibbonGraph& g, Eigen::Vector3f& t)
{
  if (r.size() < 2)
    return false;
  const std::size_t a = i == 0 ? 0 : i - 1;
  const std::size_t b = i + 1 == r.size() ? i : i + 1;
  t = g.xyz[r[b]] - g.xyz[r[a]];
  const float len = t.norm();
  if (!(len > 0.f))
    return false;
  t /= len;
  return true;
}

} // namespace

using detail::statistics_chunk;

namespace detail {

void
RibbonSums::add(const RibbonSums& later)
{
  ribbons += later.ribbons;
  points += later.points;
  singletons += later.singletons;
  turns += later.turns;
  sum_sq += later.sum_sq;
  turning += later.turning;
}

RibbonStatistics
RibbonSums::figures(float* steps, std::size_t count) const
{
  RibbonStatistics s;
  s.ribbons = ribbons;
  s.points = points;
  if (ribbons > 0) {
    s.mean_length = static_cast<double>(points) / static_cast<double>(ribbons);
    s.weighted_mean_length = sum_sq / static_cast<double>(points);
    s.singleton_fraction = static_cast<double>(singletons) / static_cast<double>(points);
  }
  // The 95th percentile lies above the median: its selection looks above the median only.
  s.step_over_h_median = quantile(steps, count, 0.5);
  s.step_over_h_p95 = count == 0 ? 0.0 : quantile(steps, count, 0.95, quantileAt(count, 0.5));
  s.turning_angle_deg_mean = turns > 0 ? turning / static_cast<double>(turns) * 180.0 / M_PI : 0.0;
  return s;
}

} // namespace detail

RibbonStatistics
computeRibbonStatistics(const RibbonSet& set, const RibbonGraph& g, thread_count threads)
{
  g.checkSet(set);
  const std::size_t chunks = (set.size() + statistics_chunk - 1) / statistics_chunk;
  std::vector<detail::RibbonSums> sums(chunks);
  // Ribbon r's steps in its own slots from first_step[r] (one fewer than its points, none for an
  // empty one), each written by its ribbon's thread; NaN where a step is not taken.
  std::vector<std::size_t> first_step(set.size() + 1, 0);
  for (std::size_t r = 0; r < set.size(); ++r)
    first_step[r + 1] = first_step[r] + std::max<std::size_t>(set[r].size(), 1) - 1;
  detail::UninitialisedVector<float> steps(first_step.back());
#pragma omp parallel for num_threads(resolveThreadCount(threads)) schedule(dynamic, 1)
  for (std::ptrdiff_t c = 0; c < static_cast<std::ptrdiff_t>(chunks); ++c) {
    const std::size_t first = static_cast<std::size_t>(c) * statistics_chunk;
    for (std::size_t r = first; r < std::min(set.size(), first + statistics_chunk); ++r) {
      float* step = steps.data() + first_step[r];
      sums[static_cast<std::size_t>(c)].add(
        set[r], g, [step](std::size_t i, float s) { step[i] = s; });
    }
  }
  detail::RibbonSums all;
  for (const detail::RibbonSums& chunk : sums)
    all.add(chunk);
  steps.erase(std::remove_if(steps.begin(), steps.end(), [](float x) { return std::isnan(x); }),
              steps.end());
  return all.figures(steps.data(), steps.size());
}

double
meanUVAbsCos(const RibbonSet& u, const RibbonSet& v, const RibbonGraph& g, thread_count threads)
{
  g.checkSet(u);
  g.checkSet(v);
  const std::size_t chunks = (g.size() + statistics_chunk - 1) / statistics_chunk;
  std::vector<std::pair<double, std::size_t>> sums(chunks, { 0.0, 0 });
#pragma omp parallel for num_threads(resolveThreadCount(threads)) schedule(static, 16)
  for (std::ptrdiff_t c = 0; c < static_cast<std::ptrdiff_t>(chunks); ++c) {
    auto& [sum, n] = sums[static_cast<std::size_t>(c)];
    const std::size_t first = static_cast<std::size_t>(c) * statistics_chunk;
    for (std::size_t p = first; p < std::min(g.size(), first + statistics_chunk); ++p) {
      if (p >= u.ribbon_of.size() || p >= v.ribbon_of.size() || u.ribbon_of[p] < 0 ||
          v.ribbon_of[p] < 0)
        continue;
      Eigen::Vector3f tu, tv;
      if (!tangentAt(u[u.ribbon_of[p]], u.position_of[p], g, tu) ||
          !tangentAt(v[v.ribbon_of[p]], v.position_of[p], g, tv))
        continue;
      sum += std::abs(tu.dot(tv));
      ++n;
    }
  }
  double sum = 0.0;
  std::size_t n = 0;
  for (const auto& [chunk_sum, chunk_n] : sums) {
    sum += chunk_sum;
    n += chunk_n;
  }
  return n > 0 ? sum / static_cast<double>(n) : 0.0;
}

double
floatStepOverSpacing(float largest_abs_coordinate, std::vector<float> spacings)
{
  spacings.erase(std::remove_if(spacings.begin(),
                                spacings.end(),
                                [](float h) { return !(std::isfinite(h) && h > 0.f); }),
                 spacings.end());
  const float m = std::abs(largest_abs_coordinate);
  if (spacings.empty() || !std::isfinite(m))
    return 0.0;
  const double step =
    static_cast<double>(std::nextafter(m, std::numeric_limits<float>::infinity())) - m;
  return step / quantile(spacings.data(), spacings.size(), 0.5);
}

double
floatStepOverSpacing(const RibbonGraph& graph)
{
  // The largest coordinate of every node, the median spacing of at most 65,536 of them.
  float largest = 0.f;
  for (std::size_t p = 0; p < graph.size(); ++p)
    if (graph.valid[p])
      largest = std::max(largest, graph.xyz[p].cwiseAbs().maxCoeff());
  const std::size_t stride = std::max<std::size_t>(1, graph.size() / 65536);
  std::vector<float> spacings;
  for (std::size_t p = 0; p < graph.size(); p += stride)
    if (graph.valid[p])
      spacings.push_back(graph.scale[p]);
  return floatStepOverSpacing(largest, std::move(spacings));
}

} // namespace pcl_ribbons
