// ribbons_viewer: the ribbons of a cloud in a PCLVisualizer window, in any style, live.
//
//   ribbons_viewer INPUT [--style S] [--wmax W] [--tau T] [-k K] ... [--screenshot FILE --exit]
//
// Keys: 1 u-hatching, 2 v-hatching, 3 cross-hatching, 4 silhouette, 5 shaded; [ ] tau down/up;
// , . Wmax down/up; arrows turn the light; v saves the view as a camera file; x points on/off;
// k lists the keys; q quits.
#include <cstdio>
#include <iostream>

#include <CLI/CLI.hpp>
#include <pcl/console/print.h>
#include <pcl/visualization/pcl_visualizer.h>
#include <vtkLogger.h>
#include <vtkCamera.h>
#include <vtkRenderWindow.h>
#include <vtkRenderer.h>
#include <vtkRendererCollection.h>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/files.h>
#include <pcl_ribbons/ribbon_render.h>

#include "app_common.h"
#include "output_files.h"

using namespace ribbons_app;

namespace {

const char* const keys_text = "1 u-hatching  2 v-hatching  3 cross  4 silhouette  5 shaded\n"
                              "[ ] tau -/+   , . Wmax -/+   arrows light   v save camera\n"
                              "x points   k keys   q quit";

/** The light's step for an arrow key, in degrees. */
constexpr float light_step = 15.f;

/** The viewer's state: which sets, which style, and the layer that draws them. */
class Viewer
{
public:
  Viewer(Ribbons ribbons, const pcl_ribbons::StrokeParams& style, bool pen_given)
    : ribbons_(std::move(ribbons))
    , style_(style)
    , pen_given_(pen_given)
  {
  }

  const pcl_ribbons::RibbonGraph& graph() const { return *ribbons_.graph; }

  void show(pcl::visualization::PCLVisualizer& viewer, bool overlay)
  {
    overlay_ = overlay;
    viewer_ = &viewer;
    viewer.setBackgroundColor(1.0, 1.0, 1.0);
    rebuildSource();
    strokes_ = std::make_unique<pcl_ribbons::RibbonStrokes>(source_, style_);
    applyInk();
    strokes_->addToViewer(viewer, "ribbons");
    if (overlay_) {
      viewer.addText(keys_text, 10, 30, 12, 0.2, 0.2, 0.2, "keys");
      viewer.addText(status(), 10, 10, 12, 0.2, 0.2, 0.2, "status");
    }
  }

  void key(const pcl::visualization::KeyboardEvent& e)
  {
    if (!e.keyDown())
      return;
    const std::string k = e.getKeySym();
    using S = pcl_ribbons::StrokeStyle;
    bool sets_changed = false;
    if (k == "1" || k == "2") {
      style_.style = S::hatching;
      hatch_v_ = k == "2";
      sets_changed = true;
    }
    else if (k == "3" || k == "4" || k == "5") {
      style_.style = k == "3" ? S::cross_hatching : (k == "4" ? S::silhouette : S::shaded);
      if (style_.style == S::silhouette && style_.tau < 0.5f)
        style_.tau = 0.7f;
      sets_changed = true;
    }
    else if (k == "bracketleft" || k == "bracketright")
      style_.tau = std::clamp(style_.tau + (k == "bracketright" ? 0.05f : -0.05f), 0.f, 0.95f);
    else if (k == "comma" || k == "period")
      style_.wmax = std::clamp(style_.wmax * (k == "period" ? 1.25f : 0.8f), 0.05f, 20.f);
    else if (k == "Left" || k == "Right") {
      // The light's azimuth, right of the eye, in (-180, 180].
      float az = style_.light_azimuth_deg + (k == "Right" ? light_step : -light_step);
      if (az > 180.f)
        az -= 360.f;
      if (az <= -180.f)
        az += 360.f;
      style_.light_azimuth_deg = az;
    }
    else if (k == "Up" || k == "Down")
      style_.light_elevation_deg =
        std::clamp(style_.light_elevation_deg + (k == "Up" ? light_step : -light_step), -90.f, 90.f);
    else if (k == "x") {
      togglePoints();
      return;
    }
    else if (k == "k") {
      std::printf("%s\n", keys_text);
      return;
    }
    else
      return;
    if (sets_changed) {
      rebuildSource();
      strokes_->setSource(source_);
    }
    if (!pen_given_)
      style_.pen = defaultPen(style_); // the style's pen, as the tool draws it
    applyInk();
    strokes_->setStyle(style_);
    if (overlay_)
      viewer_->updateText(status(), 10, 10, "status");
  }

private:
  std::string status() const
  {
    static const char* names[] = { "shaded", "hatching", "cross-hatching", "silhouette" };
    char b[200];
    std::snprintf(b,
                  sizeof b,
                  "%s%s  tau %.2f  Wmax %.2f  light %.0f,%.0f",
                  names[static_cast<int>(style_.style)],
                  style_.style == pcl_ribbons::StrokeStyle::hatching ? (hatch_v_ ? " (v)" : " (u)")
                                                                     : "",
                  style_.tau,
                  style_.wmax,
                  style_.light_azimuth_deg,
                  style_.light_elevation_deg);
    return b;
  }

