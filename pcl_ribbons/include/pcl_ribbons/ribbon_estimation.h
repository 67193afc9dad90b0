/**
 * \file ribbon_estimation.h
 * \brief RibbonEstimation: local frames and Left/Right/Up/Down connectivity (§3.1 of the paper).
 */
#pragma once

#include <cstdint>
#include <memory>
#include <type_traits>

#include <pcl/features/feature.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <pcl_ribbons/detail/stage_list.h>
#include <pcl_ribbons/direction_field.h>
#include <pcl_ribbons/estimation_params.h>
#include <pcl_ribbons/link_params.h>
#include <pcl_ribbons/point_types.h>
#include <pcl_ribbons/ribbon_frame.h>
#include <pcl_ribbons/ribbon_graph.h>

namespace pcl_ribbons {

/**
 * \brief Estimates, for every point, the frame of §3.1.1 (alpha1 = u, alpha2 = v, alpha3 = normal),
 * aligns the frames over the surface (Alg. 1) and links each point to its Left, Right, Up and Down
 * neighbours (§3.1.3).
 *
 * Used like pcl::NormalEstimation:
 * \code
 * pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
 * est.setInputCloud(cloud);
 * est.setKSearch(12);          // the default
 * est.setNumberOfThreads(0);   // all cores
 * pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
 * est.compute(frames);
 * std::shared_ptr<const pcl_ribbons::RibbonGraph> graph = est.getGraph(); // for the linker
 * \endcode
 *
 * The output has one row per input point (per index, where setIndices() was called), in the same
 * order, with the input's width and height when the whole cloud is used. The link fields hold row
 * numbers of the output. A row whose frame cannot be estimated (a NaN point, fewer than two
 * neighbours, all neighbours at the same place, a collinear neighbourhood) has valid = 0, NaN in
 * its float fields and links only to itself; the output's is_dense is then false.
 *
 * With setIndices() only the indexed points take part: they are the queries and also the only
 * candidates for neighbours, so the output is what the same call on the extracted sub-cloud gives.
 * setSearchSurface() with a surface other than the input is refused: compute() prints a PCL_ERROR
 * and leaves the output empty (links are between input points, so a separate surface has no
 * meaning here).
 *
 * Errors are reported as PCL's features report them: PCL_ERROR and an empty output.
 *
 * Besides the RibbonFrame cloud, compute() yields the RibbonGraph of the same frames (getGraph()),
 * the one value the linker, decimator, statistics and strokes take (docs/design.md, "Stages").
 *
 * Neighbours come from one parallel pass over a Morton-ordered copy of the points, the
 * max(k, wide k) nearest (EstimationParams::wide_k): on a grid of cells, with a nanoflann kd-tree
 * for the rows the grid cannot answer (FLANN for a radius search); exact, ties to the lower index.
 * Where setSearchMethod() was called, that search object is used instead, its queries run in an
 * OpenMP loop (PCL 1.13's own batch query is serial).
 *
 * Normals: where setInputNormals() was called, or PointInT carries normal_x/y/z, the given normal
 * (where finite and non-zero) is alpha3, the tangent frame is built around it and the row is
 * marked oriented. EstimationParams::use_input_normals = false ignores normals of the point type.
 *
 * The result depends on the input and the seed only, never on the thread count.
 */
template<typename PointInT, typename PointOutT = RibbonFrame>
class RibbonEstimation : public pcl::Feature<PointInT, PointOutT>
{
  static_assert(std::is_same<PointOutT, RibbonFrame>::value,
                "RibbonEstimation writes pcl_ribbons::RibbonFrame rows only: use "
                "pcl::PointCloud<pcl_ribbons::RibbonFrame> as its output");

public:
  using Ptr = pcl::shared_ptr<RibbonEstimation<PointInT, PointOutT>>;
  using ConstPtr = pcl::shared_ptr<const RibbonEstimation<PointInT, PointOutT>>;
  using PointCloudIn = typename pcl::Feature<PointInT, PointOutT>::PointCloudIn;
  using PointCloudOut = typename pcl::Feature<PointInT, PointOutT>::PointCloudOut;
  using Normals = pcl::PointCloud<pcl::Normal>;

  RibbonEstimation();

  /** \brief The default number of neighbours (EstimationParams::k). */
  static constexpr int default_k = default_k_search;
  /** \brief The default wide neighbourhood (EstimationParams::wide_k). */
  static constexpr int default_wide_k = default_wide_k_search;

