// Internal to the linker: the ribbons of one direction while they grow (Alg. 2, §3.2.2), the
// growth itself, and the order in which ribbons start. ribbon_linker.cpp links a set with them;
// blocks_ahead.cpp grows the start blocks on several threads with the same result
// (docs/design.md, "Linking in parallel").
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/ribbon_linker.h>

#include "estimation/stages.h"

namespace pcl_ribbons {
namespace linking {

/**
 * Loads and stores of the growing forest. Threads that grow ribbons ahead read it while one
 * thread writes it (docs/design.md, "Linking in parallel"). What they see of a point is checked
 * at their turn before it decides anything, so a stale value only costs a ribbon grown again;
 * but each value must be whole (relaxed atomics, plain moves on x86), and a point's other end may
 * still read -1 just after it was taken (ForestAhead::join). While the ribbons grow, a point only
 * goes from free to in a ribbon, and no store names a free point.
 */
template<typename T>
T
load(const T& x)
{
  return __atomic_load_n(&x, __ATOMIC_RELAXED);
}

template<typename T>
void
store(T& x, T v)
{
  __atomic_store_n(&x, v, __ATOMIC_RELAXED);
}

/**
 * A point's place in the ribbon growing through it. While they grow, ribbons are paths in a
 * graph of degree at most 2 (`nbr`, -1 where none) whose two ends know each other
 * (`other_end`), so joining two ribbons is one new edge and a cycle is caught in O(1). Positions
 * and links are read from the graph in place: fresh memory is slow to touch the first time, and
 * in spatial order a growth step mostly stays in the cache lines it has.
 */
struct Node
{
  index_t nbr[2];
  index_t other_end; ///< at an end: the other end of its ribbon (itself for a single point)
};

/** Per point: in no ribbon yet, in one, or without a frame. One byte, for the random starts. */
enum State : std::uint8_t { free_point = 0, in_ribbon = 1, no_frame = 2 };

/**
 * All that a growth learns of a point (Alg. 2 asks whether it is free, an end, or has a frame):
 * a growth that sees the same for every point it looks at grows the same ribbon.
 */
enum class Seen : std::uint8_t { free_point, inner, end, no_frame };

inline Seen
seenOf(State state, const Node& node)
{
  if (state == free_point)
    return Seen::free_point;
  if (state == no_frame)
    return Seen::no_frame;
  return node.nbr[1] < 0 ? Seen::end : Seen::inner;
}

/** The ribbons of one direction while they grow (Alg. 2), over a graph in spatial order. */
class PathForest
{
public:
  PathForest(const RibbonGraph& g, RibbonDirection dir)
    : graph_(g)
    , dir_(dir)
  {
    const std::size_t n = g.size();
    xyz_ = g.xyz.data();
    first_ = g.first(dir).data();
    second_ = g.second(dir).data();
    detail::assignLarge(nodes_, n, Node{ { -1, -1 }, -1 });
    detail::resizeLarge(state_, n);
    for (std::size_t i = 0; i < n; ++i)
      state_[i] = g.valid[i] ? free_point : no_frame;
  }

  std::size_t size() const { return nodes_.size(); }
  Node node(index_t p) const
  {
    const Node& x = nodes_[p];
    return Node{ { load(x.nbr[0]), load(x.nbr[1]) }, load(x.other_end) };
  }
  State state(index_t p) const { return static_cast<State>(load(state_[p])); }
  Seen seen(index_t p) const { return seenOf(state(p), node(p)); }
  const Eigen::Vector3f& xyz(index_t p) const { return xyz_[p]; }
  index_t first(index_t p) const { return first_[p]; }
  index_t second(index_t p) const { return second_[p]; }
  bool isFree(index_t p) const { return state(p) == free_point; }
  bool used(index_t p) const { return state(p) == in_ribbon; }
  bool valid(index_t p) const { return state(p) != no_frame; }
  /** An end of some ribbon (a single point is both ends). */
  bool isEnd(index_t p) const { return used(p) && load(nodes_[p].nbr[1]) < 0; }
  /** The two neighbours along the ribbon, for flatten() (after the growing: plain reads). */
  const index_t* nbr(index_t p) const { return nodes_[p].nbr; }

