/**
 * \file ribbon_set.h
 * \brief Ribbons (ordered lists of point indices) and the graph they are grown on.
 */
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <pcl/point_cloud.h>

#include <pcl_ribbons/ribbon_frame.h>

namespace pcl_ribbons {

/** \brief Which links a ribbon follows: u-ribbons Left/Right (alpha1), v-ribbons Up/Down. */
enum class RibbonDirection : std::uint8_t { u = 0, v = 1 };

/** \brief A read-only view of one ribbon: its point indices in order. */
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
 * \brief The u-ribbons or the v-ribbons of one cloud.
 *
 * Ribbons are stored back to back (`points`, split by `offsets`). For each point of the cloud,
 * `ribbon_of` and `position_of` say which ribbon it is in and where (-1 for a point in none).
 * A set made by RibbonLinker partitions the valid points: every valid point is in exactly one
 * ribbon, invalid points in none.
 */
struct RibbonSet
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

  /** \brief Empties the set and sizes the per-point maps for a cloud of `cloud_size` points. */
  void reset(RibbonDirection dir, std::size_t cloud_size);
  /** \brief Appends a ribbon and records where its points are. */
  void append(const index_t* first, std::size_t length);
  /** \brief Rebuilds ribbon_of and position_of from the ribbons, for `cloud_size` points. */
  void indexPoints(std::size_t cloud_size);
};

/**
 * \brief What ribbons are grown on: positions and the four links of every point, flat arrays
 * indexed like the RibbonFrame cloud.
 */
struct RibbonGraph
{
  std::vector<Eigen::Vector3f> xyz;
  std::vector<index_t> left, right, up, down;
  std::vector<float> scale;
  std::vector<std::uint8_t> valid;

  std::size_t size() const { return xyz.size(); }
  /** \brief Sizes every array for n points (contents unspecified). */
  void resize(std::size_t n);
  /** \brief Left/Right for u, Up/Down for v. */
  const std::vector<index_t>& first(RibbonDirection d) const
  {
    return d == RibbonDirection::u ? left : up;
  }
  const std::vector<index_t>& second(RibbonDirection d) const
  {
    return d == RibbonDirection::u ? right : down;
  }
  /** \brief next_LR (u) or next_UD (v): the point after b walking from a to b. */
  index_t next(RibbonDirection d, index_t a, index_t b) const;
};

/**
 * \brief A graph whose points are in spatial order, and where each came from. Linking walks the
 * graph point to point; in this order the walk stays in cache, which makes it several times
 * faster on large unorganized clouds. Made by orderSpatially(), or kept by RibbonEstimation
 * (setKeepOrderedGraph) at no extra cost, since it computes in this order anyway.
 */
struct OrderedGraph
{
  RibbonGraph graph;          ///< links renumbered to this order
  std::vector<index_t> order; ///< order[i]: the point of the original graph that is point i here
  std::size_t cloud_size = 0; ///< points of the original graph
};

/**
 * \brief The graph of a cloud and its frames (same size, as RibbonEstimation writes them without
 * indices; with indices, pass the extracted sub-cloud). Throws std::invalid_argument on a size
 * mismatch or a link out of range.
 */
template<typename PointT>
RibbonGraph makeRibbonGraph(const pcl::PointCloud<PointT>& cloud,
                            const pcl::PointCloud<RibbonFrame>& frames);

/** \brief The same from positions alone. */
RibbonGraph makeRibbonGraph(std::vector<Eigen::Vector3f> xyz,
                            const pcl::PointCloud<RibbonFrame>& frames);

/**
 * \brief next_LR over RibbonEstimation's output (§3.1.3, DESIGN.md item 6): the point after b when
 * walking from a to b along Left/Right. If Left(b) == a it is Right(b), if Right(b) == a it is
 * Left(b); otherwise whichever of Left(b), Right(b) lies farther on beyond b, seen from a (b itself
 * when going on would turn back). `cloud` gives the positions, one per frame row.
 */
template<typename PointT>
index_t nextLR(const pcl::PointCloud<RibbonFrame>& frames,
               const pcl::PointCloud<PointT>& cloud,
               index_t a,
               index_t b);

/** \brief next_UD: the same along Up/Down. */
template<typename PointT>
index_t nextUD(const pcl::PointCloud<RibbonFrame>& frames,
               const pcl::PointCloud<PointT>& cloud,
               index_t a,
               index_t b);

template<typename PointT>
index_t
nextLR(const pcl::PointCloud<RibbonFrame>& frames,
       const pcl::PointCloud<PointT>& cloud,
       index_t a,
       index_t b)
{
  const index_t l = frames[b].left, r = frames[b].right;
  return nextAfter(a,
                   l,
                   r,
                   cloud[a].getVector3fMap(),
                   cloud[b].getVector3fMap(),
                   cloud[l].getVector3fMap(),
                   cloud[r].getVector3fMap());
}

template<typename PointT>
index_t
nextUD(const pcl::PointCloud<RibbonFrame>& frames,
       const pcl::PointCloud<PointT>& cloud,
       index_t a,
       index_t b)
{
  const index_t u = frames[b].up, d = frames[b].down;
  return nextAfter(a,
                   u,
                   d,
                   cloud[a].getVector3fMap(),
                   cloud[b].getVector3fMap(),
                   cloud[u].getVector3fMap(),
                   cloud[d].getVector3fMap());
}

template<typename PointT>
RibbonGraph
makeRibbonGraph(const pcl::PointCloud<PointT>& cloud, const pcl::PointCloud<RibbonFrame>& frames)
{
  std::vector<Eigen::Vector3f> xyz(cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i)
    xyz[i] = cloud[i].getVector3fMap();
  return makeRibbonGraph(std::move(xyz), frames);
}

} // namespace pcl_ribbons