  /**
   * \brief Every parameter of the stages at once (docs/design.md, "Stages"); k and the radius
   * are also what setKSearch and setRadiusSearch set.
   */
  void setParams(const EstimationParams& params)
  {
    params_ = params;
    k_ = params.k;
    search_radius_ = params.radius;
  }
  EstimationParams getParams() const
  {
    EstimationParams p = params_;
    p.k = k_;
    p.radius = search_radius_;
    return p;
  }

  /** \brief Use the k nearest neighbours (default 12); clears a radius set before. */
  void setKSearch(int k)
  {
    k_ = k;
    if (k > 0)
      search_radius_ = 0.0;
  }

  /** \brief Use every neighbour within radius r instead of k nearest; clears k when r > 0. */
  void setRadiusSearch(double radius)
  {
    search_radius_ = radius;
    if (radius > 0.0)
      k_ = 0;
  }

  /** \brief Threads for the parallel stages; 0 (the default) uses every core. */
  void setNumberOfThreads(thread_count threads) { params_.threads = threads; }

  /**
   * \brief Orient the normals towards a viewpoint (a scan's sensor position), as
   * pcl::NormalEstimation does: every frame is then `oriented`, and strokes draw one shaded strip.
   * Off by default: the paper's normals are unoriented (EstimationParams::orientation).
   */
  void setViewPoint(float vpx, float vpy, float vpz)
  {
    params_.viewpoint = Eigen::Vector3f(vpx, vpy, vpz);
    params_.orientation = Orientation::viewpoint;
  }
  /** \brief The viewpoint set (the origin if none). */
  void getViewPoint(float& vpx, float& vpy, float& vpz) const
  {
    vpx = params_.viewpoint.x();
    vpy = params_.viewpoint.y();
    vpz = params_.viewpoint.z();
  }

  /**
   * \brief The field of DirectionField::input: one direction per input point (same size as the
   * input cloud), projected onto each point's tangent plane; points whose direction is not
   * finite, zero or near their normal take their neighbours'.
   */
  void setInputDirections(const typename pcl::PointCloud<Direction>::ConstPtr& directions)
  {
    directions_ = directions;
  }

  /** \brief Oriented normals, one per input point (same size as the input cloud). */
  void setInputNormals(const typename Normals::ConstPtr& normals) { normals_ = normals; }

  /**
   * \brief The graph of the last compute(): the same frames and links, nodes in spatial order
   * (RibbonGraph::row maps them to output rows). Null before a successful compute(); each
   * compute() makes a new one, so a graph handed on is never changed behind its holder's back.
   */
  std::shared_ptr<const RibbonGraph> getGraph() const { return graph_; }

  /**
   * \brief What the last compute() found besides the frames: strays, two layers, depth steps,
   * linear neighbourhoods, float steps, the given normals' signs, threads and stage timings.
   * estimationCautions(getReport(), RemedyStyle::library) gives the warnings it printed.
   */
  const EstimationReport& getReport() const { return report_; }

protected:
  using pcl::Feature<PointInT, PointOutT>::feature_name_;
  using pcl::Feature<PointInT, PointOutT>::getClassName;
  using pcl::Feature<PointInT, PointOutT>::input_;
  using pcl::Feature<PointInT, PointOutT>::indices_;
  using pcl::Feature<PointInT, PointOutT>::k_;
  using pcl::Feature<PointInT, PointOutT>::search_radius_;
  using pcl::Feature<PointInT, PointOutT>::tree_;
  using pcl::Feature<PointInT, PointOutT>::surface_;
  using pcl::Feature<PointInT, PointOutT>::fake_surface_;

  /** \brief Checks the input once, like pcl::Feature's, but builds no search tree of its own. */
  bool initCompute() override;

  void computeFeature(PointCloudOut& output) override;

private:
  /** The indexed input rows, their given normals and directions, for the spatial order. */
  void gatherInput(detail::StageContext& ctx) const;
  detail::NeighbourTable searchWithUserTree(const std::vector<index_t>& order, int search_k) const;
  EstimationParams params_;
  EstimationReport report_;
  typename Normals::ConstPtr normals_;
  typename pcl::PointCloud<Direction>::ConstPtr directions_;
  bool user_tree_ = false;
  std::shared_ptr<const RibbonGraph> graph_;
};

} // namespace pcl_ribbons

#ifdef PCL_NO_PRECOMPILE
#include <pcl_ribbons/impl/ribbon_estimation.hpp>
#endif
