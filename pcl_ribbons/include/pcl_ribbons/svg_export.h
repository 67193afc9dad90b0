/**
 * \file svg_export.h
 * \brief The visible strokes as SVG paths, for print and pen plotters. Pure C++: no VTK, no
 * display.
 *
 * The ink strips the PNG draws (buildStrokes()) become their projected centre lines, each point's
 * width on screen the distance between its two projected corners (so foreshortening narrows a
 * stroke as in the PNG). Hidden parts are cut away by a depth test against a z-buffer of the
 * occluder strips rasterised here, half a segment at a time; every visible piece of about constant
 * width becomes one `<path>` of that width, thin ones included. Silhouette fins, which stand out
 * of the surface, are drawn as two lanes of half width so that an outer half shows alone. The
 * group asks for crisp edges, so a rasteriser samples pixel centres as the PNG's does: rasterised
 * by rsvg-convert, its ink matches the PNG's (as measured: docs/benchmarks.md).
 */
#pragma once

#include <memory>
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
  /**
   * A stroke segment is visible when its middle lies at most this many times its own length
   * behind the nearest occluder.
   */
  float depth_tolerance = 0.03f;
  /** Paths narrower than this many pixels are left out (0: every visible stroke, as the PNG). */
  float min_width_px = 0.f;
};

/** \brief The SVG document of the strokes for a camera. */
PCL_RIBBONS_EXPORT std::string strokesToSVG(const StrokeSource& source,
                                            const Camera& camera,
                                            const StrokeParams& style,
                                            const SvgOptions& options);

/**
 * \brief An SVG of strokes built in parts (buildMoreStrokes, a tiled run's batches of ribbons),
 * with hidden lines removed across all parts: first every part's occluders go into one z-buffer
 * (occlude), then every part's ink strips are cut against it (paths). The document is head(),
 * the paths of every part, tail(); strokesToSVG is the same with one part.
 */
class PCL_RIBBONS_EXPORT SvgInParts
{
public:
  SvgInParts(const Camera& camera, const StrokeParams& style, const SvgOptions& options);
  ~SvgInParts();
  SvgInParts(const SvgInParts&) = delete;
  SvgInParts& operator=(const SvgInParts&) = delete;
  /** \brief A part's occluder strips (StrokeGeometry::occluders) into the z-buffer. */
  void occlude(const StripMesh& occluders);
  /** \brief The paths of the visible pieces of a part's ink strips (StrokeGeometry::shaded). */
  std::string paths(const StripMesh& ink) const;
  /** \brief The document up to the strokes: the page, the paper and the ink's group. */
  std::string head() const;
  /** \brief The document's end. */
  static std::string tail();

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/** \brief Writes it, whole or not at all. Throws RibbonFileError. */
PCL_RIBBONS_EXPORT void saveSVG(const std::string& path,
                                const StrokeSource& source,
                                const Camera& camera,
                                const StrokeParams& style,
                                const SvgOptions& options);

} // namespace pcl_ribbons
