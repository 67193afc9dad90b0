// RibbonLinker: grows the u- or v-ribbons over a RibbonGraph (§3.2, Alg. 2) and links them end to
// end (§3.2.2), on one thread or, with the same result, on several (docs/design.md, "Linking in
// parallel").
#include <pcl_ribbons/ribbon_linker.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <optional>
#include <stdexcept>
#include <mutex>
#include <string>
#include <system_error>
#include <thread>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/errors.h>

#include "estimation/stages.h"

namespace pcl_ribbons {

using detail::assignLarge;
using detail::reserveLarge;
using detail::resizeLarge;

namespace {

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

Seen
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
    assignLarge(nodes_, n, Node{ { -1, -1 }, -1 });
    resizeLarge(state_, n);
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

/** A point that a growth ahead looked at, and what it saw there. */
struct Look
{
  index_t point;
  Seen seen;
};

/**
 * The forest as a thread growing a block of starts ahead of its turn sees it (docs/design.md,
 * "Linking in parallel"): the shared forest as it was when read, under the block's own changes.
 * Those are kept in a hash table, and a bit a point says which points the table holds, so that
 * a look at a point the block has not changed costs no probe. It records what it saw of each
 * point outside the ribbon growing now (`looks`) and the points each ribbon took (`path`), for
 * the check and the replay at the block's turn.
 */
class ForestAhead
{
public:
  explicit ForestAhead(const PathForest& shared)
    : shared_(shared)
  {
    assignLarge(held_, (shared.size() + 63) / 64, std::uint64_t{ 0 });
    slots_.assign(std::size_t{ 1 } << bits_, Slot{});
  }

  /** Forgets the last block. */
  void clear()
  {
    for (const std::uint32_t i : taken_) {
      held_[static_cast<std::size_t>(slots_[i].point) / 64] = 0;
      slots_[i].point = -1;
    }
    taken_.clear();
    ribbon_ = 0;
    looks.clear();
    path.clear();
  }

  /** The next start: its points, once taken, are its own, and what it sees of them is not
   * recorded. */
  void beginRibbon() { ++ribbon_; }
  /** Off while the ends are joined: the joins are made again on the shared forest in turn. */
  void record(bool on) { recording_ = on; }

  // Alg. 2's questions and steps, as PathForest's.
  const Eigen::Vector3f& xyz(index_t p) const { return shared_.xyz(p); }
  index_t first(index_t p) const { return shared_.first(p); }
  index_t second(index_t p) const { return shared_.second(p); }
  index_t next(index_t a, index_t b) const { return shared_.next(a, b); }
  bool isFree(index_t p) { return look(p) == Seen::free_point; }
  bool valid(index_t p) { return look(p) != Seen::no_frame; }
  bool isEnd(index_t p) { return look(p) == Seen::end; }

  void start(index_t p)
  {
    Slot& s = write(p);
    s.state = in_ribbon;
    s.node.other_end = p;
    s.ribbon = ribbon_;
  }

  index_t extend(index_t e, index_t q)
  {
    index_t far;
    {
      Slot& se = write(e);
      far = se.node.other_end;
      attach(se.node, q);
    }
    {
      Slot& sq = write(q);
      attach(sq.node, e);
      sq.state = in_ribbon;
      sq.node.other_end = far;
      sq.ribbon = ribbon_;
    }
    write(far).node.other_end = q;
    path.push_back(q);
    return q;
  }

  bool join(index_t a, index_t b)
  {
    const index_t fa = write(a).node.other_end, fb = write(b).node.other_end;
    // -1: b was read as taken before its other end was stored; its turn makes the join again.
    if (fa < 0 || fb < 0 || fa == b || a == b)
      return false;
    attach(write(a).node, b);
    attach(write(b).node, a);
    write(fa).node.other_end = fb;
    write(fb).node.other_end = fa;
    return true;
  }

  std::vector<Look> looks;
  std::vector<index_t> path;

private:
  struct Slot
  {
    index_t point = -1;       ///< -1: empty
    std::uint32_t ribbon = 0; ///< the start that took the point; 0 where none of this block did
    Node node;
    State state;
  };

  static void attach(Node& n, index_t b) { n.nbr[n.nbr[0] < 0 ? 0 : 1] = b; }

  bool held(index_t p) const
  {
    return (held_[static_cast<std::size_t>(p) / 64] >> (static_cast<std::size_t>(p) % 64)) & 1u;
  }

