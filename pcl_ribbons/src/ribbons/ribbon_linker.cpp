// RibbonLinker: grows the u- or v-ribbons over a RibbonGraph (§3.2, Alg. 2) and links them end to
// end (§3.2.2).
#include <pcl_ribbons/ribbon_linker.h>

#include <algorithm>
#include <optional>
#include <stdexcept>
#include <string>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/errors.h>

#include "estimation/stages.h"

namespace pcl_ribbons {

using detail::assignLarge;
using detail::reserveLarge;
using detail::resizeLarge;

namespace {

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
    assignLarge(nodes_, n, Node{ { -1, -1 }, -1 });
    resizeLarge(state_, n);
    for (std::size_t i = 0; i < n; ++i)
      state_[i] = g.valid[i] ? free_point : no_frame;
  }

  std::size_t size() const { return nodes_.size(); }
  const Node& operator[](index_t p) const { return nodes_[p]; }
  const Eigen::Vector3f& xyz(index_t p) const { return xyz_[p]; }
  index_t first(index_t p) const { return first_[p]; }
  index_t second(index_t p) const { return second_[p]; }
  bool isFree(index_t p) const { return state_[p] == free_point; }
  bool used(index_t p) const { return state_[p] == in_ribbon; }
  bool valid(index_t p) const { return state_[p] != no_frame; }
  /** An end of some ribbon (a single point is both ends). */
  bool isEnd(index_t p) const { return used(p) && nodes_[p].nbr[1] < 0; }

  /** next_LR (next_UD): the point after b walking from a to b. */
  index_t next(index_t a, index_t b) const { return graph_.next(dir_, a, b); }

  void start(index_t p)
  {
    state_[p] = in_ribbon;
    nodes_[p].other_end = p;
    ++ribbons_;
  }

  /** How many ribbons there are. */
  std::size_t ribbons() const { return ribbons_; }

  /** Adds q (in no ribbon) after the end e; returns q, the new end. */
  index_t extend(index_t e, index_t q)
  {
    const index_t far = nodes_[e].other_end;
    connect(e, q);
    state_[q] = in_ribbon;
    nodes_[q].other_end = far;
    nodes_[far].other_end = q;
    return q;
  }

  /** Joins the ribbons ending at a and b; refused (false) where they are one ribbon already. */
  bool join(index_t a, index_t b)
  {
    const index_t fa = nodes_[a].other_end, fb = nodes_[b].other_end;
    if (fa == b || a == b)
      return false;
    connect(a, b);
    nodes_[fa].other_end = fb;
    nodes_[fb].other_end = fa;
    --ribbons_;
    return true;
  }

