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
  if (params_.field == DirectionField::input &&
      (!directions_ || directions_->size() != input_->size())) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The input direction field needs setInputDirections() "
              "with one direction per input point (%zu given, %zu points).\n",
              getClassName().c_str(),
              directions_ ? static_cast<std::size_t>(directions_->size()) : std::size_t{ 0 },
              static_cast<std::size_t>(input_->size()));
    this->deinitCompute();
    return false;
  }
  if (params_.field_params.smoothing_iterations < 0 ||
      params_.field_params.smoothing_neighbours < 0 || params_.field_params.tensor_sweeps < 0 ||
      params_.field_params.tensor_neighbours < 0 || !(params_.field_params.data_weight >= 0.f) ||
      !(params_.field_params.noise_factor >= 0.f)) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The field parameters must not be negative.\n",
              getClassName().c_str());
    this->deinitCompute();
    return false;
  }
  if (params_.links.alignment_neighbours < 0) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The alignment neighbours (%d) must not be negative.\n",
              getClassName().c_str(),
              params_.links.alignment_neighbours);
    this->deinitCompute();
    return false;
  }
  if (params_.wide_k < 0) {
    PCL_ERROR("[pcl_ribbons::%s::compute] The wide neighbourhood (%d) must not be negative.\n",
              getClassName().c_str(),
              params_.wide_k);
    this->deinitCompute();
    return false;
  }
  if (params_.links.link_radius_factor <= 0.f) {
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
void
RibbonEstimation<PointInT, PointOutT>::gatherInput(detail::StageContext& ctx) const
{
  const std::size_t n = indices_->size();
  detail::PointRows& all = ctx.input;
  detail::resizeLarge(all.xyz, n);
  detail::resizeLarge(all.finite, n);
  for (std::size_t r = 0; r < n; ++r) {
    const PointInT& pt = (*input_)[(*indices_)[r]];
    all.finite[r] = detail::usablePoint(pt.x, pt.y, pt.z) ? 1 : 0;
    all.xyz[r] = pt.getVector3fMap();
  }
  if (normals_) {
    ctx.input_normals.resize(n);
    for (std::size_t r = 0; r < n; ++r)
      ctx.input_normals[r] = (*normals_)[(*indices_)[r]].getNormalVector3fMap();
  }
  else if constexpr (pcl::traits::has_normal_v<PointInT>) {
    if (params_.use_input_normals) {
      ctx.input_normals.resize(n);
      for (std::size_t r = 0; r < n; ++r)
        ctx.input_normals[r] = (*input_)[(*indices_)[r]].getNormalVector3fMap();
    }
  }
  if (params_.field == DirectionField::input) {
    ctx.input_directions.resize(n);
    for (std::size_t r = 0; r < n; ++r) {
      const Direction& d = (*directions_)[(*indices_)[r]];
      ctx.input_directions[r] = Eigen::Vector3f(d.dir_x, d.dir_y, d.dir_z);
    }
  }
  ctx.sensor_origin = input_->sensor_origin_.template head<3>();
  ctx.sensor_axis = input_->sensor_orientation_ * Eigen::Vector3f::UnitZ();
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
#pragma omp parallel for num_threads(report_.threads_used) schedule(dynamic, 256)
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
  const EstimationParams params = getParams();
  report_ = EstimationReport{};
  report_.threads_used = detail::resolveThreadCount(params.threads);
  PCL_DEBUG("[pcl_ribbons::%s::compute] %zu points, %d threads.\n",
            getClassName().c_str(),
            static_cast<std::size_t>(indices_->size()),
            report_.threads_used);

  // Every stage runs on the finite points in spatial order (the graph's nodes); output rows are
  // written from the graph at the end.
  detail::StageContext ctx;
  ctx.threads = report_.threads_used;
  gatherInput(ctx);
  if (user_tree_)
    ctx.search = [this, &params](detail::StageContext& c) {
      return searchWithUserTree(c.order, params.searchedNeighbours());
    };
  detail::runEstimationStages(params, ctx);
  const auto t0 = std::chrono::steady_clock::now();
  report_ = detail::reportOf(params, ctx);

  auto graph = std::make_shared<RibbonGraph>(detail::assembleGraph(std::move(ctx.rows),
                                                                   std::move(ctx.frames),
                                                                   std::move(ctx.links),
                                                                   std::move(ctx.order),
                                                                   output.size(),
                                                                   report_.threads_used,
                                                                   ctx.duplicates));
  detail::writeFrameRows(*graph, output.data(), report_.threads_used);
  std::size_t valid = 0; // rows with a frame (a point's later rows have its first row's)
  for (std::size_t r = 0; r < output.size(); ++r)
    valid += output[r].valid;
  output.is_dense = valid == output.size();
  report_.float_step = floatStepOverSpacing(*graph);
  for (const std::string& caution : estimationCautions(report_, RemedyStyle::library))
    PCL_WARN("[pcl_ribbons::%s::compute] %s.\n", getClassName().c_str(), caution.c_str());
  if (!output.is_dense)
    PCL_WARN("[pcl_ribbons::%s::compute] %zu of %zu points have no frame (valid = 0).\n",
             getClassName().c_str(),
             output.size() - valid,
             static_cast<std::size_t>(output.size()));
  graph_ = std::move(graph);
  report_.timings.total +=
    std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

} // namespace pcl_ribbons

#define PCL_INSTANTIATE_RibbonEstimation(T)                                                        \
  template class PCL_RIBBONS_EXPORT pcl_ribbons::RibbonEstimation<T, pcl_ribbons::RibbonFrame>;
