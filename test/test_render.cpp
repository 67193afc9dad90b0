// Offscreen pictures of a sampled sphere (run under xvfb-run: Debian's VTK needs an X display).
#include <cmath>

#include <gtest/gtest.h>

#include <pcl_ribbons/ribbon_render.h>

#include "pipeline.h"
#include "temp_dir.h"
#include "test_clouds.h"

using namespace pcl_ribbons;

namespace {

constexpr int size = 400;

struct SphereScene
{
  StrokeSource source = pipeline::strokeSource(test_clouds::sphere(30000, 1.f, 21));
  Camera camera = Camera::fit(Eigen::Vector3f::Zero(), 1.f);

  /** Radius of the sphere's outline in pixels for this camera. */
  double outlineRadius() const
  {
    const double d = (camera.eye - camera.focal).norm();
    const double alpha = std::asin(1.0 / d);
    return std::tan(alpha) / std::tan(0.5 * camera.view_angle_deg * M_PI / 180.0) * size / 2;
  }

  Image render(const StrokeParams& style, const std::vector<StrokeLayer>& extra = {}) const
  {
    StrokeGeometry g;
    buildStrokes(source, camera, style, g);
    std::vector<StrokeLayer> layers{ { &g, Eigen::Vector3f::Zero() } };
    layers.insert(layers.end(), extra.begin(), extra.end());
    RenderOptions o;
    o.width = o.height = size;
    return renderImage(layers, camera, o);
  }
};

bool
ink(const Image& im, int x, int y)
{
  const auto* p = im.pixel(x, y);
  return p[0] < 128 && p[1] < 128 && p[2] < 128;
}

bool
red(const Image& im, int x, int y)
{
  const auto* p = im.pixel(x, y);
  return p[0] > 150 && p[1] < 100 && p[2] < 100;
}

void
requireDisplay()
{
  std::string why;
  ASSERT_TRUE(displayAvailable(&why)) << why << " These tests need one: run them under xvfb-run.";
}

} // namespace

TEST(Render, SilhouetteInkLiesOnTheOutline)
{
  requireDisplay();
  const SphereScene scene;
  StrokeParams style;
  style.style = StrokeStyle::silhouette;
  style.tau = 0.75f;
  style.wmax = 1.0f;
  const Image im = scene.render(style);
  const double r = scene.outlineRadius();
  int total = 0, in_band = 0;
  std::vector<int> bins(72, 0);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      if (!ink(im, x, y))
        continue;
      ++total;
      const double dx = x + 0.5 - size / 2.0, dy = y + 0.5 - size / 2.0;
      const double rho = std::hypot(dx, dy);
      if (rho > 0.85 * r && rho < 1.04 * r) {
        ++in_band;
        bins[static_cast<int>((std::atan2(dy, dx) + M_PI) / (2 * M_PI) * 72) % 72] = 1;
      }
    }
  ASSERT_GT(total, 500);
  EXPECT_GT(in_band, 0.95 * total);
  EXPECT_GE(std::accumulate(bins.begin(), bins.end(), 0), 65);
}

TEST(Render, HatchingGetsDenserTowardsTheRim)
{
  requireDisplay();
  const SphereScene scene;
  StrokeParams style;
  style.style = StrokeStyle::hatching;
  style.tau = 0.1f;
  const Image im = scene.render(style);
  const double r = scene.outlineRadius();
  const int rings = 4;
  std::vector<double> inked(rings, 0), area(rings, 0);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const double rho = std::hypot(x + 0.5 - size / 2.0, y + 0.5 - size / 2.0) / r;
      if (rho >= 0.98)
        continue;
      const int k = std::min(rings - 1, static_cast<int>(rho / 0.98 * rings));
      area[k] += 1;
      inked[k] += ink(im, x, y);
    }
  for (int k = 1; k < rings; ++k)
    EXPECT_GT(inked[k] / area[k], inked[k - 1] / area[k - 1]) << "ring " << k;
  EXPECT_GT(inked[rings - 1] / area[rings - 1], 3 * inked[0] / area[0]);
}

TEST(Render, TauNearOneGivesAnEmptyPicture)
{
  requireDisplay();
  const SphereScene scene;
  StrokeParams style;
  style.style = StrokeStyle::hatching;
  style.tau = 0.999f;
  const Image im = scene.render(style);
  int total = 0;
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x)
      total += ink(im, x, y);
  EXPECT_EQ(total, 0);
}

