/**
 * \file ribbon_io.h
 * \brief Ribbon files: PLY (saved and loaded back exactly) and VTK polylines (.vtp, for ParaView).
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
 * written as binary_little_endian; one file may hold the u-set, the v-set or both.
 */
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include <pcl_ribbons/ribbon_set.h>

namespace pcl_ribbons {

/** \brief Raised for a file that cannot be written, read, or is malformed; what() is a sentence. */
class RibbonFileError : public std::runtime_error
{
public:
  using std::runtime_error::runtime_error;
};

/** \brief What a ribbon file holds: positions, frames (same size) and one or two ribbon sets. */
struct RibbonFileContents
{
  std::vector<Eigen::Vector3f> xyz;
  pcl::PointCloud<RibbonFrame> frames;
  std::vector<RibbonSet> sets;
};

/** \brief Writes a ribbon PLY; the file appears whole or not at all. Throws RibbonFileError. */
void saveRibbonsPLY(const std::string& path, const RibbonFileContents& contents);

/** \brief Reads a ribbon PLY written by saveRibbonsPLY. Throws RibbonFileError. */
RibbonFileContents loadRibbonsPLY(const std::string& path);

/**
 * \brief Writes the ribbons as VTK XML polylines (one polyline a ribbon) with point data Normals,
 * u, v, scale and cell data direction. Throws RibbonFileError.
 */
void saveRibbonsVTP(const std::string& path, const RibbonFileContents& contents);

/** \brief Writes `bytes` to path through a temporary file renamed into place. */
void writeFileAtomically(const std::string& path, const std::string& bytes);

} // namespace pcl_ribbons
