// VTK for the strokes: polydata, the offscreen PNG, a PCLVisualizer layer that follows the camera,
// and the ribbons as .vtp.
#include <pcl_ribbons/ribbon_render.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <thread>

#include <X11/Xlib.h>

#include <pcl/visualization/pcl_visualizer.h>
#include <vtkActor.h>
#include <vtkCallbackCommand.h>
#include <vtkCamera.h>
#include <vtkCellArray.h>
#include <vtkCellData.h>
#include <vtkFloatArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPNGWriter.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkDoubleArray.h>
#include <vtkFieldData.h>
#include <vtkPolyData.h>
#include <vtkPolyDataMapper.h>
#include <vtkProperty.h>
#include <vtkRenderWindow.h>
#include <vtkRenderer.h>
#include <vtkRendererCollection.h>
#include <vtkSmartPointer.h>
#include <vtkTypeInt32Array.h>
#include <vtkUnsignedCharArray.h>
#include <vtkWindowToImageFilter.h>
#include <vtkXMLPolyDataWriter.h>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/files.h>

namespace pcl_ribbons {

bool
displayAvailable(std::string* why)
{
  const char* name = std::getenv("DISPLAY");
  if (!name || !*name) {
    if (why)
      *why = "no display: DISPLAY is not set (run under xvfb-run -a to render without a screen).";
    return false;
  }
  // An X server that has just lost its last client resets and refuses connections for a moment.
  Display* d = nullptr;
  for (int attempt = 0; attempt < 5 && !d; ++attempt) {
    d = XOpenDisplay(name);
    if (!d)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (!d) {
    if (why)
      *why = std::string("no display: cannot open X display ") + name +
             " (run under xvfb-run -a to render without a screen).";
    return false;
  }
  // Kept open for the life of the process: closing it would make a server run without
  // -noreset (plain xvfb-run) reset between this check and VTK's own connection, and VTK aborts
  // the process when its connection is refused.
  static Display* kept = nullptr;
  if (kept)
    XCloseDisplay(d);
  else
    kept = d;
  return true;
}

vtkSmartPointer<vtkPolyData>
toPolyData(const StripMesh& mesh, bool with_normals)
{
  auto poly = vtkSmartPointer<vtkPolyData>::New();
  const auto n = static_cast<vtkIdType>(mesh.positions.size());
  vtkNew<vtkFloatArray> xyz;
  xyz->SetNumberOfComponents(3);
  xyz->SetNumberOfTuples(n);
  std::copy_n(
    mesh.positions.empty() ? nullptr : mesh.positions[0].data(), 3 * n, xyz->GetPointer(0));
  vtkNew<vtkPoints> points;
  points->SetData(xyz);
  poly->SetPoints(points);

  vtkNew<vtkTypeInt32Array> offsets, connectivity;
  offsets->SetNumberOfValues(static_cast<vtkIdType>(mesh.offsets.size()));
  for (std::size_t i = 0; i < mesh.offsets.size(); ++i)
    offsets->SetValue(static_cast<vtkIdType>(i), static_cast<std::int32_t>(mesh.offsets[i]));
  connectivity->SetNumberOfValues(n);
  for (vtkIdType i = 0; i < n; ++i)
    connectivity->SetValue(i, static_cast<std::int32_t>(i));
  vtkNew<vtkCellArray> strips;
  strips->SetData(offsets, connectivity);
  poly->SetStrips(strips);

  if (with_normals && !mesh.normals.empty()) {
    vtkNew<vtkFloatArray> normals;
    normals->SetName("Normals");
    normals->SetNumberOfComponents(3);
    normals->SetNumberOfTuples(n);
    std::copy_n(mesh.normals[0].data(), 3 * n, normals->GetPointer(0));
    poly->GetPointData()->SetNormals(normals);
  }
  return poly;
}

namespace {

void
applyCamera(vtkCamera* vc, const Camera& c)
{
  vc->SetPosition(c.eye.x(), c.eye.y(), c.eye.z());
  vc->SetFocalPoint(c.focal.x(), c.focal.y(), c.focal.z());
  vc->SetViewUp(c.up.x(), c.up.y(), c.up.z());
  vc->SetViewAngle(c.view_angle_deg);
  vc->SetParallelProjection(c.orthographic ? 1 : 0);
  vc->SetParallelScale(c.parallel_scale);
}

Camera
cameraOf(vtkRenderer* renderer)
{
  vtkCamera* vc = renderer->GetActiveCamera();
  Camera c;
  const int* size = renderer->GetSize();
  c.width_px = size[0];
  c.height_px = size[1];
  double p[3], f[3], u[3];
  vc->GetPosition(p);
  vc->GetFocalPoint(f);
  vc->GetViewUp(u);
  c.eye = Eigen::Vector3d(p[0], p[1], p[2]).cast<float>();
  c.focal = Eigen::Vector3d(f[0], f[1], f[2]).cast<float>();
  c.up = Eigen::Vector3d(u[0], u[1], u[2]).cast<float>();
  c.view_angle_deg = static_cast<float>(vc->GetViewAngle());
  c.orthographic = vc->GetParallelProjection() != 0;
  c.parallel_scale = static_cast<float>(vc->GetParallelScale());
  return c;
}

/** Ink over paper: the occluders are pushed back a little so ink on the surface wins ties. */
void
styleActors(vtkActor* ink,
            vtkActor* paper,
            const Eigen::Vector3f& ink_rgb,
            const Eigen::Vector3f& paper_rgb,
            bool lit)
{
  // Every property that matters is set here, so an actor drawn by renderImage() and one that
  // PCLVisualizer made look the same.
  for (vtkActor* a : { ink, paper }) {
    vtkProperty* p = a->GetProperty();
    p->SetRepresentationToSurface();
    p->SetInterpolationToFlat();
    p->EdgeVisibilityOff();
    p->BackfaceCullingOff();
    p->FrontfaceCullingOff();
    p->SetOpacity(1.0);
    p->SetLineWidth(1.f);
    p->SetPointSize(1.f);
    a->VisibilityOn();
    if (auto* m = vtkPolyDataMapper::SafeDownCast(a->GetMapper()))
      m->ScalarVisibilityOff();
  }
  vtkProperty* ip = ink->GetProperty();
  ip->SetColor(ink_rgb.x(), ink_rgb.y(), ink_rgb.z());
  ip->SetLighting(lit);
  ip->SetAmbient(lit ? 0.15 : 1.0);
  ip->SetDiffuse(lit ? 0.85 : 0.0);
  ip->SetSpecular(0.0);
  vtkProperty* pp = paper->GetProperty();
  pp->SetColor(paper_rgb.x(), paper_rgb.y(), paper_rgb.z());
  pp->SetLighting(false);
  pp->SetAmbient(1.0);
  pp->SetDiffuse(0.0);
  auto* pm = vtkPolyDataMapper::SafeDownCast(paper->GetMapper());
  if (pm) {
    pm->SetResolveCoincidentTopologyToPolygonOffset();
    pm->SetRelativeCoincidentTopologyPolygonOffsetParameters(1.0, 2.0);
  }
}

/**
 * What every window that shows strokes is set to, the offscreen PNG's and the viewer's alike: no
 * multisampling (it would blur the thin strokes differently from one GPU to the next).
 */
void
prepareWindow(vtkRenderWindow* window)
{
  window->SetMultiSamples(0);
  window->SetAlphaBitPlanes(0);
  window->SetPointSmoothing(0);
  window->SetLineSmoothing(0);
  window->SetPolygonSmoothing(0);
}

vtkSmartPointer<vtkActor>
actorFor(vtkPolyData* poly)
{
  vtkNew<vtkPolyDataMapper> mapper;
  mapper->SetInputData(poly);
  mapper->ScalarVisibilityOff();
  auto actor = vtkSmartPointer<vtkActor>::New();
  actor->SetMapper(mapper);
  return actor;
}

/** Throws RenderError where there is no display or the picture's size is none VTK can make. */
void
checkCanRender(const RenderOptions& options)
{
  std::string why;
  if (!displayAvailable(&why))
    throw RenderError("cannot render a picture: " + why);
  if (options.width <= 0 || options.height <= 0 || options.width > 16384 || options.height > 16384)
    throw RenderError("cannot render a picture of " + std::to_string(options.width) + "x" +
                      std::to_string(options.height) + " pixels: each side must be 1 to 16384.");
}

} // namespace

Image
renderImage(const std::vector<StrokeLayer>& layers,
            const Camera& camera,
            const RenderOptions& options)
{
  checkCanRender(options);
  vtkNew<vtkRenderer> renderer;
  renderer->SetBackground(options.paper.x(), options.paper.y(), options.paper.z());
  for (const StrokeLayer& layer : layers) {
    auto ink = actorFor(toPolyData(layer.geometry->shaded));
    auto paper = actorFor(toPolyData(layer.geometry->occluders));
    styleActors(ink, paper, layer.ink, options.paper, options.lit);
    renderer->AddActor(ink);
    renderer->AddActor(paper);
  }
  applyCamera(renderer->GetActiveCamera(), camera);
  renderer->ResetCameraClippingRange();

  vtkNew<vtkRenderWindow> window;
  window->SetOffScreenRendering(1);
  prepareWindow(window);
  window->AddRenderer(renderer);
  window->SetSize(options.width, options.height);
  window->Render();

  vtkNew<vtkWindowToImageFilter> grab;
  grab->SetInput(window);
  grab->SetInputBufferTypeToRGB();
  grab->ReadFrontBufferOff();
  grab->Update();
  vtkImageData* data = grab->GetOutput();
  int dims[3];
  data->GetDimensions(dims);
  Image image;
  image.width = dims[0];
  image.height = dims[1];
  image.rgb.resize(3 * static_cast<std::size_t>(dims[0]) * dims[1]);
  const auto* src = static_cast<const std::uint8_t*>(data->GetScalarPointer());
  const int comps = data->GetNumberOfScalarComponents();
  for (int y = 0; y < dims[1]; ++y) // VTK's rows start at the bottom
    for (int x = 0; x < dims[0]; ++x)
      for (int k = 0; k < 3; ++k)
        image.rgb[3 * ((dims[1] - 1 - y) * dims[0] + x) + k] = src[comps * (y * dims[0] + x) + k];
  return image;
}

struct PictureInParts::Impl
{
  Camera camera;
  RenderOptions options;
  double near_depth, far_depth;
  vtkNew<vtkRenderWindow> window;
  vtkNew<vtkRenderer> renderer;
  Image picture;
  std::vector<float> depth; ///< per pixel of `picture`, rows from the top; 1 = nothing drawn
  std::vector<float> part_depth;
};

PictureInParts::PictureInParts(const Camera& camera,
                               const RenderOptions& options,
                               float near,
                               float far)
  : impl_(std::make_unique<Impl>())
{
  checkCanRender(options);
  Impl& m = *impl_;
  m.camera = camera;
  m.options = options;
  // A near plane at zero would lose all depth precision: a thousandth of the far one at least.
  m.far_depth = std::max(static_cast<double>(far), 1e-30);
  m.near_depth = std::max(static_cast<double>(near), 1e-3 * m.far_depth);
  m.renderer->SetBackground(options.paper.x(), options.paper.y(), options.paper.z());
  applyCamera(m.renderer->GetActiveCamera(), camera);
  m.window->SetOffScreenRendering(1);
  prepareWindow(m.window);
  m.window->AddRenderer(m.renderer);
  m.window->SetSize(options.width, options.height);
  const std::size_t pixels = static_cast<std::size_t>(options.width) * options.height;
  m.picture.width = options.width;
  m.picture.height = options.height;
  m.picture.rgb.resize(3 * pixels);
  for (std::size_t i = 0; i < pixels; ++i)
    for (int k = 0; k < 3; ++k)
      m.picture.rgb[3 * i + k] =
        static_cast<std::uint8_t>(std::lround(255.f * std::clamp(options.paper[k], 0.f, 1.f)));
  m.depth.assign(pixels, 1.f);
}

PictureInParts::~PictureInParts() = default;

void
PictureInParts::draw(const std::vector<StrokeLayer>& layers)
{
  Impl& m = *impl_;
  m.renderer->RemoveAllViewProps();
  for (const StrokeLayer& layer : layers) {
    auto ink = actorFor(toPolyData(layer.geometry->shaded));
    auto paper = actorFor(toPolyData(layer.geometry->occluders));
    styleActors(ink, paper, layer.ink, m.options.paper, m.options.lit);
    m.renderer->AddActor(ink);
    m.renderer->AddActor(paper);
  }
  m.renderer->GetActiveCamera()->SetClippingRange(m.near_depth, m.far_depth);
  m.window->Render();
  const int w = m.options.width, h = m.options.height;
  m.part_depth.resize(static_cast<std::size_t>(w) * h);
  m.window->GetZbufferData(0, 0, w - 1, h - 1, m.part_depth.data());
  vtkNew<vtkWindowToImageFilter> grab;
  grab->SetInput(m.window);
  grab->SetInputBufferTypeToRGB();
  grab->ReadFrontBufferOff();
  grab->ShouldRerenderOff();
  grab->Update();
  vtkImageData* data = grab->GetOutput();
  const auto* src = static_cast<const std::uint8_t*>(data->GetScalarPointer());
  const int comps = data->GetNumberOfScalarComponents();
  for (int y = 0; y < h; ++y) // VTK's rows start at the bottom
    for (int x = 0; x < w; ++x) {
      const std::size_t from = static_cast<std::size_t>(y) * w + x;
      const std::size_t to = static_cast<std::size_t>(h - 1 - y) * w + x;
      if (!(m.part_depth[from] < m.depth[to]))
        continue;
      m.depth[to] = m.part_depth[from];
      for (int k = 0; k < 3; ++k)
        m.picture.rgb[3 * to + k] = src[comps * from + k];
    }
  m.renderer->RemoveAllViewProps();
}

const Image&
PictureInParts::image() const
{
  return impl_->picture;
}

void
savePNG(const std::string& path, const Image& image)
{
  vtkNew<vtkImageData> data;
  data->SetDimensions(image.width, image.height, 1);
  data->AllocateScalars(VTK_UNSIGNED_CHAR, 3);
  auto* dst = static_cast<std::uint8_t*>(data->GetScalarPointer());
  for (int y = 0; y < image.height; ++y)
    std::copy_n(image.pixel(0, image.height - 1 - y), 3 * image.width, dst + 3 * y * image.width);
  vtkNew<vtkPNGWriter> writer;
  writer->SetInputData(data);
  writer->WriteToMemoryOn();
  writer->Write();
  vtkUnsignedCharArray* bytes = writer->GetResult();
  if (!bytes || bytes->GetNumberOfValues() == 0)
    throw RenderError("cannot encode the picture for " + path + " as PNG.");
  // A file that cannot be written is a file error (RibbonFileError), not a rendering one.
  writeFileAtomically(path,
                      std::string(reinterpret_cast<const char*>(bytes->GetPointer(0)),
                                  static_cast<std::size_t>(bytes->GetNumberOfValues())));
}

void
saveRibbonsVTP(const std::string& path,
               const RibbonGraph& graph,
               const std::vector<std::shared_ptr<const RibbonSet>>& sets,
               const std::vector<std::uint8_t>& rgb_by_row,
               const Eigen::Vector3d& origin)
{
  graph.checkSets(sets);
  const bool colour = !rgb_by_row.empty();
  if (colour && rgb_by_row.size() != 3 * graph.rows())
    throw InvalidInputError("the colours for " + path + " are not three bytes per row (" +
                            std::to_string(rgb_by_row.size()) + " for " +
                            std::to_string(graph.rows()) + " rows).");
  const auto n = static_cast<vtkIdType>(graph.size());
  vtkNew<vtkPoints> points;
  points->SetDataTypeToFloat();
  points->SetNumberOfPoints(n);
  auto vectors = [n](const char* name) {
    vtkNew<vtkFloatArray> a;
    a->SetName(name);
    a->SetNumberOfComponents(3);
    a->SetNumberOfTuples(n);
    return vtkSmartPointer<vtkFloatArray>(a.GetPointer());
  };
  auto normals = vectors("Normals"), u = vectors("u"), v = vectors("v");
  vtkNew<vtkFloatArray> scale;
  scale->SetName("scale");
  scale->SetNumberOfTuples(n);
  // The principal curvatures along u and v, where a curvature field gave them.
  const bool curvatures =
    std::any_of(graph.k1.begin(), graph.k1.end(), [](float k) { return std::isfinite(k); });
  vtkNew<vtkFloatArray> k1, k2;
  k1->SetName("k1");
  k2->SetName("k2");
  if (curvatures) {
    k1->SetNumberOfTuples(n);
    k2->SetNumberOfTuples(n);
  }
  vtkNew<vtkUnsignedCharArray> rgb;
  rgb->SetName("RGB");
  rgb->SetNumberOfComponents(3);
  if (colour)
    rgb->SetNumberOfTuples(n);
  for (vtkIdType i = 0; i < n; ++i) {
    points->SetPoint(i, graph.xyz[i].x(), graph.xyz[i].y(), graph.xyz[i].z());
    normals->SetTypedTuple(i, graph.normal[i].data());
    u->SetTypedTuple(i, graph.u[i].data());
    v->SetTypedTuple(i, graph.v[i].data());
    scale->SetValue(i, graph.scale[i]);
    if (curvatures) {
      k1->SetValue(i, graph.k1[i]);
      k2->SetValue(i, graph.k2[i]);
    }
    if (colour)
      rgb->SetTypedTuple(i, rgb_by_row.data() + 3 * static_cast<std::size_t>(graph.row[i]));
  }
  vtkNew<vtkCellArray> lines;
  vtkNew<vtkUnsignedCharArray> direction;
  direction->SetName("direction");
  vtkNew<vtkTypeInt32Array> ribbon_id, length;
  ribbon_id->SetName("ribbon_id");
  length->SetName("length");
  std::vector<vtkIdType> ids;
  for (const auto& set : sets)
    for (std::size_t r = 0; r < set->size(); ++r) {
      const RibbonView rib = (*set)[r];
      ids.assign(rib.begin(), rib.end());
      if (ids.size() == 1) // a polyline needs two points: a single point is a line to itself
        ids.push_back(ids.front());
      lines->InsertNextCell(static_cast<vtkIdType>(ids.size()), ids.data());
      direction->InsertNextValue(static_cast<unsigned char>(set->direction));
      ribbon_id->InsertNextValue(static_cast<std::int32_t>(r));
      length->InsertNextValue(static_cast<std::int32_t>(rib.size()));
    }
  vtkNew<vtkPolyData> poly;
  poly->SetPoints(points);
  poly->SetLines(lines);
  poly->GetPointData()->SetNormals(normals);
  poly->GetPointData()->AddArray(u);
  poly->GetPointData()->AddArray(v);
  poly->GetPointData()->AddArray(scale);
  if (curvatures) {
    poly->GetPointData()->AddArray(k1);
    poly->GetPointData()->AddArray(k2);
  }
  if (colour)
    poly->GetPointData()->SetScalars(rgb);
  poly->GetCellData()->AddArray(direction);
  poly->GetCellData()->AddArray(ribbon_id);
  poly->GetCellData()->AddArray(length);
  if (origin != Eigen::Vector3d::Zero()) {
    vtkNew<vtkDoubleArray> at;
    at->SetName("origin");
    at->SetNumberOfComponents(3);
    at->InsertNextTuple3(origin.x(), origin.y(), origin.z());
    poly->GetFieldData()->AddArray(at);
  }
  vtkNew<vtkXMLPolyDataWriter> writer;
  writer->SetInputData(poly);
  writer->SetDataModeToAppended();
  writer->EncodeAppendedDataOff();
  writer->SetCompressorTypeToLZ4();
  writer->WriteToOutputStringOn();
  if (writer->Write() != 1)
    throw RibbonFileError("cannot write " + path + ": VTK could not encode the ribbons.");
  writeFileAtomically(path, writer->GetOutputString());
}

struct RibbonStrokes::Impl
{
  pcl::visualization::PCLVisualizer* viewer = nullptr;
  std::string id;
  vtkSmartPointer<vtkRenderer> renderer;
  vtkSmartPointer<vtkActor> ink, paper;
  vtkSmartPointer<vtkCallbackCommand> observer;
  unsigned long observer_tag = 0;
  vtkMTimeType camera_time = 0;
  StrokeGeometry geometry;
  Eigen::Vector3f ink_rgb{ 0.f, 0.f, 0.f }, paper_rgb{ 1.f, 1.f, 1.f };
  bool lit = false;
};

RibbonStrokes::RibbonStrokes(std::shared_ptr<const StrokeSource> source, const StrokeParams& style)
  : impl_(new Impl)
  , source_(std::move(source))
  , style_(style)
{
}

RibbonStrokes::~RibbonStrokes()
{
  removeFromViewer();
}

bool
RibbonStrokes::addToViewer(pcl::visualization::PCLVisualizer& viewer,
                           const std::string& id,
                           int viewport)
{
  if (viewer.contains(id + "_ink") || viewer.contains(id + "_paper") || impl_->viewer)
    return false;
  impl_->viewer = &viewer;
  impl_->id = id;
  auto renderers = viewer.getRendererCollection();
  renderers->InitTraversal();
  vtkRenderer* r = renderers->GetNextItem();
  for (int i = 1; i <= viewport && r; ++i)
    r = renderers->GetNextItem();
  impl_->renderer = r;
  const Camera cam = cameraOf(r);
  buildStrokes(*source_, cam, style_, impl_->geometry);
  viewer.addModelFromPolyData(toPolyData(impl_->geometry.shaded), id + "_ink", viewport);
  viewer.addModelFromPolyData(toPolyData(impl_->geometry.occluders), id + "_paper", viewport);
  auto shapes = viewer.getShapeActorMap();
  impl_->ink = vtkActor::SafeDownCast((*shapes)[id + "_ink"]);
  impl_->paper = vtkActor::SafeDownCast((*shapes)[id + "_paper"]);
  // The visualizer's own mapper may not be a poly-data mapper: give each actor one of ours.
  for (vtkActor* actor : { impl_->ink.GetPointer(), impl_->paper.GetPointer() }) {
    vtkNew<vtkPolyDataMapper> mapper;
    mapper->SetInputData(vtkPolyData::SafeDownCast(actor->GetMapper()->GetInput()));
    mapper->ScalarVisibilityOff();
    actor->SetMapper(mapper);
  }
  styleActors(impl_->ink, impl_->paper, impl_->ink_rgb, impl_->paper_rgb, impl_->lit);
  prepareWindow(viewer.getRenderWindow());
  // The clipping range fits the strokes, as renderImage's does: the depth test between ink and
  // paper depends on it, and a loose range lets strokes behind the surface show through.
  r->ResetCameraClippingRange();
  impl_->camera_time = r->GetActiveCamera()->GetMTime();

  impl_->observer = vtkSmartPointer<vtkCallbackCommand>::New();
  impl_->observer->SetClientData(this);
  impl_->observer->SetCallback([](vtkObject*, unsigned long, void* self, void*) {
    auto* strokes = static_cast<RibbonStrokes*>(self);
    vtkCamera* cam = strokes->impl_->renderer->GetActiveCamera();
    if (cam->GetMTime() != strokes->impl_->camera_time)
      strokes->update();
  });
  impl_->observer_tag = r->AddObserver(vtkCommand::StartEvent, impl_->observer);
  return true;
}

void
RibbonStrokes::removeFromViewer()
{
  if (!impl_->viewer)
    return;
  impl_->renderer->RemoveObserver(impl_->observer_tag);
  impl_->viewer->removeShape(impl_->id + "_ink");
  impl_->viewer->removeShape(impl_->id + "_paper");
  impl_->viewer = nullptr;
  impl_->ink = impl_->paper = nullptr;
}

void
RibbonStrokes::setStyle(const StrokeParams& style)
{
  style_ = style;
  update();
}

void
RibbonStrokes::setSource(std::shared_ptr<const StrokeSource> source)
{
  source_ = std::move(source);
  update();
}

void
RibbonStrokes::setInk(const Eigen::Vector3f& ink, const Eigen::Vector3f& paper, bool lit)
{
  impl_->ink_rgb = ink;
  impl_->paper_rgb = paper;
  impl_->lit = lit;
  if (impl_->ink)
    styleActors(impl_->ink, impl_->paper, ink, paper, lit);
}

void
RibbonStrokes::update()
{
  if (!impl_->viewer)
    return;
  const auto t0 = std::chrono::steady_clock::now();
  vtkCamera* cam = impl_->renderer->GetActiveCamera();
  buildStrokes(*source_, cameraOf(impl_->renderer), style_, impl_->geometry);
  vtkPolyDataMapper::SafeDownCast(impl_->ink->GetMapper())
    ->SetInputData(toPolyData(impl_->geometry.shaded));
  vtkPolyDataMapper::SafeDownCast(impl_->paper->GetMapper())
    ->SetInputData(toPolyData(impl_->geometry.occluders));
  impl_->renderer->ResetCameraClippingRange();
  impl_->camera_time = cam->GetMTime();
  last_rebuild_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

} // namespace pcl_ribbons
