// Ground truth for pictures from a mesh (bun_zipper.ply has faces): the mesh's visible silhouette
// lines rendered by VTK with the camera the tools fit, and scores of a picture's ink against them.
#pragma once

#include <algorithm>
#include <array>
#include <map>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "ray_triangle.h"

#include <vtkActor.h>
#include <vtkCamera.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPLYReader.h>
#include <vtkPNGReader.h>
#include <vtkPolyData.h>
#include <vtkPolyDataMapper.h>
#include <vtkPolyDataNormals.h>
#include <vtkPointData.h>
#include <vtkUnsignedCharArray.h>
#include <vtkFloatArray.h>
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

/** Renders offscreen (no multisampling) and returns the RGB pixels, bottom row first (VTK's). */
inline std::vector<std::uint8_t>
grabRGB(vtkRenderer* renderer, int width, int height)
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
  const auto* p = static_cast<const std::uint8_t*>(grab->GetOutput()->GetScalarPointer());
  return std::vector<std::uint8_t>(p, p + 3 * static_cast<std::size_t>(width) * height);
}

/** Renders offscreen (no multisampling) and returns the pixels darker than mid-grey. */
inline Mask
darkPixels(vtkRenderer* renderer, int width, int height)
{
  const std::vector<std::uint8_t> p = grabRGB(renderer, width, height);
  Mask m{ width, height, std::vector<std::uint8_t>(static_cast<std::size_t>(width) * height) };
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

/**
 * The visible silhouette lines of a triangle soup (shared vertices by equal coordinates) for a
 * camera, with hidden lines removed exactly: an edge between two faces is a contour where both
 * faces' third corners lie on the same side of the plane through the eye and the edge (mesh
 * borders are not drawn, as in silhouetteTruth); each contour edge is sampled every quarter pixel
 * and a sample is drawn (1 px) only if the ray from the eye to it meets no face in front of it
 * (ray casting; a relative tolerance of 1e-6 of the distance, far below a pixel, for faces that
 * meet the sample's own edge).
 */
inline Mask
silhouetteTruthExact(const std::vector<std::array<Eigen::Vector3f, 3>>& tris,
                     const pcl_ribbons::Camera& c,
                     int width,
                     int height)
{
  const Eigen::Vector3d eye = c.eye.cast<double>();
  const Eigen::Vector3d dir = (c.focal - c.eye).cast<double>().normalized();
  Eigen::Vector3d up = c.up.cast<double>();
  up = (up - up.dot(dir) * dir).normalized();
  const Eigen::Vector3d right = dir.cross(up);
  const double fy = 0.5 * height / std::tan(0.5 * c.view_angle_deg * M_PI / 180.0);
  // Pixel coordinates (x right, y down from the top row, pixel i spans [i, i+1]) and depth.
  auto project = [&](const Eigen::Vector3d& p, double& x, double& y) {
    const Eigen::Vector3d d = p - eye;
    const double z = d.dot(dir);
    x = 0.5 * width + fy * d.dot(right) / z;
    y = 0.5 * height - fy * d.dot(up) / z;
    return z;
  };
  Mask m{ width, height, std::vector<std::uint8_t>(static_cast<std::size_t>(width) * height) };
  // Faces binned by their screen boxes, cells of 4 px.
  const int cell = 4, gw = (width + cell - 1) / cell, gh = (height + cell - 1) / cell;
  std::vector<std::vector<std::uint32_t>> bins(static_cast<std::size_t>(gw) * gh);
  for (std::size_t i = 0; i < tris.size(); ++i) {
    double x0 = 1e18, x1 = -1e18, y0 = 1e18, y1 = -1e18;
    bool front = true;
    for (const auto& p : tris[i]) {
      double x, y;
      if (project(p.cast<double>(), x, y) <= 0.0)
        front = false;
      x0 = std::min(x0, x);
      x1 = std::max(x1, x);
      y0 = std::min(y0, y);
      y1 = std::max(y1, y);
    }
    if (!front || x1 < 0 || y1 < 0 || x0 >= width || y0 >= height)
      continue;
    const int a = std::max(0, static_cast<int>(x0) / cell),
              b = std::min(gw - 1, static_cast<int>(x1) / cell);
    const int e = std::max(0, static_cast<int>(y0) / cell),
              f = std::min(gh - 1, static_cast<int>(y1) / cell);
    for (int gy = e; gy <= f; ++gy)
      for (int gx = a; gx <= b; ++gx)
        bins[static_cast<std::size_t>(gy) * gw + gx].push_back(static_cast<std::uint32_t>(i));
  }
  auto hidden = [&](const Eigen::Vector3d& p, double x, double y) {
    const int gx = static_cast<int>(x) / cell, gy = static_cast<int>(y) / cell;
    const Eigen::Vector3d d = p - eye; // t = 1 at p
    for (std::uint32_t i : bins[static_cast<std::size_t>(gy) * gw + gx]) {
      const Eigen::Vector3d a = tris[i][0].cast<double>() - eye,
                            e1 = (tris[i][1] - tris[i][0]).cast<double>(),
                            e2 = (tris[i][2] - tris[i][0]).cast<double>();
      double t = 0.0;
      if (ray_triangle::hit(a, e1, e2, d, 1e-30, t) && t > 1e-9 && t < 1.0 - 1e-6)
        return true;
    }
    return false;
  };
  // Edges and the third corners of their faces.
  struct Key
  {
    std::array<float, 6> v;
    bool operator<(const Key& o) const { return v < o.v; }
  };
  std::map<Key, std::vector<Eigen::Vector3f>> edges;
  for (const auto& t : tris)
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3f a = t[k], b = t[(k + 1) % 3];
      if (std::lexicographical_compare(b.data(), b.data() + 3, a.data(), a.data() + 3))
        std::swap(a, b);
      edges[Key{ { a.x(), a.y(), a.z(), b.x(), b.y(), b.z() } }].push_back(t[(k + 2) % 3]);
    }
  for (const auto& [key, thirds] : edges) {
    if (thirds.size() != 2)
      continue;
    const Eigen::Vector3d a(key.v[0], key.v[1], key.v[2]), b(key.v[3], key.v[4], key.v[5]);
    const Eigen::Vector3d n = (a - eye).cross(b - eye);
    const double s0 = n.dot(thirds[0].cast<double>() - eye),
                 s1 = n.dot(thirds[1].cast<double>() - eye);
    if (!(s0 * s1 > 0.0))
      continue;
    double ax, ay, bx, by;
    if (project(a, ax, ay) <= 0.0 || project(b, bx, by) <= 0.0)
      continue;
    const int steps = 1 + static_cast<int>(4.0 * std::max(std::abs(bx - ax), std::abs(by - ay)));
    for (int i = 0; i <= steps; ++i) {
      // Samples in screen space (perspective-correct point on the edge).
      const double s = (i + 0.5) / (steps + 1);
      const double sx = ax + s * (bx - ax), sy = ay + s * (by - ay);
      if (sx < 0 || sy < 0 || sx >= width || sy >= height)
        continue;
      // The point of the edge under (sx, sy): the edge's point on the ray through it.
      const Eigen::Vector3d ray =
        dir + ((sx - 0.5 * width) / fy) * right - ((sy - 0.5 * height) / fy) * up;
      const Eigen::Vector3d e = b - a, w0 = a - eye;
      // Closest points of the ray eye + r ray and the line a + q e.
      const double A = ray.dot(ray), B = ray.dot(e), C = e.dot(e), D = ray.dot(w0),
                   E = e.dot(w0);
      const double den = A * C - B * B;
      const double q = std::abs(den) > 1e-30 ? std::clamp((B * D - A * E) / den, 0.0, 1.0) : s;
      const Eigen::Vector3d p = a + q * e;
      if (!hidden(p, sx, sy))
        m.on[static_cast<std::size_t>(sy) * width + static_cast<std::size_t>(sx)] = 1;
    }
  }
  return m;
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

/** A grey image, top row first. */
struct Grey
{
  int width = 0, height = 0;
  std::vector<float> v;

  float at(int x, int y) const { return v[static_cast<std::size_t>(y) * width + x]; }
};

/**
 * The mesh's tone for a camera: 1 - |n.v| of the surface seen at each pixel (n the mesh's vertex
 * normals, v the direction from the eye), interpolated over the faces; with a light fixed to the
 * camera (degrees right of and above the eye), 1 - max(0, n.l), the mesh lit by it; NaN off the
 * object.
 */
inline Grey
toneTruth(vtkPolyData* mesh,
          const pcl_ribbons::Camera& c,
          int width,
          int height,
          float light_azimuth_deg = 0.f,
          float light_elevation_deg = 0.f)
{
  // A light fixed to the camera, azimuth right of the eye and elevation above it: in the
  // camera's axes (right, up, back) the eye's direction -v turned by Ry(az) Rx(el). At 0, 0 the
  // tone is the paper's 1 - |n.v|; else 1 - max(0, n.l), n turned towards the eye (what VTK's
  // two-sided lighting does with a light of no ambient and no specular part).
  const bool lit = light_azimuth_deg != 0.f || light_elevation_deg != 0.f;
  const Eigen::Vector3f back = (c.eye - c.focal).normalized();
  const Eigen::Vector3f right = c.up.cross(back).normalized();
  const Eigen::Vector3f up = back.cross(right);
  const float az = light_azimuth_deg * static_cast<float>(M_PI) / 180.f;
  const float el = light_elevation_deg * static_cast<float>(M_PI) / 180.f;
  const auto lightAt = [&](const Eigen::Vector3f& view) {
    const Eigen::Vector3f w(-view.dot(right), -view.dot(up), -view.dot(back));
    // Rx(el): towards up; then Ry(az): towards right.
    const Eigen::Vector3f e(w.x(),
                            std::cos(el) * w.y() + std::sin(el) * w.z(),
                            -std::sin(el) * w.y() + std::cos(el) * w.z());
    const Eigen::Vector3f a(std::cos(az) * e.x() + std::sin(az) * e.z(),
                            e.y(),
                            -std::sin(az) * e.x() + std::cos(az) * e.z());
    return Eigen::Vector3f(a.x() * right + a.y() * up + a.z() * back);
  };
  vtkNew<vtkPolyDataNormals> normals;
  normals->SetInputData(mesh);
  normals->SplittingOff();
  normals->ComputePointNormalsOn();
  normals->Update();
  vtkPolyData* m = normals->GetOutput();
  vtkDataArray* n = m->GetPointData()->GetNormals();
  vtkNew<vtkUnsignedCharArray> rgb;
  rgb->SetNumberOfComponents(3);
  rgb->SetNumberOfTuples(m->GetNumberOfPoints());
  for (vtkIdType i = 0; i < m->GetNumberOfPoints(); ++i) {
    double p[3], nn[3];
    m->GetPoint(i, p);
    n->GetTuple(i, nn);
    const Eigen::Vector3f view = c.viewDirection(Eigen::Vector3d(p[0], p[1], p[2]).cast<float>());
    Eigen::Vector3f normal = Eigen::Vector3d(nn[0], nn[1], nn[2]).cast<float>();
    if (normal.dot(view) > 0.f)
      normal = -normal; // towards the eye
    const float tone =
      lit ? 1.f - std::max(0.f, normal.dot(lightAt(view))) : 1.f - std::abs(view.dot(normal));
    const auto g = static_cast<unsigned char>(std::lround(std::clamp(tone, 0.f, 1.f) * 250.f));
    rgb->SetTuple3(i, g, g, g);
  }
  vtkNew<vtkPolyData> coloured;
  coloured->ShallowCopy(m);
  coloured->GetPointData()->SetScalars(rgb);

  vtkNew<vtkRenderer> renderer;
  whiteRendererFor(renderer, c);
  renderer->SetBackground(1, 0, 0); // red: off the object
  vtkNew<vtkPolyDataMapper> mapper;
  mapper->SetInputData(coloured);
  mapper->SetColorModeToDirectScalars();
  mapper->ScalarVisibilityOn();
  vtkNew<vtkActor> surface;
  surface->SetMapper(mapper);
  surface->GetProperty()->LightingOff();
  renderer->AddActor(surface);
  renderer->ResetCameraClippingRange();

  const std::vector<std::uint8_t> pixels = grabRGB(renderer, width, height);
  const std::uint8_t* px = pixels.data();
  Grey out{ width, height, std::vector<float>(static_cast<std::size_t>(width) * height) };
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const std::uint8_t* q = px + 3 * (static_cast<std::size_t>(y) * width + x);
      const bool off = q[0] == 255 && q[1] == 0 && q[2] == 0;
      out.v[static_cast<std::size_t>(height - 1 - y) * width + x] =
        off ? std::nanf("") : static_cast<float>(q[1]) / 250.f;
    }
  return out;
}