  /** next_LR (next_UD): the point after b walking from a to b. */
  index_t next(index_t a, index_t b) const { return graph_.next(dir_, a, b); }

  void start(index_t p)
  {
    store(state_[p], std::uint8_t{ in_ribbon });
    store(nodes_[p].other_end, p);
    ++ribbons_;
  }

  /** Adds q (in no ribbon) after the end e; returns q, the new end. */
  index_t extend(index_t e, index_t q)
  {
    const index_t far = load(nodes_[e].other_end);
    connect(e, q);
    store(state_[q], std::uint8_t{ in_ribbon });
    store(nodes_[q].other_end, far);
    store(nodes_[far].other_end, q);
    return q;
  }

  /** Joins the ribbons ending at a and b; refused (false) where they are one ribbon already. */
  bool join(index_t a, index_t b)
  {
    const index_t fa = load(nodes_[a].other_end), fb = load(nodes_[b].other_end);
    if (fa == b || a == b)
      return false;
    connect(a, b);
    store(nodes_[fa].other_end, fb);
    store(nodes_[fb].other_end, fa);
    --ribbons_;
    return true;
  }

  /** How many ribbons there are. */
  std::size_t ribbons() const { return ribbons_; }

  /** For flatten(): the far end of a ribbon already written is no longer a start. */
  void retire(index_t p) { state_[p] = free_point; }

private:
  void connect(index_t a, index_t b)
  {
    Node& na = nodes_[a];
    Node& nb = nodes_[b];
    store(na.nbr[load(na.nbr[0]) < 0 ? 0 : 1], b);
    store(nb.nbr[load(nb.nbr[0]) < 0 ? 0 : 1], a);
  }

  const RibbonGraph& graph_;
  RibbonDirection dir_;
  const Eigen::Vector3f* xyz_;
  const index_t* first_;
  const index_t* second_;
  std::vector<Node> nodes_;
  std::vector<std::uint8_t> state_;
  std::size_t ribbons_ = 0;
};

/** Where one growth of Alg. 2 ended: its end point, and the used point it ran into (or -1). */
struct GrowthEnd
{
  index_t end;
  index_t blocked_by;
};

/** For each point, the points that name it as a link along the direction (reverse links). */
struct ReverseLinks
{
  std::vector<std::uint32_t> offsets; ///< from[offsets[p] .. offsets[p + 1]) name p
  std::vector<index_t> from;