  std::size_t slotOf(index_t p) const
  {
    return (static_cast<std::uint32_t>(p) * 0x9e3779b1u) >> (32 - bits_);
  }

  /** The slot of a held point. */
  Slot& find(index_t p)
  {
    const std::size_t mask = slots_.size() - 1;
    std::size_t i = slotOf(p);
    while (slots_[i].point != p)
      i = (i + 1) & mask;
    return slots_[i];
  }

  /** p's slot, made from the shared forest where the block has not changed p yet. */
  Slot& write(index_t p)
  {
    if (held(p))
      return find(p);
    if (2 * (taken_.size() + 1) > slots_.size())
      grow();
    const std::size_t mask = slots_.size() - 1;
    std::size_t i = slotOf(p);
    while (slots_[i].point >= 0)
      i = (i + 1) & mask;
    held_[static_cast<std::size_t>(p) / 64] |= std::uint64_t{ 1 }
                                               << (static_cast<std::size_t>(p) % 64);
    taken_.push_back(static_cast<std::uint32_t>(i));
    Slot& s = slots_[i];
    s.point = p;
    s.ribbon = 0;
    s.node = shared_.node(p);
    s.state = shared_.state(p);
    return s;
  }

  void grow()
  {
    std::vector<Slot> old(slots_.size() * 2);
    old.swap(slots_);
    ++bits_;
    const std::size_t mask = slots_.size() - 1;
    for (std::uint32_t& t : taken_) {
      std::size_t i = slotOf(old[t].point);
      while (slots_[i].point >= 0)
        i = (i + 1) & mask;
      slots_[i] = old[t];
      t = static_cast<std::uint32_t>(i);
    }
  }

  Seen look(index_t p)
  {
    if (!held(p)) {
      const Seen seen = shared_.seen(p);
      if (recording_)
        looks.push_back({ p, seen });
      return seen;
    }
    const Slot& s = find(p);
    const Seen seen = seenOf(s.state, s.node);
    if (recording_ && s.ribbon != ribbon_)
      looks.push_back({ p, seen });
    return seen;
  }

