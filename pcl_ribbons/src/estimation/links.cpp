// Stage "alignment and links": the links of §3.1.3, one-sided and mutual (portable and SSE loops).
#include <pcl_ribbons/detail/large_buffers.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <limits>
#include <memory>
#include <numeric>
#include <thread>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#ifdef _OPENMP
#include <omp.h>
#endif

#include "links.h"

#include "stages.h"

namespace pcl_ribbons {
namespace detail {
namespace {
std::atomic<bool> portable_link_loops{ false };
} // namespace

void
usePortableLinkLoops(bool portable)
{
  portable_link_loops.store(portable);
}

void
Links::resize(std::size_t n, int threads)
{
  for (std::vector<index_t>* slot : { &left, &right, &up, &down }) {
    resizeLarge(*slot, n, threads);
    index_t* const at = slot->data();
#pragma omp parallel for num_threads(threads) schedule(static)
    for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(n); ++r)
      at[r] = static_cast<index_t>(r);
  }
}

namespace {

/** The best candidate so far on one half-line: the lowest (key, lateral, row) wins. */
struct HalfLineBest
{
  index_t row = -1;
  float key = std::numeric_limits<float>::infinity();
  float lateral = std::numeric_limits<float>::infinity();

  /** A NaN key never wins (a candidate outside the cone, offered without a branch). */
  void offer(index_t q, float k, float lat)
  {
    // Without short circuits: the outcomes are random, and branches on them mispredict.
    const bool better =
      (k < key) | ((k == key) & ((lat < lateral) | ((lat == lateral) & (q < row))));
    row = better ? q : row;
    key = better ? k : key;
    lateral = better ? lat : lateral;
  }
};

/**
 * Connectivity of one point (§3.1.3) with its current frame. Candidates are the valid neighbours
 * within link_radius_factor * H_p; those in the cone of alpha1 (inCone) are ordered along it: Left
 * takes the negative side, Right the positive one; Up/Down likewise along alpha2. Ties go to the
 * point nearer the line, then to the lower node. `out` is Right, Left, Up, Down (p itself where
 * there is none).
 */
void
oneSidedLinks(std::size_t p,
              const ArraysView& view,
              const NeighbourTable& neighbours,
              const LocalFrames& frames,
              const LinkParams& params,
              index_t (&out)[4])
{
  const index_t self = static_cast<index_t>(p);
  std::fill(out, out + 4, self);
  if (!frames.valid[p])
    return;
  const Eigen::Vector3f origin = view.xyz(self);
  const Eigen::Vector3f a1 = view.a1(self);
  const Eigen::Vector3f a2 = view.a2(self);
  const float reach = params.link_radius_factor * frames.scale[p];
  const float reach2 = reach * reach;
  const bool nearest = params.rule == LinkRule::nearest_in_cone;
  const float lw = params.lateral_weight;

  HalfLineBest left, right, up, down;
  for (std::size_t j = neighbours.offsets[p]; j < neighbours.offsets[p + 1]; ++j) {
    const float d2 = neighbours.sqr_distances[j];
    if (d2 > reach2)
      break; // sorted by distance
    const index_t q = neighbours.indices[j];
    if (!(d2 > 0.f) || !view.valid(q))
      continue;
    const Eigen::Vector3f d = view.xyz(q) - origin;
    const float a = d.dot(a1);
    const float b = d.dot(a2);
    if (inCone(a, b))
      (a < 0.f ? left : right).offer(q, nearest ? d2 + lw * b * b : std::abs(a), std::abs(b));
    if (inCone(b, a))
      (b < 0.f ? down : up).offer(q, nearest ? d2 + lw * a * a : std::abs(b), std::abs(a));
  }
  const HalfLineBest* best[4] = { &right, &left, &up, &down };
  for (int s = 0; s < 4; ++s)
    if (best[s]->row >= 0)
      out[s] = best[s]->row;
}

} // namespace

/**
 * Connectivity of one point (§3.1.3) with its current frame, into `links` (oneSidedLinks).
 */
void
linkPoint(std::size_t p,
          const ArraysView& view,
          const NeighbourTable& neighbours,
          const LocalFrames& frames,
          const LinkParams& params,
          Links& links)
{
  index_t out[4];
  oneSidedLinks(p, view, neighbours, frames, params, out);
  links.right[p] = out[0];
  links.left[p] = out[1];
  links.up[p] = out[2];
  links.down[p] = out[3];
}

namespace {

/** Which of p's slots a neighbour could fill mutually. */
enum MutualSide : std::uint8_t {
  not_mutual = 0,
  right_side = 1, ///< q is p's Right and p is q's Left
  left_side = 2,
  up_side = 3,
  down_side = 4
};

/**
 * How many candidates of each side are kept per point for the matching (see mutualLinks); chosen
 * as measured: docs/tuning.md.
 */
constexpr std::size_t kept_per_side = 6;

/** A candidate for a mutual link: its cost and its offset in p's table row. */
struct Candidate
{
  float cost;
  std::uint32_t offset;
  bool operator<(const Candidate& o) const
  {
    return cost < o.cost || (cost == o.cost && offset < o.offset);
  }
};

/**
 * Calls take(side, candidate) for p's candidates for mutual links: the neighbours q that lie in
 * one of p's cones (those of linkPoint, within p's reach) with p in the opposite cone of q; the
 * cost is linkPoint's (|d|^2 plus the lateral term). Sides are MutualSide values; every other
 * neighbour within reach comes with not_mutual (so that a caller need not branch on it).
 */
template<typename Take>
void
forEachMutualCandidate(std::size_t p,
                       const ArraysView& view,
                       const NeighbourTable& neighbours,
                       const LocalFrames& frames,
                       const LinkParams& params,
                       Take&& take)
{
  const auto self = static_cast<index_t>(p);
  if (!frames.valid[p])
    return;
  const float reach = params.link_radius_factor * frames.scale[p];
  const float reach2 = reach * reach;
  const float lw = params.lateral_weight;
  const std::size_t first = neighbours.offsets[p], last = neighbours.offsets[p + 1];
  const Eigen::Vector3f origin = view.xyz(self);
  const Eigen::Vector3f a1 = view.a1(self);
  const Eigen::Vector3f a2 = view.a2(self);
  for (std::size_t j = first; j < last; ++j) {
    const float d2 = neighbours.sqr_distances[j];
    if (d2 > reach2)
      break; // sorted by distance
    const index_t q = neighbours.indices[j];
    if (!(d2 > 0.f) || !view.valid(q))
      continue;
    const Eigen::Vector3f d = view.xyz(q) - origin;
    const float a = d.dot(a1), b = d.dot(a2);
    const bool cone_a = inCone(a, b), cone_b = inCone(b, a);
    const float aq = d.dot(view.a1(q)), bq = d.dot(view.a2(q));
    const auto offset = static_cast<std::uint32_t>(j - first);
    // The cones of linkPoint, seen from p and from q (p must lie on q's opposite side). Written
    // without short circuits: the outcomes are random, and branches on them mispredict.
    const bool lr = cone_a & inCone(aq, bq) & ((a > 0.f) == (aq > 0.f));
    const bool ud = !lr & cone_b & inCone(bq, aq) & ((b > 0.f) == (bq > 0.f));
    const int side = lr * (right_side + (a < 0.f)) + ud * (up_side + (b < 0.f));
    const float lateral = lr ? b : a;
    take(side, Candidate{ d2 + lw * lateral * lateral, offset });
  }
}

#if defined(__SSE2__)
/**
 * What the candidates loop reads of a row, in one place: its position, then its alpha1 and alpha2
 * as pairs of components (x of both, y of both, z of both), NaN for a row without a frame.
 */
struct LinkRow
{
  float xyz[4];
  float pairs[6];
};

/** The rows of forEachMutualCandidateSse (not zeroed: the parallel loop writes every one). */
UninitialisedVector<LinkRow>
linkRows(const ArraysView& view, thread_count threads)
{
  UninitialisedVector<LinkRow> rows;
  resizeLarge(rows, view.points.size());
  const float nan = std::numeric_limits<float>::quiet_NaN();
#pragma omp parallel for num_threads(threads) schedule(static, 4096)
  for (std::ptrdiff_t r = 0; r < static_cast<std::ptrdiff_t>(rows.size()); ++r) {
    const auto q = static_cast<index_t>(r);
    LinkRow& row = rows[r];
    const Eigen::Vector3f& x = view.xyz(q);
    row.xyz[0] = x[0], row.xyz[1] = x[1], row.xyz[2] = x[2], row.xyz[3] = 0.f;
    const bool valid = view.valid(q);
    for (int c = 0; c < 3; ++c) {
      row.pairs[2 * c] = valid ? view.a1(q)[c] : nan;
      row.pairs[2 * c + 1] = valid ? view.a2(q)[c] : nan;
    }
  }
  return rows;
}

/**
 * Side and lateral term of every outcome of the four cone tests and four signs of
 * forEachMutualCandidateSse: bits 0-2 the MutualSide, bit 3 set where the lateral offset is b.
 */
struct SideTable
{
  std::uint8_t entry[256] = {};
  constexpr SideTable()
  {
    for (int i = 0; i < 256; ++i) {
      const auto bit = [i](int b) { return (i >> b & 1) != 0; };
      // Cones of a (on b), b (on a), aq (on bq), bq (on aq); then the signs of a, b, aq, bq. A
      // cone holds only where its value is not zero, so there a sign bit is "below zero".
      const bool lr = bit(0) && bit(2) && bit(4) == bit(6);
      const bool ud = !lr && bit(1) && bit(3) && bit(5) == bit(7);
      const int side = lr ? right_side + bit(4) : ud ? up_side + bit(5) : not_mutual;
      entry[i] = static_cast<std::uint8_t>(side | (lr ? 8 : 0));
    }
  }
};

/** Made when compiled: no guard for a first use in the candidates loop, one table for all. */
constexpr SideTable side_table{};

/**
 * forEachMutualCandidate over LinkRows, the four projections of an offset (on p's alpha1 and
 * alpha2, on q's) in one SSE register and the outcome of the cone tests from a table: the same
 * sides and the same costs to the bit (the same products, summed in Eigen's order x + (y + z)),
 * with a side-0 key for the neighbours forEachMutualCandidate skips (invalid ones, duplicates of
 * p).
 */
template<typename Take>
void
forEachMutualCandidateSse(std::size_t p,
                          const UninitialisedVector<LinkRow>& rows,
                          const NeighbourTable& neighbours,
                          const LinkParams& params,
                          float scale,
                          Take&& take)
{
  const float reach = params.link_radius_factor * scale;
  const float reach2 = reach * reach;
  const __m128 lw = _mm_set1_ps(params.lateral_weight);
  const __m128 zero = _mm_setzero_ps();
  const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
  const LinkRow& me = rows[p];
  const __m128 origin = _mm_loadu_ps(me.xyz);
  // Lanes 0 and 1 of each column: p's alpha1 and alpha2 component; lanes 2 and 3 come from q.
  const __m128 px = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs));
  const __m128 py = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs + 2));
  const __m128 pz = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs + 4));
  const std::size_t first = neighbours.offsets[p], last = neighbours.offsets[p + 1];
  alignas(16) float lateral[4];
  for (std::size_t j = first; j < last; ++j) {
    const float d2 = neighbours.sqr_distances[j];
    if (d2 > reach2)
      break; // sorted by distance
    const LinkRow& row = rows[neighbours.indices[j]];
    const __m128 d = _mm_sub_ps(_mm_loadu_ps(row.xyz), origin);
    const __m128 cx = _mm_loadh_pi(px, reinterpret_cast<const __m64*>(row.pairs));
    const __m128 cy = _mm_loadh_pi(py, reinterpret_cast<const __m64*>(row.pairs + 2));
    const __m128 cz = _mm_loadh_pi(pz, reinterpret_cast<const __m64*>(row.pairs + 4));
    const __m128 dx = _mm_shuffle_ps(d, d, _MM_SHUFFLE(0, 0, 0, 0));
    const __m128 dy = _mm_shuffle_ps(d, d, _MM_SHUFFLE(1, 1, 1, 1));
    const __m128 dz = _mm_shuffle_ps(d, d, _MM_SHUFFLE(2, 2, 2, 2));
    // a, b, aq, bq
    const __m128 v =
      _mm_add_ps(_mm_mul_ps(dx, cx), _mm_add_ps(_mm_mul_ps(dy, cy), _mm_mul_ps(dz, cz)));
    const __m128 mag = _mm_and_ps(v, abs_mask);
    const __m128 across = _mm_shuffle_ps(mag, mag, _MM_SHUFFLE(2, 3, 0, 1));
    int cones = _mm_movemask_ps(_mm_and_ps(_mm_cmpge_ps(mag, across), _mm_cmpneq_ps(v, zero)));
    cones &= -static_cast<int>(d2 > 0.f);
    const std::uint8_t e = side_table.entry[cones | _mm_movemask_ps(v) << 4];
    _mm_store_ps(lateral, _mm_mul_ps(_mm_mul_ps(lw, v), v));
    take(e & 7, Candidate{ d2 + lateral[e >> 3], static_cast<std::uint32_t>(j - first) });
  }
}