  void rebuildSource()
  {
    source_ = std::make_shared<pcl_ribbons::StrokeSource>(ribbons_.graph,
                                                          ribbons_.drawn(style_.style, hatch_v_));
  }

  void applyInk()
  {
    const bool lit = style_.style == pcl_ribbons::StrokeStyle::shaded;
    strokes_->setInk(lit ? Eigen::Vector3f(0.55f, 0.6f, 0.7f) : Eigen::Vector3f::Zero(),
                     Eigen::Vector3f::Ones(),
                     lit);
  }

  void togglePoints()
  {
    if (viewer_->contains("points")) {
      viewer_->removePointCloud("points");
      return;
    }
    auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
    const pcl_ribbons::RibbonGraph& g = *ribbons_.graph;
    for (std::size_t i = 0; i < g.size(); ++i)
      if (g.valid[i])
        cloud->push_back(pcl::PointXYZ(g.xyz[i].x(), g.xyz[i].y(), g.xyz[i].z()));
    viewer_->addPointCloud<pcl::PointXYZ>(cloud, "points");
    viewer_->setPointCloudRenderingProperties(
      pcl::visualization::PCL_VISUALIZER_COLOR, 0.8, 0.1, 0.1, "points");
    viewer_->setPointCloudRenderingProperties(
      pcl::visualization::PCL_VISUALIZER_POINT_SIZE, 2, "points");
  }