  const PathForest& shared_;
  std::vector<std::uint64_t> held_; ///< a bit a point: in the table
  std::vector<Slot> slots_;
  std::vector<std::uint32_t> taken_; ///< the slots in use
  unsigned bits_ = 15;
  std::uint32_t ribbon_ = 0;
  bool recording_ = true;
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
      const index_t a = forest.nbr(cur)[0], b = forest.nbr(cur)[1];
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
void
growRibbon(const ReverseLinks* rev, index_t p, PathForest& forest)
{
  forest.start(p);
  const GrowthEnd front = grow(rev, p, forest.first(p), forest);
  const GrowthEnd back = grow(rev, p, forest.second(p), forest);
  linkAt(front, forest);
  linkAt(back, forest);
}

/** One ribbon grown ahead: its start, its points and looks (ranges of ForestAhead's), its ends. */
struct RibbonAhead
{
  index_t start;
  std::uint32_t path_begin, path_back, path_end; ///< front [begin, back), back [back, end)
  std::uint32_t looks_begin, looks_end;
  GrowthEnd front, back;
};

/** A block's ribbons grown ahead of its turn, on the shared forest as it is now. */
void
growAhead(const std::vector<index_t>& starts,
          const ReverseLinks* rev,
          ForestAhead& ahead,
          std::vector<RibbonAhead>& grown)
{
  ahead.clear();
  grown.clear();
  for (const index_t p : starts) {
    ahead.beginRibbon();
    const auto looks_begin = static_cast<std::uint32_t>(ahead.looks.size());
    if (!ahead.isFree(p)) {
      ahead.looks.resize(looks_begin);
      continue;
    }
    const auto path_begin = static_cast<std::uint32_t>(ahead.path.size());
    ahead.start(p);
    const GrowthEnd front = grow(rev, p, ahead.first(p), ahead);
    const auto path_back = static_cast<std::uint32_t>(ahead.path.size());
    const GrowthEnd back = grow(rev, p, ahead.second(p), ahead);
    grown.push_back({ p,
                      path_begin,
                      path_back,
                      static_cast<std::uint32_t>(ahead.path.size()),
                      looks_begin,
                      static_cast<std::uint32_t>(ahead.looks.size()),
                      front,
                      back });
    ahead.record(false);
    linkAt(front, ahead);
    linkAt(back, ahead);
    ahead.record(true);
  }
}

/**
 * A block at its turn, after it grew ahead: each ribbon whose looks the shared forest still
 * shows is replayed (the same steps, the same joins made again), every other start grown anew.
 * Either way each start ends as growRibbon() would have left it.
 */
void
commitAhead(const std::vector<index_t>& starts,
            const ReverseLinks* rev,
            const std::vector<Look>& looks,
            const std::vector<index_t>& path,
            const std::vector<RibbonAhead>& grown,
            PathForest& forest,
            detail::LinkingCounts& counts)
{
  std::size_t j = 0;
  for (const index_t p : starts) {
    const RibbonAhead* r = j < grown.size() && grown[j].start == p ? &grown[j++] : nullptr;
    if (!forest.isFree(p))
      continue;
    const bool still =
      r && std::all_of(looks.begin() + r->looks_begin,
                       looks.begin() + r->looks_end,
                       [&](const Look& l) { return forest.seen(l.point) == l.seen; });
    if (!still) {
      growRibbon(rev, p, forest);
      if (r) // else an earlier ribbon of this block took it ahead, and grew otherwise here
        ++counts.ribbons_regrown;
      continue;
    }
    forest.start(p);
    index_t cur = p;
    for (std::uint32_t i = r->path_begin; i < r->path_back; ++i)
      cur = forest.extend(cur, path[i]);
    cur = p;
    for (std::uint32_t i = r->path_back; i < r->path_end; ++i)
      cur = forest.extend(cur, path[i]);
    linkAt(r->front, forest);
    linkAt(r->back, forest);
    ++counts.ribbons_replayed;
  }
}

/**
 * The fewest threads a set grows ahead on; with fewer it grows on one. A block grown ahead
 * costs its thread about twice the block grown in place (the hash table), and its commit a
 * tenth, so two threads are no faster than one; measured: docs/benchmarks.md, "Linking in
 * parallel".
 */
constexpr int min_threads_ahead = 3;

/**
 * Alg. 2 and §3.2.2 over the start blocks in their order, on `threads` threads with the same
 * result as on one (docs/design.md, "Linking in parallel"). A thread takes the next block; where
 * the blocks before it are done, it grows it on the shared forest, otherwise it grows it ahead
 * (ForestAhead), waits for its turn and commits it (commitAhead). Fewer than
 * min_threads_ahead threads grow on one.
 */
void
growAll(const StartOrder& order,
        const ReverseLinks* rev,
        PathForest& forest,
        int threads,
        detail::LinkingCounts& counts)
{
  const std::size_t blocks = order.blocks();
  counts.blocks += blocks;
  std::atomic<std::size_t> next{ 0 }, turn{ 0 };
  std::atomic<bool> failed{ false };
  std::exception_ptr error;
  std::mutex guard;
  const auto work = [&]() {
    detail::LinkingCounts mine;
    try {
      std::vector<index_t> starts;
      std::optional<ForestAhead> ahead;
      std::vector<RibbonAhead> grown;
      for (std::size_t k; !failed.load() && (k = next.fetch_add(1)) < blocks;) {
        order.block(k, starts);
        if (turn.load(std::memory_order_acquire) == k) {
          for (const index_t p : starts)
            if (forest.isFree(p))
              growRibbon(rev, p, forest);
        }
        else {
          if (!ahead)
            ahead.emplace(forest);
          growAhead(starts, rev, *ahead, grown);
          while (turn.load(std::memory_order_acquire) != k) {
            if (failed.load())
              return;
            std::this_thread::yield();
          }
          commitAhead(starts, rev, ahead->looks, ahead->path, grown, forest, mine);
          ++mine.blocks_ahead;
        }
        turn.store(k + 1, std::memory_order_release);
      }
    } catch (...) {
      const std::lock_guard<std::mutex> lock(guard);
      if (!error)
        error = std::current_exception();
      failed = true;
    }
    const std::lock_guard<std::mutex> lock(guard);
    counts.blocks_ahead += mine.blocks_ahead;
    counts.ribbons_replayed += mine.ribbons_replayed;
    counts.ribbons_regrown += mine.ribbons_regrown;
  };
  std::vector<std::thread> helpers;
  helpers.reserve(static_cast<std::size_t>(std::max(threads, 1))); // no throw between threads
  for (int t = 1;
       threads >= min_threads_ahead && t < threads && static_cast<std::size_t>(t) < blocks;
       ++t) {
    try {
      helpers.emplace_back(work);
    } catch (const std::system_error&) {
      break; // fewer threads give the same ribbons
    }
  }
  work();
  for (std::thread& t : helpers)
    t.join();
  if (error)
    std::rethrow_exception(error);
}

/** Alg. 2 and §3.2.2 on a checked graph, walking it in its node order (spatial for the
 * estimation's graph). */
RibbonSet
linkChecked(const RibbonGraph& g,
            RibbonDirection dir,
            const LinkerParams& params,
            thread_count threads,
            detail::LinkingCounts& counts)
{
  PathForest forest(g, dir);
  const std::optional<ReverseLinks> reverse =
    params.reverse_link_detours ? std::optional<ReverseLinks>(std::in_place, forest) : std::nullopt;
  growAll(StartOrder(g.size(), params.seed),
          reverse ? &*reverse : nullptr,
          forest,
          detail::resolveThreadCount(threads),
          counts);
  return flatten(dir, forest);
}

} // namespace

RibbonSet
detail::linkRibbonsAllAhead(const RibbonGraph& g,
                            RibbonDirection dir,
                            const LinkerParams& params,
                            LinkingCounts& counts)
{
  g.checkLinks();
  PathForest forest(g, dir);
  const std::optional<ReverseLinks> reverse =
    params.reverse_link_detours ? std::optional<ReverseLinks>(std::in_place, forest) : std::nullopt;
  const ReverseLinks* rev = reverse ? &*reverse : nullptr;
  const StartOrder order(g.size(), params.seed);
  struct Ahead
  {
    std::vector<index_t> starts;
    std::vector<RibbonAhead> grown;
    std::vector<Look> looks;
    std::vector<index_t> path;
  };
  std::vector<Ahead> blocks(order.blocks());
  ForestAhead ahead(forest);
  for (std::size_t k = 0; k < blocks.size(); ++k) {
    Ahead& b = blocks[k];
    order.block(k, b.starts);
    growAhead(b.starts, rev, ahead, b.grown);
    b.looks = ahead.looks;
    b.path = ahead.path;
  }
  for (const Ahead& b : blocks)
    commitAhead(b.starts, rev, b.looks, b.path, b.grown, forest, counts);
  counts.blocks += blocks.size();
  counts.blocks_ahead += blocks.size();
  return flatten(dir, forest);
}

RibbonSet
linkRibbons(const RibbonGraph& g,
            RibbonDirection dir,
            const LinkerParams& params,
            thread_count threads)
{
  g.check();
  detail::LinkingCounts counts;
  return linkChecked(g, dir, params, threads, counts);
}

RibbonSet
detail::linkRibbonsOnLinks(const RibbonGraph& g,
                           RibbonDirection dir,
                           const LinkerParams& params,
                           thread_count threads,
                           LinkingCounts* counts)
{
  g.checkLinks();
  LinkingCounts mine;
  return linkChecked(g, dir, params, threads, counts ? *counts : mine);
}

void
detail::shareThreads(thread_count threads, thread_count& u, thread_count& v)
{
  const int all = detail::resolveThreadCount(threads);
  u = static_cast<thread_count>((all + 1) / 2);
  v = static_cast<thread_count>(std::max(1, all / 2));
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
  return linkRibbons(graph(), direction, params_, threads_);
}

void
RibbonLinker::compute(RibbonSet& u, RibbonSet& v) const
{
  const RibbonGraph& g = graph();
  g.check(); // here, once: an exception must not leave the parallel sections
  thread_count tu, tv;
  detail::shareThreads(threads_, tu, tv);
  std::exception_ptr failed[2];
  const auto linkOne = [&](int which) {
    try {
      detail::LinkingCounts counts;
      if (which == 0)
        u = linkChecked(g, RibbonDirection::u, params_, tu, counts);
      else
        v = linkChecked(g, RibbonDirection::v, params_, tv, counts);
    } catch (...) {
      failed[which] = std::current_exception();
    }
  };
#pragma omp parallel sections num_threads(std::min(detail::resolveThreadCount(threads_), 2))
  {
#pragma omp section
    linkOne(0);
#pragma omp section
    linkOne(1);
  }
  for (const std::exception_ptr& e : failed)
    if (e)
      std::rethrow_exception(e);
}

} // namespace pcl_ribbons
