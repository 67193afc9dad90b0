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

#include <pcl_ribbons/detail/estimation_stages.h>
#include <pcl_ribbons/direction_field.h>
#include <pcl_ribbons/link_params.h>
#include <pcl_ribbons/point_types.h>
#include <pcl_ribbons/ribbon_frame.h>
#include <pcl_ribbons/ribbon_graph.h>

namespace pcl_ribbons {

/** \brief Wall-clock seconds of each stage of the last compute(). */
struct EstimationTimings
{
  double neighbours = 0.0; ///< the batched k-NN (or radius) pass
  double frames = 0.0;     ///< H_p, pruning and weighted PCA
  double field = 0.0;      ///< the direction field (estimate and smooth); 0 for the paper's
  double alignment = 0.0;  ///< Alg. 1 frame alignment with the connectivity of §3.1.3
  double total = 0.0;
};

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
 * max(k, wide k) nearest (setWideK): on a grid of cells, with a nanoflann kd-tree for the rows
 * the grid cannot answer (FLANN for a radius search); exact, ties to the lower index.
 * Where setSearchMethod() was called, that search object is used instead, its queries run in an
 * OpenMP loop (PCL 1.13's own batch query is serial).
 *
 * Normals: where setInputNormals() was called, or PointInT carries normal_x/y/z, the given normal
 * (where finite and non-zero) is alpha3, the tangent frame is built around it and the row is
 * marked oriented. setUseInputNormals(false) ignores normals of the point type.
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

  /**
   * \brief The default number of neighbours: 12, within PCL users' usual 10-20 and enough for
   * H_p pruning to keep a planar neighbourhood on a regular grid (on a 1 x 1.7 grid k = 8 keeps
   * only the two collinear nearest).
   */
  static constexpr int default_k = 12;

  RibbonEstimation();

  /**
   * \brief The neighbours of a point's frame and links, with setKSearch(k): the k-NN pass returns
   * the max(k, wide_k) nearest; the weighted PCA (with its own H, their mean distance) and the
   * link candidates take them all, while H_p, the local spacing that link reach, stroke widths and
   * statistics scale with, stays the mean distance to the k nearest. Default 32: on random and
   * noisy sampling it doubles the ribbons' length (docs/design.md, "The wide neighbourhood"). 0 or
   * at most k: the paper's single k-neighbourhood. Ignored with a radius search.
   */
  static constexpr int default_wide_k = 32;

  void setWideK(int wide_k) { wide_k_ = wide_k; }
  int getWideK() const { return wide_k_; }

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
  void setNumberOfThreads(thread_count threads) { threads_ = threads; }
  /** \brief The thread count asked for (0 = all cores). */
  thread_count getNumberOfThreads() const { return threads_; }
  /** \brief How many threads the last compute() ran with. */
  int getNumberOfThreadsUsed() const { return threads_used_; }

  /**
   * \brief Points of the last compute() whose frame came from a neighbourhood along one line,
   * even over the whole wide neighbourhood (middle over largest PCA eigenvalue under 0.25): scan
   * lines farther apart than the wide_k nearest reach (a LiDAR's rings, a line scanner's lines),
   * or a wire. Their normals are the range noise's rather than the surface's. Points with a given
   * normal are not counted. Where they are more than linear_warning_share of the points with a
   * frame, compute() warns: a larger setWideK (or a radius search) reaches the next lines.
   */
  std::size_t getLinearNeighbourhoods() const { return linear_points_; }

  /**
   * \brief Of the pairs of neighbours (H_p's k nearest) that both had an input normal in the last
   * compute(), the share whose normals faced opposite ways; 0 without input normals. Where the
   * signs are at random (10% or more) or were each turned towards the viewpoint or the origin on a
   * surface seen from around (99% of the normals face it, 0.1% of the pairs or more opposite: PCL's
   * NormalEstimation on a closed object, 3.9% on bun_zipper; outward normals leave a few in ten
   * thousand), the input normals' directions are used but not their signs: no row is `oriented`
   * (a picture would shade whole regions from behind), and compute() warns.
   */
  double getInputNormalsOppositeShare() const { return input_normals_opposite_; }
  /** \brief Whether the last compute() used the input normals' directions but not their signs. */
  bool getInputNormalSignsDropped() const { return input_normal_signs_dropped_; }

  /**
   * \brief Strays (on by default): points far off the surface their neighbours sample (dust, flying
   * pixels, a registration's left-overs) get no frame (valid = 0, NaN, as a point with too few
   * neighbours has no normal in PCL) and so no links: ribbons through them drew wide black wedges.
   * A stray is 3 times farther from its k nearest than they are from theirs, or 4 times the
   * cloud's median H_p apart with a neighbourhood that is a volume, not a surface (surface
   * variation over 0.05), in two rounds. No point of bun_zipper or of random samplings of it is
   * one; on real scans a few in ten thousand (detail::rejectStrays; docs/design.md, "Input",
   * stray points). false frames every point.
   */
  void setStrayRejection(bool reject) { reject_strays_ = reject; }
  bool getStrayRejection() const { return reject_strays_; }
  /** \brief Points of the last compute() that were strays (setStrayRejection) and have no frame. */
  std::size_t getStrayPoints() const { return stray_points_; }

  /**
   * \brief Of the last compute()'s neighbourhoods (every 16th), the share holding two surfaces a
   * little apart, and their median distance apart over H_p (detail::twoLayers): overlapping scans
   * not registered onto each other, or both sides of a sheet thinner than the neighbourhood. The
   * normals hold, but links hop between the layers and the ribbons come out short; from
   * detail::two_layer_warning_share (3%) up, compute() warns. Under 1% on every clean or real
   * cloud measured, 12% on scans left 3 spacings apart (docs/design.md, "Input").
   */
  double getTwoLayerShare() const { return two_layers_.share; }
  double getTwoLayerSeparation() const { return two_layers_.separation; }

  /**
   * \brief Depth steps (on by default): where the depths along the sensor's axis (the input's
   * sensor_origin_ and sensor_orientation_; PCL's sensor looks along its +z) are quantised in steps
   * coarser than the points' spacing, as a Kinect or a stereo camera gives at range, the
   * neighbourhoods are terraces, and their normals face the sensor. Where a fifth of the sampled
   * neighbourhoods are terraced or more (and their points lie off the planes as rounding puts them,
   * detail::depth_step_roughness, not on them as a lathed model's rings of vertices do), the
   * frames are estimated on the points moved along the
   * axis onto their neighbourhood's plane, each within its own step (detail::mendDepthSteps; the
   * output keeps the input's positions). false estimates the terraces as they are.
   */
  void setDepthStepMending(bool mend) { mend_depth_steps_ = mend; }
  bool getDepthStepMending() const { return mend_depth_steps_; }
  /**
   * \brief Of the last compute()'s neighbourhoods (every 16th), the share that is terraced, the
   * median step over H_p there, and how many points the mending moved (0 under
   * detail::depth_step_share or with setDepthStepMending(false)).
   */
  double getDepthStepShare() const { return depth_steps_.share; }
  double getDepthStep() const { return depth_steps_.step; }
  /** \brief The median DepthTerrace::roughness of the terraced neighbourhoods (detail::depthSteps).
   */
  double getDepthStepRoughness() const { return depth_steps_.roughness; }
  std::size_t getDepthStepMended() const { return depth_steps_.mended; }

  /**
   * \brief floatStepOverSpacing (ribbon_statistics.h) of the last compute()'s points: from
   * float_step_warning up their positions were rounded when stored as float, and compute() warns.
   */
  double getFloatStepOverSpacing() const { return float_step_; }

  /** \brief Seed of the pseudo-random start order of frame alignment (default fixed). */
  void setSeed(std::uint64_t seed) { link_params_.seed = seed; }
  std::uint64_t getSeed() const { return link_params_.seed; }

  /**
   * \brief Link candidates are the neighbours within factor * H_p (default 2.5, about the end of
   * the wide neighbourhood; the paper's 1.0 leaves many points without Left or Right on irregular
   * sampling).
   */
  void setLinkRadiusFactor(float factor) { link_params_.link_radius_factor = factor; }
  float getLinkRadiusFactor() const { return link_params_.link_radius_factor; }

  /** \brief How Left/Right/Up/Down are chosen among the candidates (see LinkRule). */
  void setLinkRule(LinkRule rule) { link_params_.rule = rule; }
  LinkRule getLinkRule() const { return link_params_.rule; }

  /** \brief The pull towards the line of LinkRule::nearest_in_cone (default 32). */
  void setLateralWeight(float w) { link_params_.lateral_weight = w; }
  float getLateralWeight() const { return link_params_.lateral_weight; }

  /** \brief Mutual links where they can be (default on; see LinkParams::mutual_links). */
  void setMutualLinks(bool mutual) { link_params_.mutual_links = mutual; }
  bool getMutualLinks() const { return link_params_.mutual_links; }

  /** \brief Alg. 1 frame alignment on (default) or off (raw PCA frames). */
  void setFrameAlignment(bool align) { link_params_.align = align; }
  /**
   * \brief Alg. 1 carries each frame to the n nearest neighbours (default 6, parallel links) or,
   * with 0, along the links as the paper does (see LinkParams::alignment_neighbours).
   */
  void setAlignmentNeighbours(int n) { link_params_.alignment_neighbours = n; }
  int getAlignmentNeighbours() const { return link_params_.alignment_neighbours; }
  bool getFrameAlignment() const { return link_params_.align; }

  /**
   * \brief Orient the normals towards a viewpoint (a scan's sensor position), as
   * pcl::NormalEstimation does: every frame is then `oriented`, and strokes draw one shaded strip.
   * Off by default: the paper's normals are unoriented.
   */
  void setViewPoint(float vpx, float vpy, float vpz)
  {
    viewpoint_ = Eigen::Vector3f(vpx, vpy, vpz);
    orient_ = true;
    use_sensor_origin_ = false;
  }
  /** \brief The viewpoint set (the origin if none). */
  void getViewPoint(float& vpx, float& vpy, float& vpz) const
  {
    vpx = viewpoint_.x();
    vpy = viewpoint_.y();
    vpz = viewpoint_.z();
  }
  /** \brief Orient towards the input cloud's sensor_origin_ (read at compute time). */
  void useSensorOriginAsViewPoint()
  {
    orient_ = true;
    use_sensor_origin_ = true;
  }
  /** \brief Back to unoriented normals (the default). */
  void unsetViewPoint() { orient_ = false; }
  /** \brief Whether the normals will be oriented towards a viewpoint. */
  bool getOrientTowardsViewPoint() const { return orient_; }

  /**
   * \brief What the frames follow (§6 of the paper): Alg. 1's carried axis (the default), the
   * principal curvature directions, or a field given with setInputDirections(). With a field, u
   * is the field's direction (up to its sign, which Alg. 1 makes consistent) and v = n x u; the
   * output's k1, k2 are the principal curvatures along u and v with DirectionField::curvature.
   */
  void setDirectionField(DirectionField field) { field_ = field; }
  DirectionField getDirectionField() const { return field_; }
  /** \brief How a curvature or input field is estimated and smoothed. */
  void setFieldParams(const FieldParams& params) { field_params_ = params; }
  const FieldParams& getFieldParams() const { return field_params_; }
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
  /** \brief Whether normals carried by PointInT are used (default true). */
  void setUseInputNormals(bool use) { use_point_normals_ = use; }

  /**
   * \brief The graph of the last compute(): the same frames and links, nodes in spatial order
   * (RibbonGraph::row maps them to output rows). Null before a successful compute(); each
   * compute() makes a new one, so a graph handed on is never changed behind its holder's back.
   */
  std::shared_ptr<const RibbonGraph> getGraph() const { return graph_; }

  /** \brief Stage timings of the last compute(). */
  const EstimationTimings& getTimings() const { return timings_; }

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
  /** The finite points in spatial order; order[i] is the output row of internal row i. */
  detail::PointRows gatherRows(std::vector<index_t>& order,
                               std::vector<detail::DuplicateRow>& duplicates) const;
  std::vector<Eigen::Vector3f> gatherNormals(const std::vector<index_t>& order, bool& have) const;
  detail::NeighbourTable searchWithUserTree(const std::vector<index_t>& order, int search_k) const;
  thread_count threads_ = 0;
  int threads_used_ = 0;
  std::size_t linear_points_ = 0;
  double input_normals_opposite_ = 0.0;
  bool input_normal_signs_dropped_ = false;
  double float_step_ = 0.0;
  bool reject_strays_ = true;
  std::size_t stray_points_ = 0;
  detail::TwoLayers two_layers_;
  detail::DepthSteps depth_steps_;
  bool mend_depth_steps_ = true;
  bool use_point_normals_ = true;
  int wide_k_ = default_wide_k;
  LinkParams link_params_;
  typename Normals::ConstPtr normals_;
  DirectionField field_ = DirectionField::paper;
  FieldParams field_params_;
  typename pcl::PointCloud<Direction>::ConstPtr directions_;
  bool user_tree_ = false;
  EstimationTimings timings_;
  bool orient_ = false;
  bool use_sensor_origin_ = false;
  Eigen::Vector3f viewpoint_ = Eigen::Vector3f::Zero();
  std::shared_ptr<const RibbonGraph> graph_;
};

} // namespace pcl_ribbons

#ifdef PCL_NO_PRECOMPILE
#include <pcl_ribbons/impl/ribbon_estimation.hpp>
#endif