/**
 * oneSidedLinks over LinkRows, the four half-lines (Right, Left, Up, Down) in the lanes of one
 * register: each neighbour is offered to all four, with a NaN cost (never better) where it lies
 * outside a half-line's cone. The same links: the same costs to the bit, the same order of
 * offers, HalfLineBest's comparison lane by lane.
 */
void
oneSidedLinksSse(std::size_t p,
                 const UninitialisedVector<LinkRow>& rows,
                 const NeighbourTable& neighbours,
                 const LocalFrames& frames,
                 const LinkParams& params,
                 index_t (&out)[4])
{
  const index_t self = static_cast<index_t>(p);
  std::fill(out, out + 4, self);
  if (!frames.valid[p])
    return;
  const float reach = params.link_radius_factor * frames.scale[p];
  const float reach2 = reach * reach;
  const bool nearest = params.rule == LinkRule::nearest_in_cone;
  const __m128 lw = _mm_set1_ps(params.lateral_weight);
  const __m128 zero = _mm_setzero_ps();
  const __m128 nan = _mm_set1_ps(std::numeric_limits<float>::quiet_NaN());
  const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
  // Lanes Right and Up take the positive side of their axis, Left and Down the negative one.
  const __m128 positive = _mm_castsi128_ps(_mm_set_epi32(0, -1, 0, -1));
  const LinkRow& me = rows[p];
  const __m128 origin = _mm_loadu_ps(me.xyz);
  const __m128 px = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs));
  const __m128 py = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs + 2));
  const __m128 pz = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(me.pairs + 4));
  __m128 key = _mm_set1_ps(std::numeric_limits<float>::infinity());
  __m128 lateral = key;
  __m128i row = _mm_set1_epi32(-1);
  for (std::size_t j = neighbours.offsets[p]; j < neighbours.offsets[p + 1]; ++j) {
    const float d2 = neighbours.sqr_distances[j];
    if (d2 > reach2)
      break; // sorted by distance
    const index_t q = neighbours.indices[j];
    const LinkRow& other = rows[q];
    const __m128 d = _mm_sub_ps(_mm_loadu_ps(other.xyz), origin);
    const __m128 dx = _mm_shuffle_ps(d, d, _MM_SHUFFLE(0, 0, 0, 0));
    const __m128 dy = _mm_shuffle_ps(d, d, _MM_SHUFFLE(1, 1, 1, 1));
    const __m128 dz = _mm_shuffle_ps(d, d, _MM_SHUFFLE(2, 2, 2, 2));
    // a, b, 0, 0
    const __m128 v =
      _mm_add_ps(_mm_mul_ps(dx, px), _mm_add_ps(_mm_mul_ps(dy, py), _mm_mul_ps(dz, pz)));
    const __m128 mag = _mm_and_ps(v, abs_mask);
    const __m128 cone = _mm_and_ps(
      _mm_cmpge_ps(mag, _mm_shuffle_ps(mag, mag, _MM_SHUFFLE(2, 3, 0, 1))), _mm_cmpneq_ps(v, zero));
    // Per half-line: its axis's cone, on its side (a value in a cone is not zero, so its sign
    // bit is "below zero"); q valid and not at p.
    const __m128 negative = _mm_castsi128_ps(_mm_srai_epi32(_mm_castps_si128(v), 31));
    __m128 in =
      _mm_and_ps(_mm_shuffle_ps(cone, cone, _MM_SHUFFLE(1, 1, 0, 0)),
                 _mm_xor_ps(_mm_shuffle_ps(negative, negative, _MM_SHUFFLE(1, 1, 0, 0)), positive));
    in = d2 > 0.f && frames.valid[q] ? in : zero;
    // Right/Left: cost d2 + lw b^2 (or |a|), lateral |b|; Up/Down: d2 + lw a^2 (or |b|), |a|.
    const __m128 term = _mm_mul_ps(_mm_mul_ps(lw, v), v);
    const __m128 cost =
      nearest ? _mm_add_ps(_mm_set1_ps(d2), _mm_shuffle_ps(term, term, _MM_SHUFFLE(0, 0, 1, 1)))
              : _mm_shuffle_ps(mag, mag, _MM_SHUFFLE(1, 1, 0, 0));
    const __m128 lat = _mm_shuffle_ps(mag, mag, _MM_SHUFFLE(0, 0, 1, 1));
    const __m128 k = _mm_or_ps(_mm_and_ps(in, cost), _mm_andnot_ps(in, nan));
    const __m128i qv = _mm_set1_epi32(q);
    const __m128 better =
      _mm_or_ps(_mm_cmplt_ps(k, key),
                _mm_and_ps(_mm_cmpeq_ps(k, key),
                           _mm_or_ps(_mm_cmplt_ps(lat, lateral),
                                     _mm_and_ps(_mm_cmpeq_ps(lat, lateral),
                                                _mm_castsi128_ps(_mm_cmplt_epi32(qv, row))))));
    key = _mm_or_ps(_mm_and_ps(better, k), _mm_andnot_ps(better, key));
    lateral = _mm_or_ps(_mm_and_ps(better, lat), _mm_andnot_ps(better, lateral));
    const __m128i take = _mm_castps_si128(better);
    row = _mm_or_si128(_mm_and_si128(take, qv), _mm_andnot_si128(take, row));
  }
  alignas(16) index_t best[4];
  _mm_store_si128(reinterpret_cast<__m128i*>(best), row);
  for (int s = 0; s < 4; ++s)
    if (best[s] >= 0)
      out[s] = best[s];
}
#endif

