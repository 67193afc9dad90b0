/**
 * \file direction_field.h
 * \brief Which direction field the frames follow (§6 of the paper: "ribbons along any direction
 * field") and its parameters. The point type of a user-given field, pcl_ribbons::Direction, is in
 * ribbon_frame.h.
 */
#pragma once

#include <cstdint>

namespace pcl_ribbons {

/** \brief What u (alpha1) follows; v is n x u. */
enum class DirectionField : std::uint8_t {
  /** Alg. 1: one seed's PCA axis carried over the surface (the paper's ribbons). */
  paper,
  /**
   * The principal curvature directions: u along the larger curvature in magnitude, v along the
   * smaller, from a quadric fitted to each point's wide neighbourhood, smoothed as a cross field
   * weighted by how distinct the two curvatures are (docs/design.md, "Direction fields").
   */
  curvature,
  /** A field the user gives (RibbonEstimation::setInputDirections, or dir_x dir_y dir_z). */
  input
};

/**
 * \brief How a curvature or input field is made; the defaults chosen as measured: docs/tuning.md.
 */
struct FieldParams
{
  /** Curvature: Jacobi sweeps averaging the shape tensors over the neighbours (0: the raw fit). */
  int tensor_sweeps = 5;
  /** ... over this many nearest neighbours (at most 32). */
  int tensor_neighbours = 32;
  /** Jacobi sweeps of the cross-field smoothing (0: the raw field, unsmoothed). */
  int smoothing_iterations = 8;
  /** Each sweep averages over this many nearest neighbours of a point (at most 32). */
  int smoothing_neighbours = 8;
  /**
   * The pull of a point's own raw direction against its neighbours' mean, at full confidence
   * (the confidence of a raw direction is between 0 and 1).
   */
  float data_weight = 0.1f;
  /**
   * A curvature direction counts as measured (confidence 1/2) where |k1 - k2| of the averaged
   * tensor is this many times its standard error (the spread of the tensors averaged); its u (the
   * larger magnitude) where | |k1| - |k2| | is.
   */
  float noise_factor = 3.0f;
  /**
   * Curvature: a cloud with more valid points than this is measured on an even sample of about
   * this many (every n-th point along the spatial order, neighbours of its own), and each point
   * takes the field of its nearest sample point; 0 measures every point. The field's scale is
   * then the sample's: on a dense cloud the wide neighbourhood (32 points) spans a tiny patch, and
   * its curvature follows the surface's bumps, so that strokes swirl (docs/design.md, "Direction
   * fields"); a picture needs no more field than this.
   */
  std::uint32_t max_points = 100000;
};

} // namespace pcl_ribbons
