/**
 * \file ribbon_graph.h
 * \brief The one value between the stages: RibbonGraph (points, frames and links) and the
 * ribbon sets grown on it. Eigen and the standard library only.
 *
 * Data flow (docs/design.md, "Stages"): RibbonEstimation fills a RibbonFrame cloud for PCL users
 * and yields a RibbonGraph; the linker, the decimator, the statistics, the strokes and the files
 * take that graph (and ribbon sets over it) and nothing else.
 */
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/types.h>

namespace pcl_ribbons {

/** \brief A read-only view of one ribbon: its node indices in order. */
struct RibbonView
{
  const index_t* first = nullptr;
  std::size_t length = 0;

  const index_t* begin() const { return first; }
  const index_t* end() const { return first + length; }
  std::size_t size() const { return length; }
  index_t operator[](std::size_t i) const { return first[i]; }
  index_t front() const { return first[0]; }
  index_t back() const { return first[length - 1]; }
};

/**
 * \brief The u-ribbons or the v-ribbons of one graph.
 *
 * Ribbons are stored back to back (`points`, split by `offsets`); the indices are nodes of the
 * graph the set was grown on (RibbonGraph::row maps a node to its row of the RibbonFrame cloud).
 * For each node, `ribbon_of` and `position_of` say which ribbon it is in and where (-1 for a
 * node in none). A set made by RibbonLinker partitions the valid nodes.
 */
struct PCL_RIBBONS_EXPORT RibbonSet
{
  RibbonDirection direction = RibbonDirection::u;
  std::vector<index_t> points;
  std::vector<std::size_t> offsets{ 0 };
  std::vector<index_t> ribbon_of;
  std::vector<index_t> position_of;

  std::size_t size() const { return offsets.size() - 1; }
  bool empty() const { return size() == 0; }
  RibbonView operator[](std::size_t i) const
  {
    return RibbonView{ points.data() + offsets[i], offsets[i + 1] - offsets[i] };
  }

  /** \brief Empties the set and sizes the per-node maps for a graph of `nodes` nodes. */
  void reset(RibbonDirection dir, std::size_t nodes);
  /**
   * \brief Appends a ribbon and records where its points are; throws InvalidInputError (and
   * changes nothing) where it names a node outside the per-node maps (reset() sizes them).
   */
  void append(const index_t* first, std::size_t length);
  /** \brief Rebuilds ribbon_of and position_of from the ribbons, for `nodes` nodes. */
  void indexPoints(std::size_t nodes);
};

/**
 * \brief Points, their frames (§3.1.1) and their Left/Right/Up/Down links (§3.1.3), as flat
 * arrays indexed by node.
 *
 * Nodes are the finite points, in whatever order the stages run fastest (RibbonEstimation and
 * makeRibbonGraph() put them in spatial, Morton order); `row` maps each node to its row of the
 * RibbonFrame cloud (the input point, or index position with setIndices()), and `node` maps a row
 * back (-1 for a row without a node: a non-finite point). A point given more than once (the same
 * x, y and z in several rows, as merged scans have) is one node, at its first row: the later rows
 * map to that node too (node[r] names a node whose row is not r) and take its frame. Links are
 * nodes; a node links to itself where it has no such neighbour. Rows whose frame could not be
 * estimated are nodes with valid = 0, NaN frames and self links.
 */
struct PCL_RIBBONS_EXPORT RibbonGraph
{
  std::vector<Eigen::Vector3f> xyz;
  std::vector<Eigen::Vector3f> normal; ///< alpha3 (unoriented unless `oriented`)
  std::vector<Eigen::Vector3f> u;      ///< alpha1: u-ribbons follow it
  std::vector<Eigen::Vector3f> v;      ///< alpha2: v-ribbons follow it
  std::vector<float> scale;            ///< H_p
  std::vector<float> curvature;        ///< surface variation
  /**
   * Principal curvatures along u and v with DirectionField::curvature (k1 the larger in
   * magnitude), signed against the normal; NaN otherwise.
   */
  std::vector<float> k1, k2;
  std::vector<index_t> left, right, up, down;
  std::vector<std::uint8_t> valid;
  std::vector<std::uint8_t> oriented;
  std::vector<index_t> row;  ///< node -> row of the RibbonFrame cloud
  std::vector<index_t> node; ///< row -> node, -1 where the row has none
  /** \brief Rows that repeat an earlier row's point (their node's row is another). */
  std::size_t duplicateRows() const;

  /** \brief Nodes. */
  std::size_t size() const { return xyz.size(); }
  bool empty() const { return xyz.empty(); }
  /** \brief Rows of the RibbonFrame cloud the graph came from. */
  std::size_t rows() const { return node.size(); }
  /** \brief Sizes every node array for `nodes` nodes and the row map for `rows` rows. */
  void resize(std::size_t nodes, std::size_t rows);
  /** \brief A graph whose nodes are its rows (row and node the identity). */
  void resizeIdentity(std::size_t nodes);

  /** \brief Left/Right for u, Up/Down for v. */
  const std::vector<index_t>& first(RibbonDirection d) const
  {
    return d == RibbonDirection::u ? left : up;
  }
  const std::vector<index_t>& second(RibbonDirection d) const
  {
    return d == RibbonDirection::u ? right : down;
  }

  /**
   * \brief next_LR (§3.1.3, docs/design.md "next_LR"): the node after b when walking from a to
   * b along Left/Right. If Left(b) == a it is Right(b), if Right(b) == a it is Left(b); otherwise
   * whichever of Left(b), Right(b) lies farther on beyond b, seen from a (b itself when going on
   * would turn back).
   */
  index_t nextLR(index_t a, index_t b) const { return next(RibbonDirection::u, a, b); }
  /** \brief next_UD: the same along Up/Down. */
  index_t nextUD(index_t a, index_t b) const { return next(RibbonDirection::v, a, b); }
  /** \brief next_LR (u) or next_UD (v). */
  index_t next(RibbonDirection d, index_t a, index_t b) const
  {
    const index_t c1 = first(d)[b], c2 = second(d)[b];
    if (c1 == a)
      return c2;
    if (c2 == a)
      return c1;
    const Eigen::Vector3f step = xyz[b] - xyz[a];
    return (xyz[c1] - xyz[b]).dot(step) >= (xyz[c2] - xyz[b]).dot(step) ? c1 : c2;
  }

  /**
   * \brief Checks sizes and link ranges; throws InvalidInputError (errors.h) with a sentence
   * naming the first problem.
   */
  void check() const;
  /**
   * \brief The part of check() that linking needs (links and `valid` sized as the positions,
   * every link a node), for graphs that hold no more (the tiled pipeline's); throws as check().
   */
  void checkLinks() const;
  /** \brief Checks that `set` was grown on this graph (sizes, node range); throws as check(). */
  void checkSet(const RibbonSet& set) const;
  /** \brief check(), then checkSet() of each set (none may be null): what every consumer of a
   * graph and its sets (files, strokes) checks first. */
  void checkSets(const std::vector<std::shared_ptr<const RibbonSet>>& sets) const;
};

} // namespace pcl_ribbons