/**
 * The candidates of each side of one point as sortable keys: the cost's bits (non-negative floats
 * order as their bits) then the row offset, Candidate's order. Appended without a branch (the
 * sides come at random, and an insertion per candidate into a sorted list would mispredict); row
 * 0 takes the not_mutual ones and is never read.
 */
struct SideCandidates
{
  static constexpr std::size_t most = 256; ///< rows longer than 255 are not kept (see below)
  std::uint64_t key[5][most];
  std::uint32_t count[5];

  /**
   * Fills the sides with row p's candidates (a row of at most 255). The five counts live in one
   * register, a byte each, while the row is walked: kept in `count`, each key's index would be a
   * load of the count the previous key has just stored (most keys are not_mutual), a stall per
   * key.
   */
  template<typename ForEach>
  void fill(ForEach&& forEach)
  {
    std::uint64_t packed = 0;
    forEach([&](int side, const Candidate& c) {
      std::uint32_t bits;
      std::memcpy(&bits, &c.cost, sizeof bits);
      const unsigned shift = 8u * static_cast<unsigned>(side);
      key[side][packed >> shift & 0xff] = static_cast<std::uint64_t>(bits) << 32 | c.offset;
      packed += std::uint64_t{ 1 } << shift;
    });
    for (unsigned s = 0; s < 5; ++s)
      count[s] = static_cast<std::uint32_t>(packed >> (8u * s) & 0xff);
  }
  /** The cheapest kept_per_side of side s (1-4) at its front, cheapest first. */
  void sortFront(int s)
  {
    // Each key passes through a sorted front of fixed length (a loop of known trip count), not an
    // insertion sort of the whole side, whose exits mispredict at every key. The keys past the
    // front are never needed in order (the matching lists the side again where all its front is
    // taken).
    std::uint64_t front[kept_per_side];
    std::fill(front, front + kept_per_side, ~std::uint64_t{ 0 });
    std::uint64_t* k = key[s];
    // Each exchange without a branch: GCC makes some of std::min's and std::max's branches,
    // which mispredict about once a key. Two conditional moves on x86-64 (the lesser stays, the
    // greater goes on; the operands early-clobbered, as `lesser` is written before `f` is read);
    // elsewhere masks (the same exchange, twice the instructions).
    for (std::uint32_t j = 0; j < count[s]; ++j) {
      std::uint64_t x = k[j];
      for (std::size_t i = 0; i < kept_per_side; ++i) {
        const std::uint64_t f = front[i];
#if defined(__GNUC__) && defined(__x86_64__)
        std::uint64_t lesser = f;
        asm("cmpq %[f], %[x]\n\t"
            "cmovbq %[x], %[lesser]\n\t"
            "cmovbq %[f], %[x]"
            : [lesser] "+&r"(lesser), [x] "+&r"(x)
            : [f] "r"(f)
            : "cc");
        front[i] = lesser;
#else
        const std::uint64_t swap = (f ^ x) & (std::uint64_t{ 0 } - std::uint64_t{ x < f });
        front[i] = f ^ swap; // the lesser
        x ^= swap;           // the greater goes on
#endif
      }
    }
    std::copy(front, front + kept_per_side, k);
  }
};

