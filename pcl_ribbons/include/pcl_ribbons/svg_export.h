/**
 * \file svg_export.h
 * \brief The visible strokes as SVG paths, for print and pen plotters. Pure C++: no VTK, no
 * display.
 *
 * Each stroke's centre line (strokePolylines()) is projected with the camera; the parts hidden
 * by the occluder strips are cut away by a depth test against a z-buffer of the occluders
 * rasterised here; every visible piece becomes one `<path>` whose stroke-width is the piece's
 * mean projected width.
 */
#pragma once

#include <string>

#include <pcl_ribbons/stroke_geometry.h>

namespace pcl_ribbons {

/** \brief Page size (pixels = SVG user units, as the PNG of the same view) and colours. */
struct SvgOptions
{
  int width = 800;
  int height = 800;
  Eigen::Vector3f ink{ 0.f, 0.f, 0.f };
  Eigen::Vector3f paper{ 1.f, 1.f, 1.f };
  /** A point is visible when it lies at most this many H_p behind the nearest occluder. */
  float depth_tolerance = 1.0f;
  /** Stroke parts narrower than this many pixels are left out, as a rasteriser leaves them. */
  float min_width_px = 1.25f;
};

/** \brief Maps world points to pixels and depth, exactly as VTK's camera does. */
class PCL_RIBBONS_EXPORT Projection
{
public:
  Projection(const Camera& camera, int width, int height);
  /** \brief Pixel coordinates (x right, y down) and depth along the view axis. */
  Eigen::Vector3f operator()(const Eigen::Vector3f& p) const;
  /** \brief Pixels per world unit at a depth. */
  float pixelsPerUnit(float depth) const;

private:
  Eigen::Matrix3f rotation_;
  Eigen::Vector3f eye_;
  bool orthographic_;
  float focal_px_;
  float ortho_px_;
  float cx_, cy_;
};

/** \brief The SVG document of the strokes for a camera. */
PCL_RIBBONS_EXPORT std::string strokesToSVG(const StrokeSource& source,
                                            const Camera& camera,
                                            const StrokeParams& style,
                                            const SvgOptions& options);

/** \brief Writes it, whole or not at all. Throws RibbonFileError. */
PCL_RIBBONS_EXPORT void saveSVG(const std::string& path,
                                const StrokeSource& source,
                                const Camera& camera,
                                const StrokeParams& style,
                                const SvgOptions& options);

} // namespace pcl_ribbons
