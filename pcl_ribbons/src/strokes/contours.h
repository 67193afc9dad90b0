// Internal to src/strokes: silhouettes as contour lines (StrokeParams::contours).
#pragma once

#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/stroke_geometry.h>

#include "stroke_layout.h"

namespace pcl_ribbons {
namespace strokes {

/**
 * A view's contour lines, appended to `ink` as strips of two vertices a point that face the eye
 * and are StrokeParams::contour_px wide on screen: the zero of n.v on the triangles of the links,
 * chained into polylines, and a short line along each edge of the data that is an outline.
 * Serial, so the same on any number of threads. contours.cpp.
 */
void appendContours(const detail::StrokeLayout& layout,
                    const RibbonGraph& g,
                    const Camera& camera,
                    const StrokeParams& style,
                    StripMesh& ink);

} // namespace strokes
} // namespace pcl_ribbons