/** Rows a chunk of candidatesAndMatching holds; chosen as measured: docs/tuning.md. */
constexpr std::size_t chunk_rows = 4096;

/**
 * The state of mutualLinks: each row's kept candidates per side, which of its slots are matched,
 * and the slots' arrays in `links`. Slot s of p (Right, Left, Up, Down) is matched when bit s of
 * matched[p] is set; its link is then the mate, otherwise the one-sided link.
 */
struct MutualMatching
{
  MutualMatching(const PointRows& points,
                 const NeighbourTable& neighbours_in,
                 const LocalFrames& frames_in,
                 const LinkParams& params_in,
                 thread_count threads,
                 Links& links)
    : neighbours(neighbours_in)
    , frames(frames_in)
    , params(params_in)
    , n(frames_in.size())
    , view{ points, frames_in }
    , slot{ &links.right, &links.left, &links.up, &links.down }
  {
    resizeLarge(offsets, per_point * n); // not zeroed: a side's first `count` only are read
    assignLarge(counts, 4 * n, std::uint8_t{ 0 }, static_cast<int>(threads));
#if defined(__SSE2__)
    sse = !portable_link_loops.load();
    if (sse)
      link_rows = linkRows(view, threads);
#else
    (void)threads;
#endif
  }

  static constexpr std::size_t per_point = 4 * kept_per_side;
  static constexpr int opposite[4] = { 1, 0, 3, 2 };
  const NeighbourTable& neighbours;
  const LocalFrames& frames;
  const LinkParams& params;
  std::size_t n;
  ArraysView view;
  UninitialisedVector<std::uint8_t> offsets; // per point and side, the kept candidates' offsets
  std::vector<std::uint8_t> counts;          // per point and side: count, bit 7 set where truncated
#if defined(__SSE2__)
  bool sse = false;
  UninitialisedVector<LinkRow> link_rows;
#endif
  std::vector<index_t>* slot[4];
  std::vector<std::uint8_t> matched;
  std::vector<const FixedLink*> elsewhere; ///< fixed slots taken by a mate elsewhere
  std::vector<Candidate> all;              ///< a side's whole list (match)

