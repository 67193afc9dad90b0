/**
 * \file detail/stage_list.h
 * \brief Internal: the estimation as one list of named stages over a tile, the whole cloud being
 * one tile (docs/design.md, "Stages"). RibbonEstimation and every tile of computeTiledRibbons
 * fill a StageContext and run the same list. Installed because RibbonEstimation's template
 * (PCL_NO_PRECOMPILE) calls it; not part of the API.
 */
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/detail/stage_values.h>
#include <pcl_ribbons/estimation_params.h>

namespace pcl_ribbons {
namespace detail {

/**
 * \brief A halo row whose tile was finished before this one (docs/design.md, "Tiles"): its final
 * frame and links, which this run keeps and continues.
 */
struct FinishedFrame
{
  index_t row = 0; ///< the halo row
  Eigen::Vector3f alpha1, alpha2, alpha3;
  bool valid = false, oriented = false;
  std::uint8_t mutual = 0; ///< bit s: link s (Right, Left, Up, Down) names the row back
  /** Link s as a row of this run's core where it lies there, else -1. */
  index_t core_link[4] = { -1, -1, -1, -1 };
};

/** \brief A finished row's free slot `slot` that core row `by` took mutually. */
struct ClaimedSlot
{
  index_t row;
  int slot;
  index_t by;
};

/**
 * \brief What a run knows of the cloud beyond its rows. The defaults are the whole cloud: every
 * row its own, the medians and shares of its own rows, nothing finished.
 */
struct TileScope
{
  /** Rows [0, core) are the tile's own; the rest are its halo. */
  std::size_t core = std::numeric_limits<std::size_t>::max();
  /** The median H_p the stray rule compares with (0: of the framed rows). */
  double cloud_median = 0.0;
  /** The cloud's depth steps, found on samples of it (null: found on these rows). */
  const DepthSteps* cloud_depth_steps = nullptr;
  /** Halo rows of finished tiles, in row order. */
  std::vector<FinishedFrame> finished;
  /**
   * Whether given normals' signs mean nothing, decided on samples of the whole cloud (-1:
   * decided on these rows; 0: kept; 1: dropped): every tile takes the one verdict.
   */
  int given_signs_dropped = -1;
};

/** \brief The one value every stage reads and writes. */
struct StageContext
{
  // In: the rows as given (one piece), or the nodes in their order already (`ordered`, a tile).
  PointRows input;
  std::vector<Eigen::Vector3f> input_normals;    ///< per input row; empty: none given
  std::vector<Eigen::Vector3f> input_directions; ///< per input row, for DirectionField::input
  bool ordered = false;
  Eigen::Vector3f sensor_origin = Eigen::Vector3f::Zero();
  Eigen::Vector3f sensor_axis = Eigen::Vector3f::UnitZ();
  int threads = 1;
  /** Where the search's float copy is centred (null: the middle of the rows' box). */
  const Eigen::Vector3f* search_centre = nullptr;
  /**
   * The neighbour search, where it is not searchNeighbours over the nodes: a user's search
   * object, or a tile's halo (which may append halo rows and fill `scope`).
   */
  std::function<NeighbourTable(StageContext&)> search;
  TileScope scope;

  // Spatial order: the nodes (the finite points, each once) and where they came from.
  std::vector<index_t> order; ///< node -> input row (one piece)
  std::vector<DuplicateRow> duplicates;
  PointRows rows;
  std::vector<Eigen::Vector3f> normals, directions; ///< per node, where given

  // The stages' results.
  NeighbourTable neighbours;
  FrameScale scale;
  DepthSteps depth_steps;
  PointRows mended; ///< the rows with their depth steps mended, for the frames only
  bool use_mended = false;
  LocalFrames frames;
  std::size_t strays = 0;
  TwoLayers two_layers;
  Links links;
  std::vector<index_t> preset;      ///< finished rows Alg. 1 started from, in order
  std::vector<ClaimedSlot> claimed; ///< finished rows' free slots taken by core rows
  EstimationTimings timings;

  /** The rows the frames are estimated on (mended where the depth steps were). */
  const PointRows& framedRows() const { return use_mended ? mended : rows; }
  std::size_t coreRows() const { return std::min(scope.core, rows.size()); }
};

/** \brief A stage: a function of the parameters and the context. */
using Stage = void (*)(const EstimationParams&, StageContext&);

struct NamedStage
{
  const char* name;
  Stage run;
};

/**
 * \brief The stages in the order they run: spatial order, neighbours, depth steps, frames,
 * given-normal signs, strays, two layers, direction field, alignment and links, orientation.
 */
PCL_RIBBONS_EXPORT const std::vector<NamedStage>& estimationStages();

/**
 * \brief Runs every stage of estimationStages() on `ctx`, timing each (ctx.timings). Throws
 * InvalidInputError for parameters a stage cannot take.
 */
PCL_RIBBONS_EXPORT void runEstimationStages(const EstimationParams& params, StageContext& ctx);

/**
 * \brief The report of a run over its core rows: counts, shares and timings (not float_step,
 * which needs the assembled graph).
 */
PCL_RIBBONS_EXPORT EstimationReport reportOf(const EstimationParams& params,
                                             const StageContext& ctx);

} // namespace detail
} // namespace pcl_ribbons
