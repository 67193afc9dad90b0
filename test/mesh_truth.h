// Ground truth for pictures from a mesh (bun_zipper.ply has faces): the mesh's visible silhouette
// lines rendered by VTK with the camera the tools fit, and scores of a picture's ink against them.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include <vtkActor.h>
#include <vtkCamera.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPLYReader.h>
#include <vtkPNGReader.h>
#include <vtkPolyData.h>
#include <vtkPolyDataMapper.h>
#include <vtkPolyDataSilhouette.h>
#include <vtkProperty.h>
#include <vtkRenderWindow.h>
#include <vtkRenderer.h>
#include <vtkWindowToImageFilter.h>

#include <pcl_ribbons/stroke_geometry.h>

namespace mesh_truth {

/** A boolean mask, top row first. */
struct Mask
{
  int width = 0, height = 0;
  std::vector<std::uint8_t> on;

  std::size_t count() const
  {
    return static_cast<std::size_t>(std::count(on.begin(), on.end(), 1));
  }
  std::uint8_t at(int x, int y) const { return on[static_cast<std::size_t>(y) * width + x]; }
};

/** The ink (dark pixels) of a PNG written by the tools. */
inline Mask
inkOfPNG(const std::string& path, int threshold = 200)
{
  vtkNew<vtkPNGReader> reader;
  reader->SetFileName(path.c_str());
  reader->Update();
  vtkImageData* im = reader->GetOutput();
  int dims[3];
  im->GetDimensions(dims);
  Mask m{ dims[0],
          dims[1],
          std::vector<std::uint8_t>(static_cast<std::size_t>(dims[0]) * dims[1]) };
  const int comps = im->GetNumberOfScalarComponents();
  const auto* p = static_cast<const std::uint8_t*>(im->GetScalarPointer());
  for (int y = 0; y < dims[1]; ++y)
    for (int x = 0; x < dims[0]; ++x) {
      const std::uint8_t* px = p + comps * (static_cast<std::size_t>(y) * dims[0] + x);
      const int grey = comps >= 3 ? (px[0] + px[1] + px[2]) / 3 : px[0];
      // VTK's image rows start at the bottom.
      m.on[static_cast<std::size_t>(dims[1] - 1 - y) * dims[0] + x] = grey < threshold ? 1 : 0;
    }
  return m;
}

/** Writes a mask as a PGM (ink black), to look at. */
inline void
savePGM(const Mask& m, const std::string& path)
{
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f)
    return;
  std::fprintf(f, "P5\n%d %d\n255\n", m.width, m.height);
  for (const std::uint8_t v : m.on)
    std::fputc(v ? 0 : 255, f);
  std::fclose(f);
}

/** The mask grown by a disk of `r` pixels. */
inline Mask
dilate(const Mask& m, int r)
{
  Mask out{ m.width, m.height, std::vector<std::uint8_t>(m.on.size(), 0) };
  for (int y = 0; y < m.height; ++y)
    for (int x = 0; x < m.width; ++x) {
      if (!m.at(x, y))
        continue;
      for (int dy = -r; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx) {
          const int u = x + dx, v = y + dy;
          if (dx * dx + dy * dy <= r * r && u >= 0 && v >= 0 && u < m.width && v < m.height)
            out.on[static_cast<std::size_t>(v) * m.width + u] = 1;
        }
    }
  return out;
}

/** Intersection over union of two masks after a dilation of `r` pixels. */
inline double
iou(const Mask& a, const Mask& b, int r = 1)
{
  const Mask da = dilate(a, r), db = dilate(b, r);
  std::size_t inter = 0, uni = 0;
  for (std::size_t i = 0; i < da.on.size(); ++i) {
    inter += da.on[i] && db.on[i];
    uni += da.on[i] || db.on[i];
  }
  return uni ? static_cast<double>(inter) / uni : 1.0;
}

/** Precision, recall and F1 of ink against true lines, within `r` pixels. */
struct LineScore
{
  double precision = 0, recall = 0, f1 = 0;
};

inline LineScore
scoreLines(const Mask& ink, const Mask& truth, int r = 3)
{
  const Mask near_truth = dilate(truth, r), near_ink = dilate(ink, r);
  std::size_t ink_ok = 0, truth_ok = 0;
  for (std::size_t i = 0; i < ink.on.size(); ++i) {
    ink_ok += ink.on[i] && near_truth.on[i];
    truth_ok += truth.on[i] && near_ink.on[i];
  }
  LineScore s;
  s.precision = ink.count() ? static_cast<double>(ink_ok) / ink.count() : 0;
  s.recall = truth.count() ? static_cast<double>(truth_ok) / truth.count() : 0;
  s.f1 = s.precision + s.recall > 0 ? 2 * s.precision * s.recall / (s.precision + s.recall) : 0;
  return s;
}

/** The camera the tools fit to a clean cloud (Camera::fitPoints), from a mesh's vertices. */
inline pcl_ribbons::Camera
fittedCamera(vtkPolyData* mesh, float azimuth, float elevation, float aspect = 1.f)
{
  std::vector<Eigen::Vector3f> pts(static_cast<std::size_t>(mesh->GetNumberOfPoints()));
  for (vtkIdType i = 0; i < mesh->GetNumberOfPoints(); ++i) {
    double p[3];
    mesh->GetPoint(i, p);
    pts[static_cast<std::size_t>(i)] = Eigen::Vector3d(p[0], p[1], p[2]).cast<float>();
  }
  return pcl_ribbons::Camera::fitPoints(pts, azimuth, elevation, aspect);
}

inline vtkSmartPointer<vtkPolyData>
loadMesh(const std::string& ply)
{
  vtkNew<vtkPLYReader> reader;
  reader->SetFileName(ply.c_str());
  reader->Update();
  vtkSmartPointer<vtkPolyData> mesh = reader->GetOutput();
  return mesh;
}