  /** The best few candidates of each side of row p, into offsets and counts. */
  void candidates(std::size_t p, SideCandidates& sides)
  {
    // Offsets must fit a byte; a longer row (a radius search) marks every side truncated, and
    // the matching lists those sides in full.
    if (!frames.valid[p])
      return;
    const bool long_row = neighbours.count(p) > 255;
    if (long_row)
      std::fill(sides.count, sides.count + 5, 0u);
    else
      sides.fill([&](auto&& take) {
#if defined(__SSE2__)
        if (sse) {
          forEachMutualCandidateSse(p, link_rows, neighbours, params, frames.scale[p], take);
          return;
        }
#endif
        forEachMutualCandidate(p, view, neighbours, frames, params, take);
      });
    for (int s = 0; s < 4; ++s) {
      sides.sortFront(s + 1);
      const std::uint32_t found = sides.count[s + 1];
      const std::size_t kept = std::min<std::size_t>(found, kept_per_side);
      for (std::size_t i = 0; i < kept; ++i)
        offsets[per_point * p + kept_per_side * s + i] =
          static_cast<std::uint8_t>(sides.key[s + 1][i]);
      counts[4 * p + s] =
        static_cast<std::uint8_t>(kept | ((found > kept_per_side || long_row) ? 0x80 : 0));
    }
  }