TEST(Render, StrokesBehindTheFrontSurfaceAreHidden)
{
  requireDisplay();
  const SphereScene scene;
  // A small patch inside the ball, behind its front surface, facing the camera, in red ink.
  auto patch = test_clouds::grid(20, 20, 0.02f, 0.02f);
  for (auto& p : *patch)
    p.getVector3fMap() += Eigen::Vector3f(-0.2f, -0.2f, -0.5f);
  const StrokeSource patch_source = pipeline::strokeSource(patch);
  StrokeParams shaded;
  shaded.style = StrokeStyle::shaded;
  StrokeGeometry patch_geometry;
  buildStrokes(patch_source, scene.camera, shaded, patch_geometry);
  const StrokeLayer red_layer{ &patch_geometry, Eigen::Vector3f(1.f, 0.f, 0.f) };

  RenderOptions o;
  o.width = o.height = size;
  const Image alone = renderImage({ red_layer }, scene.camera, o);
  const Image behind = scene.render(shaded, { red_layer });
  int red_alone = 0, red_behind = 0;
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      red_alone += red(alone, x, y);
      red_behind += red(behind, x, y);
    }
  ASSERT_GT(red_alone, 1000);
  EXPECT_EQ(red_behind, 0);
}

TEST(Render, PngIsWritten)
{
  requireDisplay();
  const SphereScene scene;
  const Image im = scene.render(StrokeParams{});
  const TempDir dir;
  const std::string path = dir.path("sphere.png");
  savePNG(path, im);
  std::FILE* f = std::fopen(path.c_str(), "rb");
  ASSERT_NE(f, nullptr);
  unsigned char magic[8] = { 0 };
  EXPECT_EQ(std::fread(magic, 1, 8, f), 8u);
  std::fclose(f);
  EXPECT_EQ(magic[1], 'P');
  EXPECT_EQ(magic[2], 'N');
  EXPECT_EQ(magic[3], 'G');
  // A file that cannot be written is a file error, not a rendering one.
  EXPECT_THROW(savePNG("/nonexistent/dir/x.png", im), pcl_ribbons::RibbonFileError);
}

#include <pcl/visualization/pcl_visualizer.h>
#include <vtkCamera.h>
#include <vtkRenderWindow.h>
#include <vtkRenderer.h>
#include <vtkRendererCollection.h>

TEST(Render, ViewerLayerAddsFollowsTheCameraAndRemoves)
{
  requireDisplay();
  auto source =
    std::make_shared<StrokeSource>(pipeline::strokeSource(test_clouds::sphere(5000, 1.f)));
  pcl::visualization::PCLVisualizer viewer("test", false);
  viewer.getRenderWindow()->SetOffScreenRendering(1);
  viewer.getRenderWindow()->SetSize(300, 300);
  viewer.setCameraPosition(0, 0, 4, 0, 0, 0, 0, 1, 0);
  StrokeParams style;
  style.style = StrokeStyle::hatching;
  RibbonStrokes strokes(source, style);
  ASSERT_TRUE(strokes.addToViewer(viewer, "sphere"));
  EXPECT_TRUE(viewer.contains("sphere_ink"));
  EXPECT_TRUE(viewer.contains("sphere_paper"));
  EXPECT_FALSE(strokes.addToViewer(viewer, "sphere")); // the id is taken

  auto inkPoints = [&]() {
    auto actor = vtkActor::SafeDownCast((*viewer.getShapeActorMap())["sphere_ink"]);
    return actor->GetMapper()->GetInput()->GetNumberOfPoints();
  };
  viewer.getRenderWindow()->Render();
  const auto before = inkPoints();
  const vtkSmartPointer<vtkDataSet> first =
    vtkActor::SafeDownCast((*viewer.getShapeActorMap())["sphere_ink"])->GetMapper()->GetInput();
  // Move the camera: the next render rebuilds the widths for the new view.
  viewer.getRendererCollection()->GetFirstRenderer()->GetActiveCamera()->Azimuth(50);
  viewer.getRenderWindow()->Render();
  const vtkDataSet* second =
    vtkActor::SafeDownCast((*viewer.getShapeActorMap())["sphere_ink"])->GetMapper()->GetInput();
  EXPECT_NE(first.GetPointer(), second);
  EXPECT_GT(inkPoints(), 0);
  EXPECT_GT(before, 0);

  strokes.removeFromViewer();
  EXPECT_FALSE(viewer.contains("sphere_ink"));
  EXPECT_FALSE(viewer.contains("sphere_paper"));
}