/** A mask as a grey image (1 ink, 0 paper), box-blurred twice with radius `r`. */
inline Grey
blurred(const Mask& m, int r)
{
  Grey g{ m.width, m.height, std::vector<float>(m.on.begin(), m.on.end()) };
  std::vector<float> tmp(g.v.size());
  // One box pass along a line of `n` values `step` apart, from `in` to `out`.
  auto pass = [r](const float* in, float* out, int n, int step) {
    for (int i = 0; i < n; ++i) {
      float sum = 0.f;
      int count = 0;
      for (int d = std::max(0, i - r); d <= std::min(n - 1, i + r); ++d) {
        sum += in[static_cast<std::ptrdiff_t>(d) * step];
        ++count;
      }
      out[static_cast<std::ptrdiff_t>(i) * step] = sum / static_cast<float>(count);
    }
  };
  for (int twice = 0; twice < 2; ++twice) {
    for (int y = 0; y < g.height; ++y) // rows
      pass(g.v.data() + static_cast<std::size_t>(y) * g.width,
           tmp.data() + static_cast<std::size_t>(y) * g.width,
           g.width,
           1);
    for (int x = 0; x < g.width; ++x) // columns
      pass(tmp.data() + x, g.v.data() + x, g.height, g.width);
  }
  return g;
}

