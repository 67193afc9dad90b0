// The picture --png draws: its camera and its off-screen rendering (picture.h).
#include "picture.h"

namespace ribbons_app {

pcl_ribbons::Camera
pictureCamera(const pcl_ribbons::RibbonGraph& graph,
              const CameraOptions& options,
              int width,
              int height,
              CameraChoice* choice)
{
  pcl_ribbons::Camera camera =
    fittedCamera(graph, options, static_cast<float>(width) / static_cast<float>(height), choice);
  camera.width_px = width;
  camera.height_px = height;
  return camera;
}

pcl_ribbons::Image
renderPicture(const pcl_ribbons::StrokeSource& source,
              const pcl_ribbons::Camera& camera,
              const pcl_ribbons::StrokeParams& style,
              pcl_ribbons::thread_count threads)
{
  pcl_ribbons::StrokeGeometry geometry;
  pcl_ribbons::buildStrokes(source, camera, style, geometry, threads);
  geometry.scratch.release(); // one picture: its working buffers are not kept for a redraw
  pcl_ribbons::RenderOptions ro;
  ro.width = camera.width_px;
  ro.height = camera.height_px;
  ro.lit = style.style == pcl_ribbons::StrokeStyle::shaded;
  const Eigen::Vector3f ink = ro.lit ? Eigen::Vector3f(0.55f, 0.6f, 0.7f) : Eigen::Vector3f::Zero();
  return pcl_ribbons::renderImage({ { &geometry, ink } }, camera, ro);
}

} // namespace ribbons_app
