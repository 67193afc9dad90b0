/**
 * \file ribbon_io.h
 * \brief Ribbon PLY files: saved and loaded back exactly.
 *
 * The PLY layout is part of the interface:
 * \code
 * element vertex N
 *   property float x, y, z, then the RibbonFrame fields with their PCD names and types
 *   (normal_x .. v_z, scale, curvature: float; left right up down: int; valid oriented: uchar)
 * element ribbon M
 *   property uchar direction            (0 = u, 1 = v)
 *   property list int int vertex_indices
 * \endcode
 * written as binary_little_endian; one file may hold the u-set, the v-set or both. For ParaView
 * and VTK write a .vtp with saveRibbonsVTP() (ribbon_render.h, the render component).
 */
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/ribbon_graph.h>

namespace pcl_ribbons {

/** \brief What a ribbon PLY holds: a graph and one or two ribbon sets over it. */
struct RibbonFileContents
{
  RibbonGraph graph;
  std::vector<RibbonSet> sets;
  /** The origin the file's coordinates are relative to (its `comment origin`); 0 without one. */
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
};

/**
 * \brief The origin that x, y, z stored as double are read relative to, so that they keep their
 * precision as floats (a survey's coordinates, hundreds of kilometres from zero, are not even
 * centimetres apart as floats): the first finite point rounded to whole units where one of its
 * coordinates lies more than 1000 units from zero, else zero (a cloud near the origin stays where
 * it is). `first` is that point (all zero where there is none). The command-line tools, the
 * FilePointSource and the CloudPointSource use it; the outputs record it (`comment origin` in a
 * ribbon PLY, an `origin` field in a VTP, `origin` in the tool's statistics).
 */
PCL_RIBBONS_EXPORT Eigen::Vector3d doubleCoordinatesOrigin(const Eigen::Vector3d& first);

/**
 * \brief Writes a ribbon PLY: one vertex per row of the graph's RibbonFrame cloud (links and
 * ribbons as row numbers); the file appears whole or not at all. Throws RibbonFileError
 * (errors.h), or InvalidInputError for sets not grown on the graph.
 */
PCL_RIBBONS_EXPORT void saveRibbonsPLY(const std::string& path,
                                       const RibbonGraph& graph,
                                       const std::vector<std::shared_ptr<const RibbonSet>>& sets);

/**
 * \brief As above, with the origin the graph's coordinates are relative to (the input's own
 * coordinates are x + origin): written as `comment origin X Y Z` where it is not zero.
 */
PCL_RIBBONS_EXPORT void saveRibbonsPLY(const std::string& path,
                                       const RibbonGraph& graph,
                                       const std::vector<std::shared_ptr<const RibbonSet>>& sets,
                                       const Eigen::Vector3d& origin);

/**
 * \brief Reads a ribbon PLY written by saveRibbonsPLY: the graph (nodes in the same spatial order
 * RibbonEstimation uses, so the same ribbons), its sets and its origin. Throws RibbonFileError.
 */
PCL_RIBBONS_EXPORT RibbonFileContents loadRibbonsPLY(const std::string& path);

} // namespace pcl_ribbons
