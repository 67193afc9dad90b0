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

#include <pcl_ribbons/ribbon_graph.h>

namespace pcl_ribbons {

/** \brief What a ribbon PLY holds: a graph and one or two ribbon sets over it. */
struct RibbonFileContents
{
  RibbonGraph graph;
  std::vector<RibbonSet> sets;
};

/**
 * \brief Writes a ribbon PLY: one vertex per row of the graph's RibbonFrame cloud (links and
 * ribbons as row numbers); the file appears whole or not at all. Throws RibbonFileError
 * (errors.h), or InvalidInputError for sets not grown on the graph.
 */
PCL_RIBBONS_EXPORT void saveRibbonsPLY(const std::string& path,
                                       const RibbonGraph& graph,
                                       const std::vector<std::shared_ptr<const RibbonSet>>& sets);

/**
 * \brief Reads a ribbon PLY written by saveRibbonsPLY: the graph (nodes in the same spatial order
 * RibbonEstimation uses, so the same ribbons) and its sets. Throws RibbonFileError.
 */
PCL_RIBBONS_EXPORT RibbonFileContents loadRibbonsPLY(const std::string& path);

} // namespace pcl_ribbons
