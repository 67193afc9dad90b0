/**
 * \file estimation_params.h
 * \brief What the estimation (§3.1 of the paper) is asked to do, EstimationParams, and what it
 * found, EstimationReport: plain values, the same for RibbonEstimation and the tiled run.
 */
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/direction_field.h>
#include <pcl_ribbons/link_params.h>
#include <pcl_ribbons/types.h>

namespace pcl_ribbons {

/**
 * \brief The default k: within PCL users' usual 10-20, and enough for H_p's pruning to keep a
 * planar neighbourhood on a regular grid.
 */
inline constexpr int default_k_search = 12;
/** \brief The default wide neighbourhood (docs/design.md, "The wide neighbourhood"). */
inline constexpr int default_wide_k_search = 32;

/** \brief Where the normals are turned to (as pcl::NormalEstimation's viewpoint). */
enum class Orientation : std::uint8_t {
  none,         ///< unoriented, as the paper's normals (the default)
  viewpoint,    ///< towards EstimationParams::viewpoint
  sensor_origin ///< towards the input's sensor origin (a PCD's VIEWPOINT), read at compute time
};

/** \brief The parameters of the estimation stages (docs/design.md, "Stages"). */
struct EstimationParams
{
  /** H_p's nearest neighbours (setKSearch); 0 with a radius search. */
  int k = default_k_search;
  /** All neighbours within this radius instead of k nearest (setRadiusSearch); 0: k nearest. */
  double radius = 0.0;
  /**
   * The wide neighbourhood: the k-NN pass returns the max(k, wide_k) nearest; the weighted PCA
   * and the link candidates take them all, H_p stays the mean distance to the k nearest
   * (docs/design.md, "The wide neighbourhood"). 0 or at most k: the paper's one neighbourhood.
   */
  int wide_k = default_wide_k_search;
  /** Alg. 1 and the links of §3.1.3 (seed, link radius, rule, mutual links, alignment). */
  LinkParams links;
  /** What the frames follow (§6 of the paper) and how a field is estimated and smoothed. */
  DirectionField field = DirectionField::paper;
  FieldParams field_params;
  /** Strays (dust, flying pixels) get no frame (docs/design.md, "Input"). */
  bool reject_strays = true;
  /** Depth quantised in steps is mended before the frames (docs/design.md, "Input"). */
  bool mend_depth_steps = true;
  /** Normals carried by the point type are used as alpha3 where finite. */
  bool use_input_normals = true;
  Orientation orientation = Orientation::none;
  Eigen::Vector3f viewpoint = Eigen::Vector3f::Zero();
  /** Threads of the parallel stages; 0 uses every core. The result never depends on it. */
  thread_count threads = 0;

  /** \brief The neighbours one search returns: max(k, wide_k) with k nearest, 0 with a radius. */
  int searchedNeighbours() const { return k > 0 ? std::max(k, wide_k) : 0; }
};

/** \brief Wall-clock seconds of the stages of the last estimation. */
struct EstimationTimings
{
  double neighbours = 0.0; ///< spatial order and the k-NN (or radius) pass
  double frames = 0.0;     ///< depth steps, H_p, pruning, PCA, normal signs, strays, two layers
  double field = 0.0;      ///< the direction field (estimate and smooth); 0 for the paper's
  double alignment = 0.0;  ///< Alg. 1 frame alignment, the links of §3.1.3, orientation
  double total = 0.0;
  /** Every stage of the list by name, in the order run. */
  std::vector<std::pair<std::string, double>> stages;
};

/** \brief What the last estimation found, besides the frames: the input's troubles, timings. */
struct EstimationReport
{
  int threads_used = 0;
  std::size_t points = 0; ///< nodes: the finite points, each once
  std::size_t framed = 0; ///< nodes with a frame
  /** Neighbours one search returned (EstimationParams::searchedNeighbours); 0 with a radius. */
  std::size_t searched = 0;
  /** Nodes without a frame as strays (EstimationParams::reject_strays). */
  std::size_t strays = 0;
  /**
   * Nodes whose frame's neighbourhood lies along one line even over the wide neighbourhood (the
   * PCA's middle over its largest eigenvalue under 0.25): scan lines farther apart than the
   * search reaches, or a wire. Nodes with a given normal are not counted.
   */
  std::size_t linear = 0;
  /**
   * Of the sampled neighbourhoods (every 16th), the share holding two surfaces a little apart
   * (scans not registered onto each other), and their median distance apart over H_p.
   */
  double two_layer_share = 0.0;
  double two_layer_separation = 0.0;
  /**
   * Depth steps: of the sampled neighbourhoods, the share that is terraced along the sensor's
   * axis, their median step over H_p and roughness, and how many nodes were mended.
   */
  double depth_step_share = 0.0;
  double depth_step = 0.0;
  double depth_step_roughness = 0.0;
  std::size_t depth_steps_mended = 0;
  /**
   * Given normals: the share of neighbouring pairs facing opposite ways, and whether their signs
   * were dropped for it (no row oriented).
   */
  double normals_opposite_share = 0.0;
  bool normal_signs_dropped = false;
  /** floatStepOverSpacing (ribbon_statistics.h) of the points. */
  double float_step = 0.0;
  EstimationTimings timings;
};

/** \brief How a caution names its remedy: the library's call, or the tool's option. */
enum class RemedyStyle : std::uint8_t { library, tool };

/**
 * \brief The cautions a report calls for, a sentence each (no final full stop), in the order the
 * user should read them (strays, two layers, depth steps, normal signs, float steps or else linear
 * neighbourhoods): the one place they are written. RemedyStyle::library names the setters,
 * RemedyStyle::tool the options of pcd_to_ribbons.
 */
PCL_RIBBONS_EXPORT std::vector<std::string> estimationCautions(const EstimationReport& report,
                                                               RemedyStyle style);

} // namespace pcl_ribbons