/** A renderer on white with the camera set as `c` (VTK's own camera, as the tools'). */
inline vtkCamera*
whiteRendererFor(vtkRenderer* renderer, const pcl_ribbons::Camera& c)
{
  renderer->SetBackground(1, 1, 1);
  vtkCamera* cam = renderer->GetActiveCamera();
  cam->SetPosition(c.eye.x(), c.eye.y(), c.eye.z());
  cam->SetFocalPoint(c.focal.x(), c.focal.y(), c.focal.z());
  cam->SetViewUp(c.up.x(), c.up.y(), c.up.z());
  cam->SetViewAngle(c.view_angle_deg);
  return cam;
}

/** Renders offscreen (no multisampling) and returns the pixels darker than mid-grey. */
inline Mask
darkPixels(vtkRenderer* renderer, int width, int height)
{
  vtkNew<vtkRenderWindow> window;
  window->SetOffScreenRendering(1);
  window->SetMultiSamples(0);
  window->AddRenderer(renderer);
  window->SetSize(width, height);
  window->Render();
  vtkNew<vtkWindowToImageFilter> grab;
  grab->SetInput(window);
  grab->SetInputBufferTypeToRGB();
  grab->ReadFrontBufferOff();
  grab->Update();
  vtkImageData* im = grab->GetOutput();
  Mask m{ width, height, std::vector<std::uint8_t>(static_cast<std::size_t>(width) * height) };
  const auto* p = static_cast<const std::uint8_t*>(im->GetScalarPointer());
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      m.on[static_cast<std::size_t>(height - 1 - y) * width + x] =
        p[3 * (static_cast<std::size_t>(y) * width + x)] < 128 ? 1 : 0;
  return m;
}

/**
 * The mesh's visible silhouette lines for a camera: vtkPolyDataSilhouette (feature edges off),
 * 1-pixel black lines, the mesh itself drawn in white so that lines behind it are hidden.
 */
inline Mask
silhouetteTruth(vtkPolyData* mesh, const pcl_ribbons::Camera& c, int width, int height)
{
  vtkNew<vtkRenderer> renderer;
  vtkCamera* cam = whiteRendererFor(renderer, c);

  vtkNew<vtkPolyDataSilhouette> silhouette;
  silhouette->SetInputData(mesh);
  silhouette->SetCamera(cam);
  silhouette->SetEnableFeatureAngle(0);
  silhouette->BorderEdgesOff();
  vtkNew<vtkPolyDataMapper> line_mapper;
  line_mapper->SetInputConnection(silhouette->GetOutputPort());
  line_mapper->ScalarVisibilityOff();
  vtkNew<vtkActor> lines;
  lines->SetMapper(line_mapper);
  lines->GetProperty()->SetColor(0, 0, 0);
  lines->GetProperty()->SetLineWidth(1.f);
  lines->GetProperty()->LightingOff();

  vtkNew<vtkPolyDataMapper> mesh_mapper;
  mesh_mapper->SetInputData(mesh);
  mesh_mapper->ScalarVisibilityOff();
  // The surface is pushed back well behind its own silhouette lines, which lie on it.
  mesh_mapper->SetResolveCoincidentTopologyToPolygonOffset();
  mesh_mapper->SetRelativeCoincidentTopologyPolygonOffsetParameters(4.0, 8.0);
  vtkNew<vtkActor> surface;
  surface->SetMapper(mesh_mapper);
  surface->GetProperty()->SetColor(1, 1, 1);
  surface->GetProperty()->LightingOff();

  renderer->AddActor(surface);
  renderer->AddActor(lines);
  renderer->ResetCameraClippingRange();
  return darkPixels(renderer, width, height);
}

/** The pixels the mesh covers for a camera: its faces drawn black, unlit, on white. */
inline Mask
objectMask(vtkPolyData* mesh, const pcl_ribbons::Camera& c, int width, int height)
{
  vtkNew<vtkRenderer> renderer;
  whiteRendererFor(renderer, c);
  vtkNew<vtkPolyDataMapper> mapper;
  mapper->SetInputData(mesh);
  mapper->ScalarVisibilityOff();
  vtkNew<vtkActor> surface;
  surface->SetMapper(mapper);
  surface->GetProperty()->SetColor(0, 0, 0);
  surface->GetProperty()->LightingOff();
  renderer->AddActor(surface);
  renderer->ResetCameraClippingRange();
  return darkPixels(renderer, width, height);
}

/** The share of the ink in 8-connected specks of fewer than `small` pixels. */
inline double
speckle(const Mask& ink, std::size_t small = 10)
{
  std::vector<std::uint8_t> seen(ink.on.size(), 0);
  std::vector<std::size_t> stack, component;
  std::size_t total = 0, specks = 0;
  for (std::size_t start = 0; start < ink.on.size(); ++start) {
    if (!ink.on[start] || seen[start])
      continue;
    component.clear();
    stack.assign(1, start);
    seen[start] = 1;
    while (!stack.empty()) {
      const std::size_t i = stack.back();
      stack.pop_back();
      component.push_back(i);
      const int x = static_cast<int>(i % ink.width), y = static_cast<int>(i / ink.width);
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int xx = x + dx, yy = y + dy;
          if (xx < 0 || yy < 0 || xx >= ink.width || yy >= ink.height)
            continue;
          const std::size_t j = static_cast<std::size_t>(yy) * ink.width + xx;
          if (ink.on[j] && !seen[j]) {
            seen[j] = 1;
            stack.push_back(j);
          }
        }
    }
    total += component.size();
    if (component.size() < small)
      specks += component.size();
  }
  return total ? static_cast<double>(specks) / total : 0.0;
}

} // namespace mesh_truth