/**
 * Tone: the correlation of the blurred ink (box radius `r`, twice) with the true 1 - |n.v| over
 * the object's pixels (where `keep`, if given, is set too: a scan's side).
 */
inline double
toneCorrelation(const Mask& ink, const Grey& truth, int r = 5, const Mask* keep = nullptr)
{
  const Grey b = blurred(ink, r);
  double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < b.v.size(); ++i) {
    const double t = truth.v[i];
    if (std::isnan(t) || (keep && !keep->on[i]))
      continue;
    const double x = b.v[i];
    sx += x;
    sy += t;
    sxx += x * x;
    syy += t * t;
    sxy += x * t;
    ++n;
  }
  if (n < 2)
    return 0.0;
  const double cov = sxy - sx * sy / n, vx = sxx - sx * sx / n, vy = syy - sy * sy / n;
  return vx > 0 && vy > 0 ? cov / std::sqrt(vx * vy) : 0.0;
}

/** The share of the object's pixels (not NaN in `truth`) that are ink. */
inline double
inkShare(const Mask& ink, const Grey& truth)
{
  std::size_t object = 0, inked = 0;
  for (std::size_t i = 0; i < ink.on.size(); ++i)
    if (!std::isnan(truth.v[i])) {
      ++object;
      inked += ink.on[i];
    }
  return object ? static_cast<double>(inked) / object : 0.0;
}

/** The pixels within `r` px of a point of `pts` on screen (the side of the object a scan saw). */
inline Mask
nearPoints(const std::vector<Eigen::Vector3f>& pts,
           const pcl_ribbons::Camera& cam,
           int width,
           int height,
           int r)
{
  Mask seen{ width, height, std::vector<std::uint8_t>(static_cast<std::size_t>(width) * height) };
  const pcl_ribbons::Projection project(cam, width, height);
  for (const auto& p : pts) {
    const Eigen::Vector3f q = project(p);
    const int x = static_cast<int>(q.x()), y = static_cast<int>(q.y());
    if (q.z() > 0.f && x >= 0 && y >= 0 && x < width && y < height)
      seen.on[static_cast<std::size_t>(y) * width + x] = 1;
  }
  return dilate(seen, r);
}

} // namespace mesh_truth
