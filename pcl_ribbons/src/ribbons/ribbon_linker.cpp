// RibbonLinker: grows the u- or v-ribbons over a RibbonGraph (§3.2, Alg. 2) and links them end to
// end (§3.2.2), on one thread or, with the same result, on several (docs/design.md, "Linking in
// parallel"; path_forest.h, blocks_ahead.cpp).
#include <pcl_ribbons/ribbon_linker.h>

#include <algorithm>
#include <exception>
#include <optional>
#include <string>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/errors.h>

#include "path_forest.h"

namespace pcl_ribbons {

using namespace linking;

namespace {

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
  detail::reserveLarge(set.points, n);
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
 * Alg. 2 and §3.2.2 on a checked graph, walking it in its node order (spatial for the
 * estimation's graph): `schedule(order, reverse links, forest)` grows every start block.
 */
template<typename Schedule>
RibbonSet
linkChecked(const RibbonGraph& g,
            RibbonDirection dir,
            const LinkerParams& params,
            Schedule&& schedule)
{
  PathForest forest(g, dir);
  const std::optional<ReverseLinks> reverse =
    params.reverse_link_detours ? std::optional<ReverseLinks>(std::in_place, forest) : std::nullopt;
  schedule(StartOrder(g.size(), params.seed), reverse ? &*reverse : nullptr, forest);
  return flatten(dir, forest);
}

/** linkChecked on `threads` threads (growAll). */
RibbonSet
linkChecked(const RibbonGraph& g,
            RibbonDirection dir,
            const LinkerParams& params,
            thread_count threads,
            detail::LinkingCounts& counts)
{
  return linkChecked(
    g, dir, params, [&](const StartOrder& order, const ReverseLinks* rev, PathForest& forest) {
      growAll(order, rev, forest, detail::resolveThreadCount(threads), counts);
    });
}

} // namespace

RibbonSet
detail::linkRibbonsAllAhead(const RibbonGraph& g,
                            RibbonDirection dir,
                            const LinkerParams& params,
                            LinkingCounts& counts)
{
  g.checkLinks();
  return linkChecked(
    g, dir, params, [&](const StartOrder& order, const ReverseLinks* rev, PathForest& forest) {
      growAllAhead(order, rev, forest, counts);
    });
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
