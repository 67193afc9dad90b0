#pragma once

#include <pcl_ribbons/ribbon_estimation.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <type_traits>

#include <pcl/common/point_tests.h>
#include <pcl/type_traits.h>

#include <pcl_ribbons/detail/large_buffers.h>
#include <pcl_ribbons/ribbon_statistics.h>

namespace pcl_ribbons {

namespace detail {

class StageClock
{
public:
  double lap()
  {
    const auto now = std::chrono::steady_clock::now();
    const double s = std::chrono::duration<double>(now - last_).count();
    last_ = now;
    return s;
  }

private:
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

} // namespace detail

template<typename PointInT, typename PointOutT>
RibbonEstimation<PointInT, PointOutT>::RibbonEstimation()
{
  feature_name_ = "RibbonEstimation";
  k_ = default_k;
}

template<typename PointInT, typename PointOutT>
bool
RibbonEstimation<PointInT, PointOutT>::initCompute()
{
  if (!pcl::PCLBase<PointInT>::initCompute()) {
    PCL_ERROR("[pcl_ribbons::%s::compute] No input cloud was given.\n", getClassName().c_str());
    return false;
  }
  if (input_->empty() || indices_->empty()) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The input cloud is empty: nothing to estimate.\n",
              getClassName().c_str());
    this->deinitCompute();
    return false;
  }
  graph_.reset();
  if (surface_ && surface_ != input_) {
    PCL_ERROR("[pcl_ribbons::%s::compute] setSearchSurface() with a surface other than the input "
              "is not supported: links join input points only. Call setSearchSurface(nullptr) or "
              "pass the surface as the input.\n",
              getClassName().c_str());
    this->deinitCompute();
    return false;
  }
  if ((k_ > 0) == (search_radius_ > 0.0)) {
    PCL_ERROR(
      "[pcl_ribbons::%s::compute] Set exactly one of k (%d) and the search radius (%f) to a "
      "positive value.\n",
      getClassName().c_str(),
      k_,
      search_radius_);
    this->deinitCompute();
    return false;
  }
  if (normals_ && normals_->size() != input_->size()) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The normals (%zu) and the input cloud (%zu) differ in "
              "size.\n",
              getClassName().c_str(),
              static_cast<std::size_t>(normals_->size()),
              static_cast<std::size_t>(input_->size()));
    this->deinitCompute();
    return false;
  }
  if (field_ == DirectionField::input && (!directions_ || directions_->size() != input_->size())) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The input direction field needs setInputDirections() "
              "with one direction per input point (%zu given, %zu points).\n",
              getClassName().c_str(),
              directions_ ? static_cast<std::size_t>(directions_->size()) : std::size_t{ 0 },
              static_cast<std::size_t>(input_->size()));
    this->deinitCompute();
    return false;
  }
  if (field_params_.smoothing_iterations < 0 || field_params_.smoothing_neighbours < 0 ||
      field_params_.tensor_sweeps < 0 || field_params_.tensor_neighbours < 0 ||
      !(field_params_.data_weight >= 0.f) || !(field_params_.noise_factor >= 0.f)) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The field parameters must not be negative.\n",
              getClassName().c_str());
    this->deinitCompute();
    return false;
  }
  if (link_params_.alignment_neighbours < 0) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The alignment neighbours (%d) must not be negative.\n",
              getClassName().c_str(),
              link_params_.alignment_neighbours);
    this->deinitCompute();
    return false;
  }
  if (wide_k_ < 0) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The wide neighbourhood (%d) must not be negative.\n",
              getClassName().c_str(),
              wide_k_);
    this->deinitCompute();
    return false;
  }
  if (link_params_.link_radius_factor <= 0.f) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The link radius factor must be positive.\n",
              getClassName().c_str());
    this->deinitCompute();
    return false;
  }
  user_tree_ = static_cast<bool>(tree_);
  if (user_tree_)
    tree_->setInputCloud(input_, indices_);
  return true;
}