  /** The pairs matched already, matched first; a slot taken by a mate elsewhere is not free. */
  void matchFixed(const std::vector<FixedLink>& fixed)
  {
    assignLarge(matched, n, 0);
    for (const FixedLink& f : fixed) {
      const int o = opposite[f.slot];
      if (f.q < 0) { // taken by a mate elsewhere: not matched here, but not free
        matched[f.p] |= static_cast<std::uint8_t>(1 << f.slot);
        elsewhere.push_back(&f);
        continue;
      }
      if ((matched[f.p] >> f.slot & 1) || (matched[f.q] >> o & 1))
        continue;
      matched[f.p] |= static_cast<std::uint8_t>(1 << f.slot);
      matched[f.q] |= static_cast<std::uint8_t>(1 << o);
      (*slot[f.slot])[f.p] = f.q;
      (*slot[o])[f.q] = f.p;
    }
  }

  /** Row p's empty slots, each with the cheapest candidate whose opposite slot is free. */
  void match(std::size_t p)
  {
    const std::size_t first = neighbours.offsets[p];
    for (int s = 0; s < 4; ++s) {
      if (matched[p] >> s & 1)
        continue;
      const int o = opposite[s];
      auto tryMate = [&](std::uint32_t offset) {
        const index_t q = neighbours.indices[first + offset];
        if (matched[q] >> o & 1)
          return false;
        matched[p] |= static_cast<std::uint8_t>(1 << s);
        matched[q] |= static_cast<std::uint8_t>(1 << o);
        (*slot[s])[p] = q;
        (*slot[o])[q] = static_cast<index_t>(p);
        return true;
      };
      const std::uint8_t c = counts[4 * p + s];
      const std::size_t kept = c & 0x7f;
      bool done = false;
      for (std::size_t i = 0; i < kept && !done; ++i)
        done = tryMate(offsets[per_point * p + kept_per_side * s + i]);
      if (done || !(c & 0x80))
        continue;
      // All kept ones are taken and more exist: the side's whole list, past the kept ones.
      all.clear();
      const auto onSide = [&](int side, Candidate x) {
        if (side - 1 == s)
          all.push_back(x);
      };
#if defined(__SSE2__)
      if (sse)
        forEachMutualCandidateSse(p, link_rows, neighbours, params, frames.scale[p], onSide);
      else
#endif
        forEachMutualCandidate(p, view, neighbours, frames, params, onSide);
      std::sort(all.begin(), all.end());
      for (std::size_t i = kept; i < all.size() && !done; ++i)
        done = tryMate(all[i].offset);
    }
  }

