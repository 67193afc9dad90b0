// Internal to the grid k-NN (grid_knn.cpp): its inner loops, for the baseline CPU and for AVX2.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#endif

namespace pcl_ribbons {
namespace detail {
namespace {

/**
 * Squared distances from (qx, qy, qz) to n points, summed as nanoflann's L2_Simple_Adaptor (the
 * baseline version; inlined into the AVX2 one below).
 */
inline void
squaredDistances(const float* __restrict x,
                 const float* __restrict y,
                 const float* __restrict z,
                 std::size_t n,
                 float qx,
                 float qy,
                 float qz,
                 float* __restrict out)
{
  for (std::size_t j = 0; j < n; ++j) {
    const float ex = qx - x[j], ey = qy - y[j], ez = qz - z[j];
    out[j] = ex * ex + ey * ey + ez * ez;
  }
}

/** How many of n distances are at most `bound` (the baseline version, as squaredDistances). */
inline std::uint32_t
countWithin(const float* __restrict d, std::size_t n, float bound)
{
  std::uint32_t within = 0;
  for (std::size_t j = 0; j < n; ++j)
    within += d[j] <= bound ? 1u : 0u;
  return within;
}

#if defined(__GNUC__) && defined(__x86_64__)
// The same loops for CPUs with AVX2, eight lanes instead of four: the same operations per lane
// (AVX2 without FMA contracts nothing), so the same distances and counts to the bit.
__attribute__((target("avx2"))) void
squaredDistancesAvx2(const float* x,
                     const float* y,
                     const float* z,
                     std::size_t n,
                     float qx,
                     float qy,
                     float qz,
                     float* out)
{
  squaredDistances(x, y, z, n, qx, qy, qz, out);
}

__attribute__((target("avx2"))) std::uint32_t
countWithinAvx2(const float* d, std::size_t n, float bound)
{
  return countWithin(d, n, bound);
}
#endif

/**
 * The distances at most `bound` among n, packed to the front: their bits and their positions
 * (first + j), in the order met; returns how many. `bits` and `at` hold n + 8 (the loops below
 * store whole registers). The baseline version.
 */
inline std::uint32_t
selectWithin(const float* __restrict d,
             std::size_t n,
             float bound,
             std::uint32_t first,
             std::uint32_t* __restrict bits,
             std::uint32_t* __restrict at)
{
  std::uint32_t k = 0;
  for (std::size_t j = 0; j < n; ++j) {
    std::memcpy(&bits[k], &d[j], sizeof bits[k]);
    at[k] = first + static_cast<std::uint32_t>(j);
    k += d[j] <= bound ? 1u : 0u;
  }
  return k;
}

#if defined(__GNUC__) && defined(__x86_64__)
/** For each 8-bit mask, the lanes it sets, lowest first, a byte each (for a left-pack). */
struct PackTable
{
  std::uint64_t lanes[256];
  constexpr PackTable()
    : lanes{}
  {
    for (int mask = 0; mask < 256; ++mask) {
      std::uint64_t packed = 0;
      int at = 0;
      for (int lane = 0; lane < 8; ++lane)
        if ((mask >> lane & 1) != 0)
          packed |= static_cast<std::uint64_t>(lane) << (8 * at++);
      lanes[mask] = packed;
    }
  }
};
constexpr PackTable pack_table{};

// Eight at a time: the comparison's mask picks a permutation that packs the chosen lanes to the
// front; the same comparison (ordered, so a NaN is never chosen), the same choice and order.
__attribute__((target("avx2,popcnt"))) std::uint32_t
selectWithinAvx2(const float* d,
                 std::size_t n,
                 float bound,
                 std::uint32_t first,
                 std::uint32_t* bits,
                 std::uint32_t* at)
{
  const __m256 b = _mm256_set1_ps(bound);
  const __m256i eight = _mm256_set1_epi32(8);
  __m256i position = _mm256_add_epi32(_mm256_set1_epi32(static_cast<int>(first)),
                                      _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  std::uint32_t k = 0;
  std::size_t j = 0;
  for (; j + 8 <= n; j += 8) {
    const __m256 v = _mm256_loadu_ps(d + j);
    const int mask = _mm256_movemask_ps(_mm256_cmp_ps(v, b, _CMP_LE_OQ));
    const __m256i lanes =
      _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(static_cast<long long>(pack_table.lanes[mask])));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(bits + k),
                        _mm256_permutevar8x32_epi32(_mm256_castps_si256(v), lanes));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(at + k),
                        _mm256_permutevar8x32_epi32(position, lanes));
    position = _mm256_add_epi32(position, eight);
    k += static_cast<std::uint32_t>(_mm_popcnt_u32(static_cast<unsigned>(mask)));
  }
  return k +
         selectWithin(d + j, n - j, bound, first + static_cast<std::uint32_t>(j), bits + k, at + k);
}
#endif

/** The grid's inner loops: AVX2 where the CPU has it, unless `baseline` (a test asks for it). */
struct KnnLoops
{
  using Distances =
    void (*)(const float*, const float*, const float*, std::size_t, float, float, float, float*);
  using Count = std::uint32_t (*)(const float*, std::size_t, float);
  using Select = std::uint32_t (*)(const float*,
                                   std::size_t,
                                   float,
                                   std::uint32_t,
                                   std::uint32_t*,
                                   std::uint32_t*);
  Distances distances;
  Count count;
  Select select;

  static KnnLoops choose(bool baseline)
  {
#if defined(__GNUC__) && defined(__x86_64__)
    if (!baseline && __builtin_cpu_supports("avx2"))
      return { squaredDistancesAvx2, countWithinAvx2, selectWithinAvx2 };
#endif
    return { squaredDistances, countWithin, selectWithin };
  }
};

} // namespace
} // namespace detail
} // namespace pcl_ribbons