template<typename PointInT, typename PointOutT>
detail::PointRows
RibbonEstimation<PointInT, PointOutT>::gatherRows(
  std::vector<index_t>& order,
  std::vector<detail::DuplicateRow>& duplicates) const
{
  using detail::assignLarge;
  using detail::resizeLarge;
  detail::PointRows all;
  const std::size_t n = indices_->size();
  resizeLarge(all.xyz, n);
  resizeLarge(all.finite, n);
  for (std::size_t r = 0; r < n; ++r) {
    const PointInT& pt = (*input_)[(*indices_)[r]];
    all.finite[r] = detail::usablePoint(pt.x, pt.y, pt.z) ? 1 : 0;
    all.xyz[r] = pt.getVector3fMap();
  }
  detail::PointRows rows;
  order = detail::spatialOrder(all, &duplicates, &rows.xyz);
  assignLarge(rows.finite, order.size(), 1);
  return rows;
}

template<typename PointInT, typename PointOutT>
std::vector<Eigen::Vector3f>
RibbonEstimation<PointInT, PointOutT>::gatherNormals(const std::vector<index_t>& order,
                                                     bool& have) const
{
  std::vector<Eigen::Vector3f> normals;
  have = false;
  if (normals_) {
    normals.resize(order.size());
    for (std::size_t i = 0; i < order.size(); ++i)
      normals[i] = (*normals_)[(*indices_)[order[i]]].getNormalVector3fMap();
    have = true;
  }
  else if constexpr (pcl::traits::has_normal_v<PointInT>) {
    if (use_point_normals_) {
      normals.resize(order.size());
      for (std::size_t i = 0; i < order.size(); ++i)
        normals[i] = (*input_)[(*indices_)[order[i]]].getNormalVector3fMap();
      have = true;
    }
  }
  return normals;
}

template<typename PointInT, typename PointOutT>
detail::NeighbourTable
RibbonEstimation<PointInT, PointOutT>::searchWithUserTree(const std::vector<index_t>& order,
                                                          int search_k) const
{
  // The tree was given the indices, so it answers with cloud indices of indexed points only.
  std::vector<index_t> cloud_to_row(input_->size(), -1);
  for (std::size_t i = 0; i < order.size(); ++i)
    cloud_to_row[(*indices_)[order[i]]] = static_cast<index_t>(i);

  const std::size_t n = order.size();
  std::vector<pcl::Indices> found(n);
  std::vector<std::vector<float>> dist(n);
#pragma omp parallel for num_threads(threads_used_) schedule(dynamic, 256)
  for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(n); ++i) {
    const PointInT& query = (*input_)[(*indices_)[order[i]]];
    if (search_k > 0)
      tree_->nearestKSearch(query, search_k + 1, found[i], dist[i]);
    else
      tree_->radiusSearch(query, search_radius_, found[i], dist[i]);
  }

  detail::NeighbourTable table;
  table.offsets.assign(n + 1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    bool skipped = false;
    for (std::size_t j = 0; j < found[i].size(); ++j) {
      const auto at = found[i][j];
      if (at < 0 || static_cast<std::size_t>(at) >= cloud_to_row.size() ||
          !std::isfinite(dist[i][j]))
        continue; // a slot the search left empty
      const index_t q = cloud_to_row[at];
      if (q < 0)
        continue;
      if (!skipped && q == static_cast<index_t>(i)) {
        skipped = true;
        continue;
      }
      if (search_k > 0 &&
          table.indices.size() - table.offsets[i] >= static_cast<std::size_t>(search_k))
        break;
      table.indices.push_back(q);
      table.sqr_distances.push_back(dist[i][j]);
    }
    table.offsets[i + 1] = table.indices.size();
  }
  return table;
}

