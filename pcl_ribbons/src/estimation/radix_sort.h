// A stable radix sort of keys with values beside them: the spatial order, the grid's cells and
// the tiles' nodes sort points by their Morton keys with it.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include <pcl_ribbons/detail/large_buffers.h>

namespace pcl_ribbons {
namespace detail {

/**
 * key[i] (each below 2^key_bits) sorted with value[i] beside it, stably: equal keys keep their
 * order, as std::stable_sort by key keeps them. Least-significant digit first, `digit_bits` a
 * pass; a pass is skipped where every key has the same digit. The buffers of the passes are first
 * touched on `threads` threads.
 */
template<typename Keys, typename Values>
void
stableRadixSort(Keys& key, Values& value, int key_bits, int digit_bits, int threads = 1)
{
  const std::size_t n = key.size();
  const std::size_t digits = std::size_t{ 1 } << digit_bits;
  const auto mask = static_cast<typename Keys::value_type>(digits - 1);
  std::vector<std::size_t> count(digits + 1);
  Keys other_key;
  Values other_value;
  for (int shift = 0; shift < key_bits; shift += digit_bits) {
    std::fill(count.begin(), count.end(), 0);
    for (std::size_t i = 0; i < n; ++i)
      ++count[((key[i] >> shift) & mask) + 1];
    if (std::find(count.begin() + 1, count.end(), n) != count.end())
      continue; // one digit for all: the order stays
    for (std::size_t d = 0; d < digits; ++d)
      count[d + 1] += count[d];
    resizeLarge(other_key, n, threads);
    resizeLarge(other_value, n, threads);
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t at = count[(key[i] >> shift) & mask]++;
      other_key[at] = key[i];
      other_value[at] = value[i];
    }
    key.swap(other_key);
    value.swap(other_value);
  }
}

} // namespace detail
} // namespace pcl_ribbons
