// --png of a tiled run (docs/design.md, "Pictures from tiles"): the rows' frames kept in a
// scratch file, the camera fitted on the rows, the ribbons drawn a batch at a time into one
// picture whose depth all batches share. Memory: the picture, one batch and a sample of positions.
// --svg too: each batch's occluders go into one z-buffer and its ink strips to a scratch file,
// cut against the whole picture's depth at the end.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <pcl_ribbons/ribbon_render.h>
#include <pcl_ribbons/stroke_geometry.h>
#include <pcl_ribbons/tiled_ribbons.h>

#include "app_common.h"

namespace ribbons_app {

/** What the picture of a tiled run is drawn with. */
struct TiledPictureOptions
{
  CameraOptions camera;
  int width = 800, height = 800;
  pcl_ribbons::StrokeParams style;
  SilhouetteLines lines = SilhouetteLines::by_camera; ///< drawnStyle's, once the camera is fitted
  bool want_u = true, want_v = true; ///< the sets the tiled run makes
  pcl_ribbons::thread_count threads = 0;
  std::string work_dir = "/tmp"; ///< where the rows' frames wait (a file unlinked at once)
  /** Points of ribbons drawn at a time: what a batch's strokes and their halo are built from. */
  std::size_t batch_points = 1u << 20;
  bool png = true;  ///< draw the picture (an off-screen render: a display)
  bool svg = false; ///< keep the strokes for writeSvg (no display)
};

/**
 * Takes a tiled run's result as a TiledRibbonWriter does (begin, frames, ribbons, commit) and
 * draws it. Throws Failure, RenderError (no display) and RibbonFileError (the scratch file).
 */
class TiledPicture
{
public:
  explicit TiledPicture(const TiledPictureOptions& options);
  ~TiledPicture();
  void begin(std::uint64_t rows);
  void frames(const pcl_ribbons::FrameRow* rows, std::size_t count);
  void ribbon(pcl_ribbons::RibbonDirection direction,
              const pcl_ribbons::index_t* rows,
              std::size_t count);
  /** Draws what is left; the picture is then image(). */
  void finish();
  /** The picture (options.png). */
  const pcl_ribbons::Image& image() const;
  /**
   * After finish (options.svg): the visible strokes of every batch as one SVG at `path` (an
   * AtomicFile), hidden lines removed against the depth of all batches (SvgInParts).
   */
  void writeSvg(const std::string& path);
  /** The camera the picture is drawn with (known once the first ribbon came, or at finish). */
  const pcl_ribbons::Camera& camera() const;
  /** Which camera that is, and why (the tool's first line). */
  const CameraChoice& cameraChoice() const;
  /** Whether the silhouettes are contour lines (drawnStyle); after the first ribbons. */
  bool contours() const;
  /** Seconds spent drawing (the camera's fit, the batches' graphs, strokes and renders). */
  double seconds() const;
  /** After finish: the depths of the valid rows along the camera's view (for --save-camera). */
  DepthSpan depthSpan() const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

} // namespace ribbons_app