template<typename PointInT, typename PointOutT>
void
RibbonEstimation<PointInT, PointOutT>::computeFeature(PointCloudOut& output)
{
  detail::StageClock clock;
  timings_ = EstimationTimings{};
  threads_used_ = detail::resolveThreadCount(threads_);
  linear_points_ = 0;
  input_normals_opposite_ = 0.0;
  input_normal_signs_dropped_ = false;
  float_step_ = 0.0;
  stray_points_ = 0;
  two_layers_ = detail::TwoLayers{};
  depth_steps_ = detail::DepthSteps{};
  PCL_DEBUG("[pcl_ribbons::%s::compute] %zu points, %d threads.\n",
            getClassName().c_str(),
            static_cast<std::size_t>(indices_->size()),
            threads_used_);

  // Every stage runs on the finite points in spatial order (the graph's nodes); output rows are
  // written from the graph at the end.
  std::vector<index_t> order;
  std::vector<detail::DuplicateRow> duplicates; // one node a point (RibbonGraph)
  detail::PointRows rows = gatherRows(order, duplicates);
  // With k nearest, the frame's PCA and the links look at the wide neighbourhood; H_p at k.
  const int search_k = k_ > 0 ? std::max(k_, wide_k_) : 0;
  const detail::NeighbourTable neighbours =
    user_tree_ ? searchWithUserTree(order, search_k)
               : detail::searchNeighbours(
                   rows, detail::NeighbourQuery{ search_k, search_radius_ }, threads_used_);
  timings_.neighbours = clock.lap();

  bool have_normals = false;
  const std::vector<Eigen::Vector3f> normals = gatherNormals(order, have_normals);
  const detail::FrameScale frame_scale{ k_ > 0 ? static_cast<std::size_t>(k_) : 0 };
  // Depth quantised in steps coarser than the spacing (terraces): the frames are estimated on the
  // points moved onto their neighbourhoods' planes (docs/design.md, "Input", depth steps).
  const Eigen::Vector3f sensor_origin(input_->sensor_origin_.template head<3>());
  const Eigen::Vector3f sensor_axis = input_->sensor_orientation_ * Eigen::Vector3f::UnitZ();
  depth_steps_ = detail::depthSteps(rows, neighbours, frame_scale, sensor_origin, sensor_axis);
  detail::PointRows mended;
  if (mend_depth_steps_ && depth_steps_.mend())
    mended = detail::mendDepthSteps(
      rows, neighbours, frame_scale, sensor_origin, sensor_axis, threads_used_, depth_steps_);
  const detail::PointRows& framed_rows = depth_steps_.mended > 0 ? mended : rows;
  if (depth_steps_.mended > 0)
    PCL_WARN("[pcl_ribbons::%s::compute] The depths come in steps of about %.1f times the point "
             "spacing H_p along the sensor's axis (a Kinect or stereo camera at range) at %.0f%% "
             "of the neighbourhoods: the frames of %zu points were estimated on them moved onto "
             "their neighbourhood's plane, within their step. setDepthStepMending(false) "
             "estimates the steps as they are.\n",
             getClassName().c_str(),
             depth_steps_.step,
             100.0 * depth_steps_.share,
             depth_steps_.mended);
  detail::LocalFrames frames = detail::estimateLocalFrames(
    framed_rows, neighbours, have_normals ? &normals : nullptr, threads_used_, frame_scale);
  if (have_normals) // their signs may be the viewpoint's, not the surface's
    detail::checkGivenNormalSigns(rows,
                                  neighbours,
                                  frame_scale,
                                  Eigen::Vector3f(input_->sensor_origin_.template head<3>()),
                                  threads_used_,
                                  frames);
  if (reject_strays_) {
    stray_points_ = detail::rejectStrays(neighbours, frame_scale, threads_used_, frames);
    if (stray_points_ > 0)
      PCL_WARN("[pcl_ribbons::%s::compute] %zu %s far off the surface their neighbours "
               "sample (strays: dust, flying pixels): no frame and no links. "
               "setStrayRejection(false) frames them.\n",
               getClassName().c_str(),
               stray_points_,
               stray_points_ == 1 ? "point lies" : "points lie");
  }
  two_layers_ = detail::twoLayers(framed_rows, neighbours, frames);
  mended = detail::PointRows{}; // the moved points served the frames only
  if (two_layers_.share >= detail::two_layer_warning_share)
    PCL_WARN("[pcl_ribbons::%s::compute] %.1f%% of the neighbourhoods hold two surfaces about "
             "%.1f times the point spacing H_p apart (overlapping scans not registered onto each "
             "other, or both sides of a sheet thinner than the neighbourhood): the ribbons hop "
             "between them. Register the scans onto each other first (pcl::"
             "IterativeClosestPoint), or estimate each scan on its own.\n",
             getClassName().c_str(),
             100.0 * two_layers_.share,
             two_layers_.separation);
  timings_.frames = clock.lap();
  linear_points_ = frames.linearRows();
  if (frames.given_pairs > 0)
    input_normals_opposite_ =
      static_cast<double>(frames.given_opposite) / static_cast<double>(frames.given_pairs);
  input_normal_signs_dropped_ = frames.given_signs_dropped;
  if (input_normal_signs_dropped_)
    PCL_WARN("[pcl_ribbons::%s::compute] The input normals face opposite ways between %.1f%% of "
             "neighbouring points (at random, or turned towards the viewpoint on a surface seen "
             "from around, as PCL's NormalEstimation does): their directions are used, their "
             "signs are not.\n",
             getClassName().c_str(),
             100.0 * input_normals_opposite_);
  const auto framed = static_cast<std::size_t>(
    std::count(frames.valid.begin(), frames.valid.end(), std::uint8_t{ 1 }));

  if (field_ != DirectionField::paper) {
    std::vector<Eigen::Vector3f> directions;
    if (field_ == DirectionField::input) {
      directions.resize(order.size());
      for (std::size_t i = 0; i < order.size(); ++i) {
        const Direction& d = (*directions_)[(*indices_)[order[i]]];
        directions[i] = Eigen::Vector3f(d.dir_x, d.dir_y, d.dir_z);
      }
    }
    detail::estimateDirectionField(rows,
                                   neighbours,
                                   frames,
                                   field_,
                                   field_params_,
                                   field_ == DirectionField::input ? &directions : nullptr,
                                   threads_used_);
  }
  timings_.field = clock.lap();

  detail::Links links =
    detail::alignFramesAndLink(rows, neighbours, frames, link_params_, threads_used_);
  if (orient_) {
    const Eigen::Vector3f viewpoint =
      use_sensor_origin_ ? Eigen::Vector3f(input_->sensor_origin_.template head<3>()) : viewpoint_;
    detail::orientTowardsViewpoint(rows, viewpoint, frames, links);
  }
  timings_.alignment = clock.lap();

  auto graph = std::make_shared<RibbonGraph>(detail::assembleGraph(std::move(rows),
                                                                   std::move(frames),
                                                                   std::move(links),
                                                                   std::move(order),
                                                                   output.size(),
                                                                   threads_used_,
                                                                   duplicates));
  detail::writeFrameRows(*graph, output.data(), threads_used_);
  std::size_t valid = 0; // rows with a frame (a point's later rows have its first row's)
  for (std::size_t r = 0; r < output.size(); ++r)
    valid += output[r].valid;
  output.is_dense = valid == output.size();
  if (!output.is_dense)
    PCL_WARN("[pcl_ribbons::%s::compute] %zu of %zu points have no frame (valid = 0).\n",
             getClassName().c_str(),
             output.size() - valid,
             static_cast<std::size_t>(output.size()));
  // Positions rounded when they were stored as float (far from zero) make a lattice, which the
  // frames follow: said first, and the lines it makes are not said to be scan lines.
  float_step_ = floatStepOverSpacing(*graph);
  if (float_step_ >= float_step_warning)
    PCL_WARN("[pcl_ribbons::%s::compute] The coordinates lie so far from zero that a float's step "
             "there is %.2g times the points' median spacing H_p: their positions were rounded to "
             "it, and the frames follow the rounding. Keep them as double, or shift the cloud "
             "near zero, before it is stored as float.\n",
             getClassName().c_str(),
             float_step_);
  else if (linear_points_ > 0 && static_cast<double>(linear_points_) >
                                   linear_warning_share * static_cast<double>(framed)) {
    const std::string remedy =
      search_k > 0
        ? "the " + std::to_string(search_k) + " nearest reach; setWideK(" +
            std::to_string(2 * search_k) + ") reaches lines twice as far apart, a radius search any"
        : std::string("the search radius reaches; a larger radius reaches the next lines");
    PCL_WARN("[pcl_ribbons::%s::compute] %zu of %zu points have a neighbourhood along one line "
             "only: their normals are the noise's. The cloud's scan lines are farther apart than "
             "%s.\n",
             getClassName().c_str(),
             linear_points_,
             framed,
             remedy.c_str());
  }
  graph_ = std::move(graph);
  timings_.total =
    timings_.neighbours + timings_.frames + timings_.field + timings_.alignment + clock.lap();
}

} // namespace pcl_ribbons

#define PCL_INSTANTIATE_RibbonEstimation(T)                                                        \
  template class PCL_RIBBONS_EXPORT pcl_ribbons::RibbonEstimation<T, pcl_ribbons::RibbonFrame>;
