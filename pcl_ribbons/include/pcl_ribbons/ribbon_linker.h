/**
 * \file ribbon_linker.h
 * \brief RibbonLinker: partitions the points into u- and v-ribbons (§3.2, Alg. 2, §3.2.2).
 */
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>

#include <pcl_ribbons/ribbon_graph.h>

namespace pcl_ribbons {

/** \brief Parameters of RibbonLinker. */
struct LinkerParams
{
  /** Seed of the pseudo-random order in which points start ribbons (the paper's random starts). */
  std::uint64_t seed = 0x5eedULL;
  /**
   * Where next_LR runs into a point already in a ribbon, go on instead to a point in no ribbon
   * that names the current end as its Left or Right and lies ahead (within 60 degrees): the step
   * is still a link. Off is the paper's Alg. 2.
   */
  bool reverse_link_detours = true;
};

/**
 * \brief Grows one set of ribbons over the graph (Alg. 2) and links them end to end (§3.2.2).
 *
 * Each ribbon starts at a node in no ribbon (in a pseudo-random order from the seed: blocks of
 * 4096 consecutive nodes in shuffled order, each block's nodes shuffled, which at the scale of a
 * ribbon is a random order and, on a graph in spatial order, at the scale of the cache a local
 * one), grows towards Left (Up) and then Right (Down) with next_LR (next_UD) until the next node
 * is already in a ribbon or there is none; where that node is an end of another ribbon, the two
 * are joined. See LinkerParams::reverse_link_detours for the one departure from the paper.
 * Consecutive points of a ribbon are always linked, so separate objects are never joined.
 * Linear in the number of nodes, and the same for the same graph and seed on any number of
 * threads (0 = all cores): from three on, threads grow blocks of starts ahead and commit them in
 * the start order (docs/design.md, "Linking in parallel"). Throws InvalidInputError (errors.h) for
 * a graph whose arrays or links are inconsistent.
 */
PCL_RIBBONS_EXPORT RibbonSet linkRibbons(const RibbonGraph& graph,
                                         RibbonDirection direction,
                                         const LinkerParams& params = {},
                                         thread_count threads = 1);

namespace detail {

/** \brief What the threads of one linking did (for tests and benchmarks). */
struct LinkingCounts
{
  std::size_t blocks = 0;           ///< start blocks
  std::size_t blocks_ahead = 0;     ///< of them, grown ahead of their turn
  std::size_t ribbons_replayed = 0; ///< ribbons grown ahead and still right at their turn
  std::size_t ribbons_regrown = 0;  ///< ribbons grown ahead whose looks had changed by their turn
};

/**
 * \brief linkRibbons for a graph that holds positions, links and `valid` only (the other
 * arrays may be empty): the tiled pipeline's whole-cloud graph (tiled_ribbons.h). Checks the
 * links' range; throws InvalidInputError. `counts`, where given, receives what the threads did.
 */
PCL_RIBBONS_EXPORT RibbonSet linkRibbonsOnLinks(const RibbonGraph& graph,
                                                RibbonDirection direction,
                                                const LinkerParams& params = {},
                                                thread_count threads = 1,
                                                LinkingCounts* counts = nullptr);

/**
 * \brief For tests: linkRibbonsOnLinks with every start block grown ahead on the forest before
 * any block is committed, then committed in order, on one thread. It is a timing the threads may
 * take, the one with the most ribbons grown again, and its ribbons are linkRibbons' all the same.
 */
PCL_RIBBONS_EXPORT RibbonSet linkRibbonsAllAhead(const RibbonGraph& graph,
                                                 RibbonDirection direction,
                                                 const LinkerParams& params,
                                                 LinkingCounts& counts);

/**
 * \brief How both sets, linked at once, share `threads` (0 = all cores): u the larger half, v
 * the rest, each at least one.
 */
PCL_RIBBONS_EXPORT void shareThreads(thread_count threads, thread_count& u, thread_count& v);

} // namespace detail

/**
 * \brief PCL-style wrapper: set the graph, then compute one set or both. The graph is the only
 * input, so what compute() links is always the graph given last.
 */
class PCL_RIBBONS_EXPORT RibbonLinker
{
public:
  /** \brief The graph to link (RibbonEstimation::getGraph(), or makeRibbonGraph()). */
  void setInputGraph(std::shared_ptr<const RibbonGraph> graph);
  void setSeed(std::uint64_t seed) { params_.seed = seed; }
  void setReverseLinkDetours(bool on) { params_.reverse_link_detours = on; }
  /**
   * \brief Threads (0 = all cores). compute(u, v) grows the two sets at once, each on its share
   * (detail::shareThreads); the ribbons are the same on any number.
   */
  void setNumberOfThreads(thread_count threads) { threads_ = threads; }

  /** \brief One set. Throws InvalidInputError where no graph was given. */
  RibbonSet compute(RibbonDirection direction) const;
  /** \brief Both sets (independent, so the result is the same for any thread count). */
  void compute(RibbonSet& u, RibbonSet& v) const;

private:
  const RibbonGraph& graph() const;

  std::shared_ptr<const RibbonGraph> graph_;
  LinkerParams params_;
  thread_count threads_ = 0;
};

} // namespace pcl_ribbons
