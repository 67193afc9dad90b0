/**
 * \file ribbon_linker.h
 * \brief RibbonLinker: partitions the points into u- and v-ribbons (§3.2, Alg. 2, §3.2.2).
 */
#pragma once

#include <cstdint>

#include <pcl_ribbons/ribbon_set.h>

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
 * Each ribbon starts at a point in no ribbon (in a pseudo-random order from the seed: blocks of
 * 4096 spatially ordered points in shuffled order, each block's points shuffled, which at the
 * scale of a ribbon is a random order and at the scale of the cache a local one), grows
 * towards Left (Up) and then Right (Down) with next_LR (next_UD) until the next point is already
 * in a ribbon or there is none; where that point is an end of another ribbon, the two are joined.
 * See LinkerParams::reverse_link_detours for the one departure from the paper. Consecutive points
 * of a ribbon are always linked, so separate objects are never joined. Linear in the number of
 * points, serial, and the same for the same graph and seed.
 */
RibbonSet linkRibbons(const RibbonGraph& graph,
                      RibbonDirection direction,
                      const LinkerParams& params = {});

/** \brief Builds the OrderedGraph of a graph (once, for both directions). */
OrderedGraph orderSpatially(const RibbonGraph& graph, int threads = 0);

/** \brief linkRibbons() on an ordered graph; the set's indices are those of the original graph. */
RibbonSet linkRibbons(const OrderedGraph& graph,
                      RibbonDirection direction,
                      const LinkerParams& params = {});

/**
 * \brief PCL-style wrapper: set the graph (or the cloud and frames), then compute both sets.
 */
class RibbonLinker
{
public:
  void setGraph(RibbonGraph graph)
  {
    graph_ = std::move(graph);
    ordered_ = OrderedGraph{};
  }
  /** \brief A graph already in spatial order (RibbonEstimation::getOrderedGraph()): no reordering.
   */
  void setOrderedGraph(OrderedGraph graph) { ordered_ = std::move(graph); }
  template<typename PointT>
  void setInput(const pcl::PointCloud<PointT>& cloud, const pcl::PointCloud<RibbonFrame>& frames)
  {
    graph_ = makeRibbonGraph(cloud, frames);
  }
  void setSeed(std::uint64_t seed) { params_.seed = seed; }
  void setReverseLinkDetours(bool on) { params_.reverse_link_detours = on; }
  const LinkerParams& getParams() const { return params_; }
  const RibbonGraph& getGraph() const { return graph_; }

  /** \brief One set. */
  RibbonSet compute(RibbonDirection direction) const
  {
    return ordered_.order.empty() ? linkRibbons(graph_, direction, params_)
                                  : linkRibbons(ordered_, direction, params_);
  }
  /**
   * \brief Both sets, ordering the graph once. With two or more threads the two sets grow at
   * the same time (they are independent, so the result is the same).
   */
  void compute(RibbonSet& u, RibbonSet& v) const;

  /** \brief Threads (0 = all cores); the two sets can use two. */
  void setNumberOfThreads(unsigned int threads) { threads_ = threads; }

private:
  RibbonGraph graph_;
  OrderedGraph ordered_;
  LinkerParams params_;
  unsigned int threads_ = 0;
};

} // namespace pcl_ribbons