  explicit ReverseLinks(const PathForest& forest)
  {
    const std::size_t n = forest.size();
    detail::assignLarge(offsets, n + 1, 0u);
    for (std::size_t x = 0; x < n; ++x)
      for (const index_t t : { forest.first(x), forest.second(x) })
        if (t != static_cast<index_t>(x))
          ++offsets[t];
    std::uint32_t sum = 0;
    for (std::size_t i = 0; i < n; ++i)
      offsets[i] = sum += offsets[i];
    offsets[n] = sum;
    detail::resizeLarge(from, sum);
    // Filled from the back of each point's range, which leaves offsets[p] at its front.
    for (std::size_t x = 0; x < n; ++x)
      for (const index_t t : { forest.first(x), forest.second(x) })
        if (t != static_cast<index_t>(x))
          from[--offsets[t]] = static_cast<index_t>(x);
  }
};

/**
 * The one departure from Alg. 2 (LinkerParams::reverse_link_detours): where next_LR is blocked by
 * a used point, a point that names cur as its Left or Right (so the step is still a link), lies
 * ahead (beyond cur, seen from prev) and is in no ribbon; -1 if none. The choice does not depend
 * on the order of the reverse links. Forest: PathForest, or ForestAhead for a block grown ahead.
 */
template<typename Forest>
index_t
aheadByReverseLink(Forest& forest, const ReverseLinks& rev, index_t prev, index_t cur)
{
  const Eigen::Vector3f step = forest.xyz(cur) - forest.xyz(prev);
  index_t best = -1;
  // Within 60 degrees of straight on; chosen as measured: docs/tuning.md.
  float best_cos = 0.5f;
  for (std::uint32_t j = rev.offsets[cur]; j < rev.offsets[cur + 1]; ++j) {
    const index_t x = rev.from[j];
    if (!forest.isFree(x))
      continue;
    const Eigen::Vector3f d = forest.xyz(x) - forest.xyz(cur);
    const float c = d.dot(step) / (d.norm() * step.norm());
    if (c > best_cos || (c == best_cos && best >= 0 && x < best)) {
      best = x;
      best_cos = c;
    }
  }
  return best;
}

/** Alg. 2 lines 2-6 (or 7-11): grow from p through `towards` and then next_LR until blocked. */
template<typename Forest>
GrowthEnd
grow(const ReverseLinks* rev, index_t p, index_t towards, Forest& forest)
{
  index_t prev = p, cur = p, q = towards;
  while (q != cur) {
    if (!forest.isFree(q)) {
      const bool joinable = forest.isEnd(q);
      const index_t around =
        rev && cur != prev && !joinable ? aheadByReverseLink(forest, *rev, prev, cur) : -1;
      if (around < 0)
        return { cur, forest.valid(q) ? q : -1 };
      q = around;
    }
    forest.extend(cur, q);
    prev = cur;
    cur = q;
    q = forest.next(prev, cur);
  }
  return { cur, -1 };
}

/** §3.2.2: joins the ribbon end e to the ribbon it ran into, where that point is an end. */
template<typename Forest>
void
linkAt(const GrowthEnd& g, Forest& forest)
{
  if (g.blocked_by >= 0 && forest.isEnd(g.blocked_by) && forest.isEnd(g.end))
    forest.join(g.end, g.blocked_by);
}

/**
 * Points a start block holds: 4096 nodes are 128 KiB, which stays in a core's L2 cache; chosen
 * as measured: docs/tuning.md.
 */
constexpr std::size_t start_block = 4096;

/**
 * The order in which points start ribbons: pseudo-random from the seed, at two levels. The
 * points, in spatial order, are cut into blocks of start_block; the blocks come in a shuffled
 * order and the points of each block in a shuffled order. At the scale of a ribbon this is the
 * paper's random start order (§3.2); at the scale of the cache it is local, so that starting a
 * ribbon does not cost a cache miss. The blocks are also what threads grow ahead.
 */
class StartOrder
{
public:
  StartOrder(std::size_t n, std::uint64_t seed)
    : n_(n)
    , seed_(seed)
    , blocks_(detail::seededPermutation((n + start_block - 1) / start_block, seed))
  {
  }

  std::size_t blocks() const { return blocks_.size(); }

  /** The starts of the k-th block of the order, in their order. */
  void block(std::size_t k, std::vector<index_t>& starts) const
  {
    const index_t b = blocks_[k];
    const std::size_t first = static_cast<std::size_t>(b) * start_block;
    const std::size_t size = std::min(start_block, n_ - first);
    starts = detail::seededPermutation(size, seed_ ^ (0x9e3779b97f4a7c15ULL * (b + 1)));
    for (index_t& i : starts)
      i += static_cast<index_t>(first);
  }

private:
  std::size_t n_;
  std::uint64_t seed_;
  std::vector<index_t> blocks_;
};

/** Alg. 2 for one start on the shared forest, with §3.2.2's joins. */
inline void
growRibbon(const ReverseLinks* rev, index_t p, PathForest& forest)
{
  forest.start(p);
  const GrowthEnd front = grow(rev, p, forest.first(p), forest);
  const GrowthEnd back = grow(rev, p, forest.second(p), forest);
  linkAt(front, forest);
  linkAt(back, forest);
}

/**
 * Alg. 2 and §3.2.2 over the start blocks in their order, on `threads` threads with the same
 * result as on one (blocks_ahead.cpp).
 */
void growAll(const StartOrder& order,
             const ReverseLinks* rev,
             PathForest& forest,
             int threads,
             detail::LinkingCounts& counts);

/**
 * detail::linkRibbonsAllAhead's timing on one thread: every block grown ahead on the untouched
 * forest, then every block committed in order (blocks_ahead.cpp).
 */
void growAllAhead(const StartOrder& order,
                  const ReverseLinks* rev,
                  PathForest& forest,
                  detail::LinkingCounts& counts);

} // namespace linking
} // namespace pcl_ribbons
