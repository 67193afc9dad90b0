// Stages "alignment and links" (Alg. 1, §3.1.2, then the links) and "orientation" (to a viewpoint).
#include "stages.h"
#include <pcl_ribbons/detail/large_buffers.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <thread>
#include <utility>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "frame_math.h"
#include "links.h"

namespace pcl_ribbons {
namespace detail {

std::vector<index_t>
seededPermutation(std::size_t n, std::uint64_t seed)
{
  std::vector<index_t> order;
  resizeLarge(order, n);
  std::iota(order.begin(), order.end(), 0);
  std::uint64_t state = seed;
  auto next = [&state]() { // SplitMix64: fixed output on every platform
    std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  };
  for (std::size_t i = n; i > 1; --i)
    std::swap(order[i - 1], order[next() % i]);
  return order;
}

namespace {

/**
 * Reorients the frame of k after the processed point h (Alg. 1 line 15). With a direction field
 * k keeps its own axis (§6: "omit the alignment of local frames"), or with a free arm the arm of
 * its cross nearest h's; only the sign comes from h.
 */
void
reorient(std::size_t k, std::size_t h, LocalFrames& frames)
{
  const Eigen::Vector3f n = frames.alpha3[k];
  Eigen::Vector3f a1 = frames.alpha1[k];
  if (frames.field) {
    if (frames.free_arm[k]) {
      const Eigen::Vector3f other = n.cross(a1);
      if (std::abs(other.dot(frames.alpha1[h])) > std::abs(a1.dot(frames.alpha1[h]))) {
        a1 = other;
        std::swap(frames.k1[k], frames.k2[k]);
      }
      frames.free_arm[k] = 0;
    }
  }
  else {
    // Below this length the projection of alpha1_h is too short to carry a direction (alpha1_h
    // stands within 15 degrees of k's normal): k keeps its own axis.
    constexpr float degenerate = 0.25f;
    const Eigen::Vector3f new1 = tangentPart(frames.alpha1[h], n);
    if (new1.norm() >= degenerate)
      a1 = new1.normalized();
  }
  if (a1.dot(frames.alpha1[h]) < 0.f)
    a1 = -a1;
  // Gram-Schmidt of the projected alpha2_h against a1 within the plane is +-(n x a1).
  Eigen::Vector3f a2 = n.cross(a1).normalized();
  const bool flip = a2.dot(frames.alpha2[h]) < 0.f;
  if (flip)
    a2 = -a2;
  frames.alpha1[k] = a1;
  frames.alpha2[k] = a2;
  if (flip && !frames.oriented[k]) {
    frames.alpha3[k] = -n; // keep the frame right-handed
    if (frames.field) {
      frames.k1[k] = -frames.k1[k]; // curvatures are signed against the normal
      frames.k2[k] = -frames.k2[k];
    }
  }
}

/**
 * Alg. 1 along the `spread` nearest neighbours: breadth first from the preset rows (in the order
 * given), then from seeds in a pseudo-random order, each row reached taking its frame from the
 * row it was reached from (reorient). A row's frame depends only on its own and on that parent's
 * final frame, and a parent comes before its children in the walk's order. So one thread walks,
 * recording only the order and each row's parent, and another follows behind it turning the
 * frames in that order: the same frames as turning them during the walk, to the bit, whatever
 * runs when (on one thread, the walk then the turning).
 */
void
alignAlongNearest(const NeighbourTable& neighbours,
                  LocalFrames& frames,
                  std::size_t spread,
                  const std::vector<index_t>& preset,
                  std::uint64_t seed,
                  std::vector<std::uint8_t>& unprocessed,
                  thread_count threads)
{
  const std::size_t n = frames.size();
  detail::UninitialisedVector<index_t> order, parent; // every row at most once
  resizeLarge(order, n);
  resizeLarge(parent, n);
  // Allocated here, not on the walking thread: nothing below allocates, so nothing throws there.
  const std::vector<index_t> seeds = seededPermutation(n, seed);
  std::atomic<std::size_t> published{ 0 }; // order[0, published) may be turned
  std::atomic<bool> walked{ false };
  const auto walkAll = [&]() {
    std::size_t size = 0;
    // The walk visits rows in breadth-first order, all over memory, and would wait on each
    // row's neighbours: their offsets are fetched 16 rows ahead, the neighbours themselves 8
    // (distances chosen as measured: docs/tuning.md).
    const auto walk = [&](std::size_t head) {
      for (; head < size; ++head) {
#if defined(__GNUC__)
        if (head + 16 < size)
          __builtin_prefetch(neighbours.offsets.data() + order[head + 16]);
        if (head + 8 < size)
          __builtin_prefetch(neighbours.indices.data() + neighbours.offsets[order[head + 8]]);
#endif
        const index_t h = order[head];
        const std::size_t first = neighbours.offsets[h];
        const std::size_t last = std::min(neighbours.offsets[h + 1], first + spread);
        for (std::size_t j = first; j < last; ++j) {
          const index_t k = neighbours.indices[j];
          if (!unprocessed[k])
            continue;
          unprocessed[k] = 0;
          parent[k] = h;
          order[size++] = k;
        }
        if ((head & 255) == 0)
          published.store(size, std::memory_order_release);
      }
    };
    const auto start = [&](index_t r) { // a row that keeps its frame: preset, or a seed
      unprocessed[r] = 0;
      parent[r] = -1;
      order[size++] = r;
    };
    // Frames already aligned (a neighbouring tile's) are one front that the others continue.
    for (const index_t p : preset)
      if (unprocessed[p])
        start(p);
    walk(0);
    for (const index_t r : seeds)
      if (unprocessed[r]) {
        const std::size_t head = size;
        start(r);
        walk(head);
      }
    published.store(size, std::memory_order_release);
    walked.store(true, std::memory_order_release);
  };
  const auto turnAll = [&]() {
    std::size_t i = 0;
    for (;;) {
      const bool last = walked.load(std::memory_order_acquire);
      const std::size_t end = published.load(std::memory_order_acquire);
      for (; i < end; ++i) {
        const index_t k = order[i];
        if (parent[k] >= 0)
          reorient(k, parent[k], frames);
      }
      if (last)
        return;
      std::this_thread::yield();
    }
  };
  if (threads < 2) {
    walkAll();
    turnAll();
    return;
  }
#pragma omp parallel num_threads(2)
  {
    if (omp_get_num_threads() < 2) {
      walkAll();
      turnAll();
    }
    else if (omp_get_thread_num() == 0)
      walkAll();
    else
      turnAll();
  }
}

} // namespace

Links
alignFramesAndLink(const PointRows& points,
                   const NeighbourTable& neighbours,
                   LocalFrames& frames,
                   const LinkParams& params,
                   thread_count threads,
                   const std::vector<index_t>& preset,
                   const std::vector<FixedLink>& fixed)
{
  threads = resolveThreadCount(threads);
  const std::size_t n = frames.size();
  Links links;
  links.resize(n, static_cast<int>(threads));
  // Links from final frames, for all points in parallel (one-sided, then mutual).
  auto linkAll = [&]() {
    if (params.mutual_links) {
      mutualLinks(points, neighbours, frames, params, threads, true, links, fixed);
      return;
    }
#pragma omp parallel for num_threads(threads) schedule(static, 1024)
    for (std::ptrdiff_t p = 0; p < static_cast<std::ptrdiff_t>(n); ++p)
      linkPoint(p, ArraysView{ points, frames }, neighbours, frames, params, links);
  };
  if (!params.align) {
    linkAll();
    return links;
  }

  std::vector<std::uint8_t> unprocessed(frames.valid);
  std::vector<index_t> queue;
  reserveLarge(queue, n);
  const std::size_t spread = static_cast<std::size_t>(std::max(0, params.alignment_neighbours));
  if (spread > 0) {
    alignAlongNearest(neighbours, frames, spread, preset, params.seed, unprocessed, threads);
    linkAll();
    return links;
  }
  const ArraysView live{ points, frames };
  // The paper's Alg. 1, breadth first from what the queue holds: h's links from its frame as it
  // is reached (lines 7-10), then its Up, Down, Left and Right (one serial pass).
  auto drain = [&]() {
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const index_t h = queue[head];
      linkPoint(h, live, neighbours, frames, params, links);
      for (const index_t k : { links.up[h], links.down[h], links.left[h], links.right[h] }) {
        if (!unprocessed[k])
          continue;
        unprocessed[k] = 0;
        reorient(k, h, frames);
        queue.push_back(k);
      }
    }
  };
  // Frames already aligned (a neighbouring tile's) are one front that the others continue.
  queue.clear();
  for (const index_t p : preset)
    if (unprocessed[p]) {
      unprocessed[p] = 0;
      queue.push_back(p);
    }
  drain();
  for (const index_t seed : seededPermutation(n, params.seed)) {
    if (!unprocessed[seed])
      continue;
    unprocessed[seed] = 0;
    queue.clear();
    queue.push_back(seed);
    drain();
  }
  if (params.mutual_links)
    mutualLinks(points, neighbours, frames, params, threads, false, links, fixed);
  return links;
}

void
orientTowardsViewpoint(const PointRows& points,
                       const Eigen::Vector3f& viewpoint,
                       LocalFrames& frames,
                       Links& links)
{
  for (std::size_t r = 0; r < frames.size(); ++r) {
    if (!frames.valid[r] || frames.oriented[r])
      continue;
    frames.oriented[r] = 1;
    if (frames.alpha3[r].dot(viewpoint - points.xyz[r]) >= 0.f)
      continue;
    frames.alpha3[r] = -frames.alpha3[r];
    frames.alpha2[r] = -frames.alpha2[r];
    frames.k1[r] = -frames.k1[r]; // signed against the normal
    frames.k2[r] = -frames.k2[r];
    std::swap(links.up[r], links.down[r]);
  }
}

} // namespace detail
} // namespace pcl_ribbons
