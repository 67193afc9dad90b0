/**
 * \file ribbon_render.h
 * \brief VTK for the strokes: polydata, offscreen PNG, and a PCLVisualizer layer that follows
 * the camera, and the .vtp writer. Part of the render component (pcl_ribbons::pcl_ribbons_render,
 * `find_package(pcl_ribbons COMPONENTS render)`); VTK types are only forward-declared here.
 */
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/pcl_ribbons_render_export.h>
#include <pcl_ribbons/stroke_geometry.h>

class vtkPolyData;
class vtkRenderWindow;
template<class T>
class vtkSmartPointer;

namespace pcl {
namespace visualization {
class PCLVisualizer;
}
} // namespace pcl

namespace pcl_ribbons {

/**
 * \brief Whether an X display can be opened (Debian's VTK renders through X only: run under
 * xvfb-run where there is no screen). On false, `why` says so in one sentence.
 */
PCL_RIBBONS_RENDER_EXPORT bool displayAvailable(std::string* why = nullptr);

/**
 * \brief Triangle strips as vtkPolyData: points and strips, and with `with_normals` the mesh's
 * normals as point normals. The renderers here leave the normals out and let VTK light each
 * triangle two-sided: VTK 9.1 lit the camera-facing point normals as if they faced away.
 */
PCL_RIBBONS_RENDER_EXPORT vtkSmartPointer<vtkPolyData> toPolyData(const StripMesh& mesh,
                                                                  bool with_normals = false);

/**
 * \brief Writes the ribbons as VTK XML polydata (.vtp) with VTK's own writer, binary, appended
 * and LZ4-compressed (chosen over zlib as measured: docs/tuning.md): it opens in ParaView (5.6
 * or later) with nothing to set. Points are the graph's nodes with point data `Normals` (the
 * active normals), `u`, `v`, `scale` and, where `rgb_by_row` holds three bytes per graph row,
 * `RGB` (unsigned char, 3 components); cells are one polyline a ribbon with cell data
 * `direction` (0 u, 1 v), `ribbon_id` (its index in its set) and `length` (points; a one-point
 * ribbon is a line from the point to itself, length 1). Where `origin` (what the graph's
 * coordinates are relative to, doubleCoordinatesOrigin in ribbon_io.h) is not zero, field data
 * `origin` (double, 3 components) holds it. Whole or not at all. Throws RibbonFileError, or
 * InvalidInputError for sets not grown on the graph.
 */
PCL_RIBBONS_RENDER_EXPORT void saveRibbonsVTP(
  const std::string& path,
  const RibbonGraph& graph,
  const std::vector<std::shared_ptr<const RibbonSet>>& sets,
  const std::vector<std::uint8_t>& rgb_by_row = {},
  const Eigen::Vector3d& origin = Eigen::Vector3d::Zero());

/** \brief An RGB image, top row first. */
struct Image
{
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;

  const std::uint8_t* pixel(int x, int y) const { return rgb.data() + 3 * (y * width + x); }
};

/** \brief Colours and size of a picture. */
struct RenderOptions
{
  int width = 800;
  int height = 800;
  Eigen::Vector3f paper{ 1.f, 1.f, 1.f };
  bool lit = false; ///< light the ink (the shaded style) instead of flat ink
};

/** \brief One set of strokes in one ink colour. */
struct StrokeLayer
{
  const StrokeGeometry* geometry;
  Eigen::Vector3f ink{ 0.f, 0.f, 0.f };
};

/** \brief Renders the layers offscreen for a camera. Throws RenderError without a display. */
PCL_RIBBONS_RENDER_EXPORT Image renderImage(const std::vector<StrokeLayer>& layers,
                                            const Camera& camera,
                                            const RenderOptions& options);

/**
 * \brief A picture drawn in parts (a cloud larger than memory, drawn a batch of ribbons at a
 * time): every part rendered off-screen with the same camera and the same depth range, and kept
 * where it lies nearer than what the parts before drew, so that the picture is the one a single
 * render of all the parts would give (hidden lines removed across parts by their depth). Memory: the
 * picture's colour and depth, and one part's strokes. Throws RenderError without a display.
 */
class PCL_RIBBONS_RENDER_EXPORT PictureInParts
{
public:
  /**
   * \brief `near` and `far` bound the depth, along the view, of everything any part will draw
   * (a box around the whole cloud gives them): they must be the same for every part.
   */
  PictureInParts(const Camera& camera, const RenderOptions& options, float near, float far);
  ~PictureInParts();
  PictureInParts(const PictureInParts&) = delete;
  PictureInParts& operator=(const PictureInParts&) = delete;
  /** \brief Renders one part's layers into the picture. */
  void draw(const std::vector<StrokeLayer>& layers);
  /** \brief The picture so far. */
  const Image& image() const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/**
 * \brief Writes an image as PNG, whole or not at all. Throws RenderError where the picture cannot
 * be encoded, and RibbonFileError where the file cannot be written.
 */
PCL_RIBBONS_RENDER_EXPORT void savePNG(const std::string& path, const Image& image);

/**
 * \brief Ribbons as a PCLVisualizer layer: two shapes, `id + "_ink"` and `id + "_paper"`, in the
 * visualizer's own shape map. Before each render it checks the camera and, where it moved,
 * rebuilds the stroke widths for the new view.
 */
class PCL_RIBBONS_RENDER_EXPORT RibbonStrokes
{
public:
  RibbonStrokes(std::shared_ptr<const StrokeSource> source, const StrokeParams& style);
  ~RibbonStrokes();
  RibbonStrokes(const RibbonStrokes&) = delete;
  RibbonStrokes& operator=(const RibbonStrokes&) = delete;

  /** \brief Adds the two shapes under `id`; false where the id is taken. */
  bool addToViewer(pcl::visualization::PCLVisualizer& viewer,
                   const std::string& id,
                   int viewport = 0);
  /** \brief Removes the shapes again. */
  void removeFromViewer();
  /** \brief New style or source: rebuilds at once. */
  void setStyle(const StrokeParams& style);
  void setSource(std::shared_ptr<const StrokeSource> source);
  void setInk(const Eigen::Vector3f& ink, const Eigen::Vector3f& paper, bool lit);
  const StrokeParams& style() const { return style_; }
  /** \brief Rebuilds for the viewer's current camera (called by itself when the camera moves). */
  void update();
  /** \brief Seconds the last rebuild took. */
  double lastRebuildSeconds() const { return last_rebuild_s_; }

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::shared_ptr<const StrokeSource> source_;
  StrokeParams style_;
  double last_rebuild_s_ = 0.0;
};

} // namespace pcl_ribbons