  Ribbons ribbons_;
  pcl_ribbons::StrokeParams style_;
  bool pen_given_ = false;
  bool hatch_v_ = true;
  bool overlay_ = true;
  std::shared_ptr<pcl_ribbons::StrokeSource> source_;
  std::unique_ptr<pcl_ribbons::RibbonStrokes> strokes_;
  pcl::visualization::PCLVisualizer* viewer_ = nullptr;
};

/** What the command line asks for. */
struct Request
{
  std::string input, screenshot;
  SharedOptions shared;
  bool exit_after = false;
  bool no_overlay = false, overlay = false;
  bool ribbons_input = false;
  bool pen_given = false;
  bool save_camera_now = false; ///< --exit --save-camera: the first frame's camera
  int width = 1000, height = 800;
};

/** Parses and checks the command line; returns -1 to go on, or the exit code. */
int
parse(int argc, char** argv, Request& q, OutputFiles& files)
{
  CLI::App app{ "ribbons_viewer: shows the ribbons of a cloud (.pcd or .ply) in a window.\n" };
  app.add_option("INPUT", q.input, "the cloud, .pcd or .ply")->required();
  q.shared.add(app, true);
  app.add_option("--screenshot", q.screenshot, "after the first frame, save it as this .png");
  app.add_flag(
    "--exit", q.exit_after, "exit after the first frame (with --screenshot: a test mode)");
  app.add_flag("--ribbons-input",
               q.ribbons_input,
               "INPUT is a ribbons .ply written by pcd_to_ribbons -o (a tiled run's too): its "
               "ribbons are shown as they are, without estimating again");
  app.add_flag("--no-overlay", q.no_overlay, "no key help and status text on the window");
  app.add_flag("--overlay",
               q.overlay,
               "the key help and status text in a --screenshot too (left out there by default, "
               "so that the screenshot is the tool's picture)");
  app.footer(std::string("Keys:\n") + keys_text +
             "\nExit codes as pcd_to_ribbons (0 and 2 to 13): 11 when there is no display; 3 "
             "and 4 for a --camera-file that is missing or is not one.");
  const int code = parseCommandLine(app, argc, argv, "ribbons_viewer");
  if (code >= 0)
    return code;
  files.setInputs(q.shared.camera_file.empty()
                    ? std::vector<std::string>{ q.input }
                    : std::vector<std::string>{ q.input, q.shared.camera_file });
  q.shared.finish(app);
  q.pen_given = q.shared.pen->count() > 0;
  std::tie(q.width, q.height) = parseSize(q.shared.size, q.shared.max_size);
  if (!q.screenshot.empty())
    files.add("--screenshot", q.screenshot, { ".png" });
  // With --exit the first frame's camera is written with the screenshot; otherwise the v key
  // writes it, to the default name where none is given.
  q.save_camera_now = q.exit_after && !q.shared.save_camera.empty();
  if (q.shared.save_camera.empty())
    q.shared.save_camera = "ribbons_viewer.cam";
  if (q.save_camera_now)
    files.add("--save-camera", q.shared.save_camera, { ".cam" });
  else if (!q.exit_after && (q.shared.save_camera.size() < 4 ||
                             q.shared.save_camera.compare(q.shared.save_camera.size() - 4, 4, ".cam") != 0))
    throw Failure(unwritable_output,
                  "--save-camera " + q.shared.save_camera + ": a camera file ends in .cam.");
  if (q.ribbons_input) {
    refuseOutliersWithRibbonsInput(q.shared.pipeline);
    requireRibbonsPly(q.input);
  }
  std::string why;
  if (!pcl_ribbons::displayAvailable(&why))
    throw Failure(no_display, "cannot open a window: " + why);
  return -1;
}

/** The window's first frame as an image. */
pcl_ribbons::Image
grab(vtkRenderWindow* w)
{
  pcl_ribbons::Image image;
  image.width = w->GetSize()[0];
  image.height = w->GetSize()[1];
  image.rgb.resize(3 * static_cast<std::size_t>(image.width) * image.height);
  unsigned char* pixels = w->GetPixelData(0, 0, image.width - 1, image.height - 1, 0);
  for (int y = 0; y < image.height; ++y)
    std::copy_n(pixels + 3 * (image.height - 1 - y) * image.width,
                3 * image.width,
                image.rgb.data() + 3 * y * image.width);
  delete[] pixels;
  return image;
}

/** Loads, runs the stages, opens the window; returns when it closes (or after one frame). */
void
run(const Request& q, OutputFiles& files)
{
  Progress progress(false, false);
  Timings t;
  PipelineResult result;
  CameraOptions options = q.shared.cameraFor(0.f);
  if (q.ribbons_input)
    result = loadRibbons(q.input, q.shared.pipeline);
  else {
    const LoadedCloud cloud = loadCloud(q.input);
    options.sensor = sensorFacts(cloud);
    result = runPipeline(cloud, q.shared.pipeline, progress, t);
  }
  options.origin = result.origin;
  CameraChoice choice;
  const pcl_ribbons::Camera cam = fittedCamera(*result.full.graph,
                                               options,
                                               static_cast<float>(q.width) /
                                                 static_cast<float>(q.height),
                                               &choice);
  std::printf("%s\n", printable(choice.line()).c_str());
  for (const std::string& line :
       pcl_ribbons::estimationCautions(result.cautions, pcl_ribbons::RemedyStyle::tool))
    std::printf("%s\n", printable(line).c_str());

  pcl::visualization::PCLVisualizer viewer("ribbons_viewer", !q.exit_after);
  viewer.setSize(q.width, q.height);
  if (q.exit_after)
    viewer.getRenderWindow()->SetOffScreenRendering(1);
  viewer.setCameraPosition(cam.eye.x(),
                           cam.eye.y(),
                           cam.eye.z(),
                           cam.focal.x(),
                           cam.focal.y(),
                           cam.focal.z(),
                           cam.up.x(),
                           cam.up.y(),
                           cam.up.z());
  viewer.getRendererCollection()->GetFirstRenderer()->GetActiveCamera()->SetViewAngle(
    cam.view_angle_deg);
  Viewer state(
    std::move(result.full), drawnStyle(q.shared.style, q.shared.lines, choice), q.pen_given);
  // The window's view as a camera file (pcl_viewer's format, in its coordinates).
  const auto cameraText = [&]() {
    vtkCamera* c = viewer.getRendererCollection()->GetFirstRenderer()->GetActiveCamera();
    double eye[3], focal[3], up[3];
    c->GetPosition(eye);
    c->GetFocalPoint(focal);
    c->GetViewUp(up);
    pcl_ribbons::Camera now;
    now.eye = Eigen::Vector3d(eye[0], eye[1], eye[2]).cast<float>();
    now.focal = Eigen::Vector3d(focal[0], focal[1], focal[2]).cast<float>();
    now.up = Eigen::Vector3d(up[0], up[1], up[2]).cast<float>();
    now.view_angle_deg = static_cast<float>(c->GetViewAngle());
    const int* size = viewer.getRenderWindow()->GetSize();
    const int* at = viewer.getRenderWindow()->GetPosition();
    return cameraFileText(cameraFileOf(now, state.graph(), options, size[0], size[1], at[0], at[1]));
  };
  state.show(viewer, !q.no_overlay && (q.screenshot.empty() || q.overlay));
  viewer.registerKeyboardCallback([&](const pcl::visualization::KeyboardEvent& e) {
    if (e.keyDown() && e.getKeySym() == "v") {
      try {
        pcl_ribbons::writeFileAtomically(q.shared.save_camera, cameraText());
        std::printf("wrote %s\n", printable(q.shared.save_camera).c_str());
      } catch (const pcl_ribbons::RibbonFileError& error) {
        std::printf("%s\n", printable(error.what()).c_str());
      }
      std::fflush(stdout);
      return;
    }
    state.key(e);
  });
  viewer.getRenderWindow()->Render();
  if (!q.screenshot.empty() || q.save_camera_now) {
    if (!q.screenshot.empty())
      pcl_ribbons::savePNG(files.temporaryFor(q.screenshot), grab(viewer.getRenderWindow()));
    if (q.save_camera_now)
      pcl_ribbons::writeFileAtomically(files.temporaryFor(q.shared.save_camera), cameraText());
    for (const std::string& written : files.commit())
      std::printf("wrote %s\n", printable(written).c_str());
  }
  if (q.exit_after)
    return;
  std::printf("%s\n", keys_text);
  viewer.spin();
}

} // namespace

int
main(int argc, char** argv)
{
  Request q;
  OutputFiles files({});
  return runTool("ribbons_viewer", [&] {
    const int code = parse(argc, argv, q, files);
    if (code >= 0)
      return code;
    pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
    vtkLogger::SetStderrVerbosity(vtkLogger::VERBOSITY_ERROR);
    try {
      run(q, files);
    } catch (const pcl_ribbons::RibbonFileError& e) {
      // A screenshot that could not be written is named as the user named it.
      throw Failure(unwritable_output, files.withTargetNames(e.what()));
    }
    return static_cast<int>(ok);
  });
}