  /** Row p's slots not in `mated` take the one-sided link (oneSidedLinks). */
  void oneSided(std::size_t p, std::uint8_t mated)
  {
    index_t out[4];
#if defined(__SSE2__)
    if (sse)
      oneSidedLinksSse(p, link_rows, neighbours, frames, params, out);
    else
#endif
      oneSidedLinks(p, view, neighbours, frames, params, out);
    for (int s = 0; s < 4; ++s)
      if (!(mated >> s & 1))
        (*slot[s])[p] = out[s];
  }
};

/**
 * The candidates in chunks of rows, on every thread, and the matching, serial in row order, on
 * thread 0 as the chunks come in (it computes chunks too while the next one to match is not
 * done): the matching overlaps the candidates instead of following them. Which thread computes
 * which chunk does not matter, so the links are the same for any thread count.
 */
void
candidatesAndMatching(MutualMatching& mm, thread_count threads)
{
  const std::size_t n = mm.n;
  const std::size_t chunks = (n + chunk_rows - 1) / chunk_rows;
  std::unique_ptr<std::atomic<bool>[]> computed(new std::atomic<bool>[chunks]);
  for (std::size_t c = 0; c < chunks; ++c)
    computed[c].store(false, std::memory_order_relaxed);
  std::atomic<std::size_t> next_chunk{ 0 };
  mm.all.reserve(256);
  std::exception_ptr failed; // an allocation failure of the matching, rethrown after the threads
#pragma omp parallel num_threads(threads)
  {
    std::unique_ptr<SideCandidates> sides(new SideCandidates);
    // Computes the next chunk nobody has taken; false when none is left.
    const auto computeOne = [&]() {
      const std::size_t c = next_chunk.fetch_add(1, std::memory_order_relaxed);
      if (c >= chunks)
        return false;
      for (std::size_t p = c * chunk_rows; p < std::min(n, (c + 1) * chunk_rows); ++p)
        mm.candidates(p, *sides);
      computed[c].store(true, std::memory_order_release);
      return true;
    };
    if (omp_get_thread_num() == 0)
      try {
        for (std::size_t c = 0; c < chunks; ++c) {
          while (!computed[c].load(std::memory_order_acquire))
            if (!computeOne())
              std::this_thread::yield(); // chunk c is being computed elsewhere
          for (std::size_t p = c * chunk_rows; p < std::min(n, (c + 1) * chunk_rows); ++p)
            mm.match(p);
        }
      } catch (...) {
        failed = std::current_exception();
      }
    else
      while (computeOne()) {
      }
  }
  if (failed)
    std::rethrow_exception(failed);
}

} // namespace

