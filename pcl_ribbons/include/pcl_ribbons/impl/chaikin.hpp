/**
 * \file impl/chaikin.hpp
 * \brief The templates of ribbon_decimator.h: Chaikin subdivision, its reverse and the exact
 * reconstruction (§5.3; the reverse filters of Bartels and Samavati, the paper's [3]).
 */
#pragma once

#include <cstddef>
#include <vector>

namespace pcl_ribbons {

template<typename T>
std::vector<T>
chaikinSubdivide(const std::vector<T>& c)
{
  const std::size_t n = c.size();
  if (n < 3)
    detail::throwShortCurve(n, "chaikinSubdivide needs at least 3 points");
  std::vector<T> f(2 * n - 2);
  const std::size_t N = f.size();
  f[0] = c[0];
  f[1] = 0.5f * (c[0] + c[1]);
  for (std::size_t i = 1; i + 2 < n; ++i) {
    f[2 * i] = 0.75f * c[i] + 0.25f * c[i + 1];
    f[2 * i + 1] = 0.25f * c[i] + 0.75f * c[i + 1];
  }
  f[N - 2] = 0.5f * (c[n - 2] + c[n - 1]);
  f[N - 1] = c[n - 1];
  return f;
}

template<typename T>
void
chaikinReverse(const std::vector<T>& f, std::vector<T>& c, std::vector<T>& d)
{
  chaikinReverse(f.data(), f.size(), c, d);
}

namespace detail {

/** The coarse points of chaikinReverse (N checked by the caller). */
template<typename T>
void
chaikinCoarse(const T* f, std::size_t N, std::vector<T>& c)
{
  const std::size_t n = N / 2 + 1;
  c.resize(n);
  c[0] = f[0];
  c[1] = -0.5f * f[0] + f[1] + 0.75f * f[2] - 0.25f * f[3];
  for (std::size_t j = 2; j + 3 <= n; ++j)
    c[j] = -0.25f * f[2 * j - 2] + 0.75f * f[2 * j - 1] + 0.75f * f[2 * j] - 0.25f * f[2 * j + 1];
  c[n - 2] = -0.25f * f[N - 4] + 0.75f * f[N - 3] + f[N - 2] - 0.5f * f[N - 1];
  c[n - 1] = f[N - 1];
}

} // namespace detail

template<typename T>
void
chaikinReverse(const T* f, std::size_t N, std::vector<T>& c, std::vector<T>& d)
{
  if (f == nullptr || N % 2 != 0 || N < 6)
    detail::throwShortCurve(N, "chaikinReverse needs an even number of points, at least 6");
  const std::size_t n = N / 2 + 1;
  detail::chaikinCoarse(f, N, c);
  d.resize(n - 2);
  d[0] = -0.5f * f[0] + f[1] - 0.75f * f[2] + 0.25f * f[3];
  for (std::size_t k = 1; k + 4 <= n; ++k)
    d[k] = 0.25f * f[2 * k] - 0.75f * f[2 * k + 1] + 0.75f * f[2 * k + 2] - 0.25f * f[2 * k + 3];
  d[n - 3] = 0.25f * f[N - 4] - 0.75f * f[N - 3] + f[N - 2] - 0.5f * f[N - 1];
}

template<typename T>
void
chaikinReverseByRule(const std::vector<T>& f, std::vector<T>& c)
{
  const DecimationRule rule = decimationRule(f.size());
  if (rule == DecimationRule::unchanged) {
    c = f;
    return;
  }
  detail::chaikinCoarse(f.data(), rule == DecimationRule::even ? f.size() : f.size() - 1, c);
  if (rule == DecimationRule::odd_last_kept)
    c.push_back(f.back());
}

template<typename T>
void
chaikinReverseByRule(const std::vector<T>& f, std::vector<T>& c, std::vector<T>& d)
{
  const DecimationRule rule = decimationRule(f.size());
  d.clear();
  if (rule == DecimationRule::unchanged) {
    c = f;
    return;
  }
  const std::size_t n = rule == DecimationRule::even ? f.size() : f.size() - 1;
  chaikinReverse(f.data(), n, c, d);
  if (rule == DecimationRule::odd_last_kept)
    c.push_back(f.back());
}

template<typename T>
std::vector<T>
chaikinReconstruct(const std::vector<T>& c, const std::vector<T>& d)
{
  // f = (subdivision of c) + (the detail basis weighted by d): each detail's fine-level shape is
  // the column of the inverse of [reverse; details] that the tests check.
  if (c.size() < 4 || d.size() + 2 != c.size())
    detail::throwShortCurve(
      c.size(), "chaikinReconstruct needs at least 4 coarse points and 2 fewer details");
  std::vector<T> f = chaikinSubdivide(c);
  const std::size_t n = c.size(), N = f.size();
  f[1] += 0.5f * d[0];
  f[2] += -0.75f * d[0];
  f[3] += -0.25f * d[0];
  for (std::size_t k = 1; k + 4 <= n; ++k) {
    f[2 * k] += -0.25f * d[k];
    f[2 * k + 1] += -0.75f * d[k];
    f[2 * k + 2] += 0.75f * d[k];
    f[2 * k + 3] += 0.25f * d[k];
  }
  f[N - 2] += 0.5f * d[n - 3];
  f[N - 3] += -0.75f * d[n - 3];
  f[N - 4] += -0.25f * d[n - 3];
  return f;
}

} // namespace pcl_ribbons
