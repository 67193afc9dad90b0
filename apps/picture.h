// The picture --png draws, in one place for pcd_to_ribbons and the Python module: the camera at
// the picture's size, and the strokes rendered off-screen. Defined in picture.cpp.
#pragma once

#include <pcl_ribbons/ribbon_render.h>
#include <pcl_ribbons/stroke_geometry.h>

#include "app_common.h"

namespace ribbons_app {

/**
 * The camera of a picture of `width` x `height` pixels of a graph: fittedCamera for that aspect,
 * with the picture's size (what StrokeParams::spacing is measured in); `choice`, if given, gets
 * fittedCamera's. Throws Failure(usage).
 */
pcl_ribbons::Camera pictureCamera(const pcl_ribbons::RibbonGraph& graph,
                                  const CameraOptions& options,
                                  int width,
                                  int height,
                                  CameraChoice* choice = nullptr);

/**
 * The strokes of `source` for `camera`, rendered off-screen at the camera's size: black ink on
 * white, or lit blue-grey ink for the shaded style. Throws RenderError (no display).
 */
pcl_ribbons::Image renderPicture(const pcl_ribbons::StrokeSource& source,
                                 const pcl_ribbons::Camera& camera,
                                 const pcl_ribbons::StrokeParams& style,
                                 pcl_ribbons::thread_count threads);

} // namespace ribbons_app