/**
 * Links that are mutual where they can be (LinkParams::mutual_links): each point in spatial order
 * takes, for each of its four slots still empty, the cheapest candidate (forEachMutualCandidate)
 * whose opposite slot is still empty, so that p's Right is q exactly when q's Left is p. Slots
 * left empty keep the one-sided link of linkPoint. The sides are independent (a neighbour lies on
 * one side, and each side reads and sets its own bits), so each side walks its own list: the best
 * few of each side are found in parallel, and a side whose few are all taken while more exist
 * lists the rest then (rare). The matching is one serial pass in a fixed order, so the result does
 * not depend on the thread count. With `one_sided_rest` the slots left without a mate are given
 * their one-sided link (oneSidedLinks) afterwards, in parallel, for the points that have such a
 * slot; otherwise they keep what `links` held (Alg. 1's links).
 */
void
mutualLinks(const PointRows& points,
            const NeighbourTable& neighbours,
            const LocalFrames& frames,
            const LinkParams& params,
            thread_count threads,
            bool one_sided_rest,
            Links& links,
            const std::vector<FixedLink>& fixed)
{
  const std::size_t n = frames.size();
  MutualMatching mm(points, neighbours, frames, params, threads, links);
  mm.matchFixed(fixed);
  candidatesAndMatching(mm, threads);
  if (!one_sided_rest)
    return;
    // The slots left without a mate take the one-sided link, in parallel and only where needed
    // (the points with all four slots matched, most of them, skip a second pass over the row).
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1024)
  for (std::ptrdiff_t p = 0; p < static_cast<std::ptrdiff_t>(n); ++p)
    if (frames.valid[p] && mm.matched[p] != 0xf)
      mm.oneSided(p, mm.matched[p]);
  for (const FixedLink* f : mm.elsewhere)
    mm.oneSided(f->p, static_cast<std::uint8_t>(~(1u << f->slot)));
}

} // namespace detail
} // namespace pcl_ribbons