  /** For flatten(): the far end of a ribbon already written is no longer a start. */
  void retire(index_t p) { state_[p] = free_point; }

private:
  void connect(index_t a, index_t b)
  {
    Node& na = nodes_[a];
    Node& nb = nodes_[b];
    na.nbr[na.nbr[0] < 0 ? 0 : 1] = b;
    nb.nbr[nb.nbr[0] < 0 ? 0 : 1] = a;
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
    assignLarge(offsets, n + 1, 0u);
    for (std::size_t x = 0; x < n; ++x)
      for (const index_t t : { forest.first(x), forest.second(x) })
        if (t != static_cast<index_t>(x))
          ++offsets[t];
    std::uint32_t sum = 0;
    for (std::size_t i = 0; i < n; ++i)
      offsets[i] = sum += offsets[i];
    offsets[n] = sum;
    resizeLarge(from, sum);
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
 * on the order of the reverse links.
 */
index_t
aheadByReverseLink(const PathForest& forest, const ReverseLinks& rev, index_t prev, index_t cur)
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
GrowthEnd
grow(const ReverseLinks* rev, index_t p, index_t towards, PathForest& forest)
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
void
linkAt(const GrowthEnd& g, PathForest& forest)
{
  if (g.blocked_by >= 0 && forest.isEnd(g.blocked_by) && forest.isEnd(g.end))
    forest.join(g.end, g.blocked_by);
}

/**
 * Writes the finished paths as ribbons, each ordered from its Left (Up) end to its Right (Down)
 * end.
 */
RibbonSet
flatten(RibbonDirection dir, PathForest& forest)
{
  const std::size_t n = forest.size();
  RibbonSet set;
  set.direction = dir;
  reserveLarge(set.points, n);
  set.offsets.reserve(forest.ribbons() + 1);
  for (std::size_t s = 0; s < n; ++s) {
    const auto start = static_cast<index_t>(s);
    if (!forest.isEnd(start))
      continue;
    const std::size_t first = set.points.size();
    int forward = 0;
    index_t prev = -1, cur = start;
    while (cur >= 0) {
      set.points.push_back(cur);
      if (prev >= 0)
        forward += forest.second(prev) == cur ? 1 : (forest.second(cur) == prev ? -1 : 0);
      const index_t a = forest[cur].nbr[0], b = forest[cur].nbr[1];
      const index_t nxt = a != prev ? a : b;
      prev = cur;
      cur = nxt;
    }
    forest.retire(prev);
    if (forward < 0)
      std::reverse(set.points.begin() + static_cast<std::ptrdiff_t>(first), set.points.end());
    set.offsets.push_back(set.points.size());
  }
  set.indexPoints(n);
  return set;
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
 * ribbon does not cost a cache miss.
 */
std::vector<index_t>
startOrder(std::size_t n, std::uint64_t seed)
{
  const std::size_t blocks = (n + start_block - 1) / start_block;
  std::vector<index_t> order;
  reserveLarge(order, n);
  std::vector<index_t> within;
  for (const index_t b : detail::seededPermutation(blocks, seed)) {
    const std::size_t first = static_cast<std::size_t>(b) * start_block;
    const std::size_t size = std::min(start_block, n - first);
    within = detail::seededPermutation(size, seed ^ (0x9e3779b97f4a7c15ULL * (b + 1)));
    for (const index_t i : within)
      order.push_back(static_cast<index_t>(first + i));
  }
  return order;
}

/** Alg. 2 and §3.2.2 on a checked graph, walking it in its node order (spatial for the
 * estimation's graph). */
RibbonSet
linkChecked(const RibbonGraph& g, RibbonDirection dir, const LinkerParams& params)
{
  PathForest forest(g, dir);
  const std::optional<ReverseLinks> reverse =
    params.reverse_link_detours ? std::optional<ReverseLinks>(std::in_place, forest) : std::nullopt;
  const ReverseLinks* rev = reverse ? &*reverse : nullptr;
  for (const index_t p : startOrder(g.size(), params.seed)) {
    if (!forest.isFree(p))
      continue;
    forest.start(p);
    const GrowthEnd front = grow(rev, p, forest.first(p), forest);
    const GrowthEnd back = grow(rev, p, forest.second(p), forest);
    linkAt(front, forest);
    linkAt(back, forest);
  }
  return flatten(dir, forest);
}

} // namespace

RibbonSet
linkRibbons(const RibbonGraph& g, RibbonDirection dir, const LinkerParams& params)
{
  g.check();
  return linkChecked(g, dir, params);
}

RibbonSet
detail::linkRibbonsOnLinks(const RibbonGraph& g, RibbonDirection dir, const LinkerParams& params)
{
  g.checkLinks();
  return linkChecked(g, dir, params);
}

void
RibbonLinker::setInputGraph(std::shared_ptr<const RibbonGraph> graph)
{
  graph_ = std::move(graph);
}

const RibbonGraph&
RibbonLinker::graph() const
{
  if (!graph_)
    throw InvalidInputError("RibbonLinker::compute: no graph was given (setInputGraph).");
  return *graph_;
}

RibbonSet
RibbonLinker::compute(RibbonDirection direction) const
{
  return linkRibbons(graph(), direction, params_);
}

void
RibbonLinker::compute(RibbonSet& u, RibbonSet& v) const
{
  const RibbonGraph& g = graph();
  g.check(); // here, once: an exception must not leave the parallel sections
  const int threads = detail::resolveThreadCount(threads_);
#pragma omp parallel sections num_threads(std::min(threads, 2))
  {
#pragma omp section
    u = linkChecked(g, RibbonDirection::u, params_);
#pragma omp section
    v = linkChecked(g, RibbonDirection::v, params_);
  }
}

} // namespace pcl_ribbons
