// Linking in parallel (docs/design.md, "Linking in parallel"): threads grow start blocks ahead
// of their turn on an overlay of the shared forest and commit them in the start order, with
// one thread's ribbons.
#include "path_forest.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <optional>
#include <system_error>
#include <thread>

namespace pcl_ribbons {
namespace linking {
namespace {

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
    detail::assignLarge(held_, (shared.size() + 63) / 64, std::uint64_t{ 0 });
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
 * costs its thread more than the block grown in place (the hash table), so two threads are no
 * faster than one; chosen as measured: docs/tuning.md.
 */
constexpr int min_threads_ahead = 3;

} // namespace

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

/** The timing of detail::linkRibbonsAllAhead (path_forest.h). */
void
growAllAhead(const StartOrder& order,
             const ReverseLinks* rev,
             PathForest& forest,
             detail::LinkingCounts& counts)
{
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
}

} // namespace linking
} // namespace pcl_ribbons
